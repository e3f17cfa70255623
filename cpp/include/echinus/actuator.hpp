// Telescopic leg actuator: commanded speed -> leg length, clamped at both stroke ends, stalled by
// an axial load above the force limit and pushed back in above the back-drive force.
#pragma once

#include <algorithm>

#include "echinus/robot.hpp"

namespace echinus {

// The actuator fields of a Robot, by value.
struct ActuatorLimits {
    double leg_min, leg_max, leg_speed, force_limit, backdrive_force, backdrive_damping;
    explicit ActuatorLimits(const Robot& r)
        : leg_min(r.leg_min), leg_max(r.leg_max), leg_speed(r.leg_speed), force_limit(r.force_limit),
          backdrive_force(r.backdrive_force), backdrive_damping(r.backdrive_damping) {}
};

// Actual extension rate [m/s] for a command `u` [m/s] under compressive axial `load` [N]. `P` is a
// Robot or any struct with its actuator fields (the step loop keeps a copy in registers).
template <class P>
inline double leg_rate(const P& r, double u, double load) {
    u = std::min(std::max(u, -r.leg_speed), r.leg_speed);  // clamp, branch-free (minsd/maxsd)
    u = (u > 0.0 && load > r.force_limit) ? 0.0 : u;  // the motor stalls
    if (load > r.backdrive_force) {
        // Back-driven: the leg yields at a rate set by the excess load, at most the leg speed.
        const double back = -std::min((load - r.backdrive_force) / r.backdrive_damping, r.leg_speed);
        u = std::min(u, back);
    }
    return u;
}

// Advances one leg by dt and returns its new length; `rate` receives the rate actually achieved
// (zero against a stop), which Eq. (10) uses as the leg's expansion speed.
template <class P>
inline double advance_leg(const P& r, double length, double u, double load, double dt, double inv_dt,
                          double& rate) {
    const double next = std::min(std::max(length + dt * leg_rate(r, u, load), r.leg_min), r.leg_max);
    rate = (next - length) * inv_dt;
    return next;
}
template <class P>
inline double advance_leg(const P& r, double length, double u, double load, double dt, double& rate) {
    return advance_leg(r, length, u, load, dt, 1.0 / dt, rate);
}

}  // namespace echinus

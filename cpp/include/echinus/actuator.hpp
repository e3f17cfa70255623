// Python twin: none (the World's legs; integrate_legs and rate_limit serve echinus.calibration and echinus.planners).
// Telescopic leg actuator: commanded speed -> leg length, clamped at both stroke ends, stalled by
// an axial load above the force limit and pushed back in above the back-drive force.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <algorithm>
#include <cmath>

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

// The legs' lengths as the commands alone predict them (no load): from `start`, each tick a leg moves
// by (gain x command) x tick and stops at the stroke ends. lengths (C, N) and gains (C, N): C gain sets
// of N legs; commands (K, N) per tick. For each of the `n_at` ticks in `at`, out[c, i] receives the
// lengths at the start of tick at[i] ((C, n_at, N); echinus.calibration.logs.integrate_legs, with
// the same operations as its NumPy form).
inline void integrate_commanded(double* lengths, const double* gains, long C, long N, const double* commands,
                                double tick, double lo, double hi, const long* at, long n_at, double* out) {
    long last = -1;
    for (long i = 0; i < n_at; ++i) last = std::max(last, at[i]);
    for (long k = 0; k <= last; ++k) {
        for (long i = 0; i < n_at; ++i)
            if (at[i] == k)
                for (long c = 0; c < C; ++c) std::copy(lengths + c * N, lengths + (c + 1) * N, out + (c * n_at + i) * N);
        const double* u = commands + k * N;
        for (long c = 0; c < C; ++c)
            for (long j = 0; j < N; ++j) {
                double& x = lengths[c * N + j];
                x = std::min(std::max(x + gains[c * N + j] * u[j] * tick, lo), hi);
            }
    }
}

// Commands that follow planned lengths as closely as the legs can (the planners' gaits): per leg and
// tick, u = (want - prev) / tick clipped to +-vmax, prev = clip(prev + u x tick, lo, hi). want (K, N),
// prev (N) the start; cmds, out (K, N). Returns how many entries asked more than vmax (1 + 1e-12).
// echinus.planners.common._rate_limited_commands, operation for operation.
inline long rate_limit(const double* want, double* prev, long K, long N, double tick, double vmax, double lo,
                       double hi, double* cmds, double* out) {
    const double limit = vmax * (1 + 1e-12);
    long clipped = 0;
    for (long k = 0; k < K; ++k)
        for (long i = 0; i < N; ++i) {
            double u = (want[k * N + i] - prev[i]) / tick;
            if (std::abs(u) > limit) ++clipped;
            u = std::min(std::max(u, -vmax), vmax);
            prev[i] = std::min(std::max(prev[i] + u * tick, lo), hi);
            cmds[k * N + i] = u;
            out[k * N + i] = prev[i];
        }
    return clipped;
}

}  // namespace echinus

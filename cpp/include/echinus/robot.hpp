// Python twin: echinus.model.robot (RobotSpec, validated there, gives this Robot).
// Robot description for the core: leg directions (body frame), stroke, actuator limits, mass and
// principal inertia. Validation and presets live in Python (echinus.model.robot.RobotSpec).
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <vector>

#include "echinus/defaults.hpp"
#include "echinus/math.hpp"

namespace echinus {

struct Robot {
    std::vector<Vec3> dirs;          // unit leg directions d_i in the body frame
    // defaults: the prototype's constants of echinus/defaults.hpp (generated from defaults.toml)
    double leg_min = defaults::robot_leg_length_min;  // foot-tip distance from the centre, retracted [m]
    double leg_max = defaults::robot_leg_length_max;  // ... extended [m]
    double foot_radius = defaults::robot_foot_radius;  // r_s of Eq. (6) [m]
    double leg_speed = defaults::robot_leg_speed;      // v of Eq. (19) [m/s]
    double force_limit = defaults::robot_force_limit;  // axial load that stalls extension [N]
    double backdrive_force = defaults::robot_force_limit;  // axial load above which the leg is pushed in [N]
    double backdrive_damping = 446.4;  // [N s/m]: retraction speed = excess load / this
    double mass = defaults::robot_mass;  // m of Eq. (2) [kg]
    Vec3 inertia{0.02, 0.02, 0.02};  // principal moments J of Eq. (4) [kg m^2]

    int n_legs() const { return static_cast<int>(dirs.size()); }
};

}  // namespace echinus

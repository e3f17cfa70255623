// Python twin: echinus.model.contact (ContactParams; the force law itself is only here, tested on closed forms).
// Soft-sphere DEM contact between a leg-end shell and a terrain primitive (paper Eq. 6-16).
// One function per equation group; world.hpp composes them per (leg, primitive) pair.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <cmath>
#include <limits>

#include "echinus/math.hpp"

namespace echinus {

// Normal spring-damper and tangential spring-damper with Coulomb slip, SI units.
struct ContactParams {
    double k_n = 2.0e4;   // normal stiffness [N/m], Eq. (7)
    double c_n = 78.8;    // normal damping [N s/m], Eq. (8)
    double k_s = 5.714e3; // tangential stiffness [N/m], Eq. (14)
    double c_s = 39.4;    // tangential damping [N s/m], Eq. (15)
    double mu_s = 0.6;    // Coulomb friction coefficient, Eq. (16)
};

// Eq. (6): overlap of a shell of radius r_s whose centre is `distance` from the surface.
inline double overlap(double distance, double r_s) { return r_s - distance; }

// Contact point P_c: on the line from the shell centre along -n, at the middle of the embedment
// depth (Fig. 4), i.e. r_s - delta/2 from the centre.
inline Vec3 contact_point(Vec3 centre, Vec3 n, double r_s, double delta) {
    return centre - (r_s - 0.5 * delta) * n;
}

// Eq. (10): v_p = v_base + w_base x r_p + v_expand (all world frame).
inline Vec3 contact_velocity(Vec3 v_base, Vec3 w_world, Vec3 r_p, Vec3 v_expand) {
    return v_base + cross(w_world, r_p) + v_expand;
}

// Eq. (7)-(9), (11): magnitude of the normal force on the robot along the outward normal n.
// The damper opposes the normal velocity; the total never pulls (no tension), hence the clamp.
inline double normal_force(const ContactParams& p, double delta, double v_normal) {
    const double f = p.k_n * delta - p.c_n * v_normal;
    return f > 0.0 ? f : 0.0;
}

// Keep the tangential history in the current tangent plane with its length preserved, so that a
// rolling contact does not grow or lose stored elastic energy by rotation alone (LAMMPS style).
// Exact shortcut: when xi . n is +-0 (always so on flat ground, where xi . n = xi_z = 0), each
// component of t = xi - (+-0) n has xi's magnitude, so norm2(t) == len2 bit for bit and the rescale
// is sqrt(len2 / len2) = sqrt(1) = 1 exactly (len2 finite and nonzero): t itself is the result,
// without the division and the square root. An infinite len2 takes the general path (inf / inf).
inline Vec3 project_history(Vec3 xi, Vec3 n) {
    const double len2 = norm2(xi);
    if (len2 == 0.0) return xi;
    const double d = dot(xi, n);
    Vec3 t = xi - d * n;
    if (d == 0.0 && len2 <= std::numeric_limits<double>::max()) return t;
    const double t2 = norm2(t);
    if (t2 == 0.0) return Vec3{};
    return std::sqrt(len2 / t2) * t;
}

// Eq. (12)-(16): tangential force on the robot for tangential slip velocity u_s. Integrates the
// history xi (Eq. 12), forms the trial spring-damper force (Eq. 14-15) and, past the Coulomb limit
// mu_s F_N (Eq. 16), caps the force there and resets xi to the elastic part (Cundall-Strack), so
// the history cannot grow without bound while sliding.
inline Vec3 tangential_force(const ContactParams& p, Vec3& xi, Vec3 u_s, double f_n, double dt) {
    xi += dt * u_s;
    Vec3 f = -(p.k_s * xi + p.c_s * u_s);
    const double fmax = p.mu_s * f_n;
    const double f2 = norm2(f);
    if (f2 > fmax * fmax) {
        if (fmax <= 0.0) {  // no load: no friction and nothing stored
            xi = Vec3{};
            return Vec3{};
        }
        const double fm = std::sqrt(f2);
        f = (fmax / fm) * f;
        xi = p.k_s > 0.0 ? (-1.0 / p.k_s) * (f + p.c_s * u_s) : Vec3{};
    }
    return f;
}

}  // namespace echinus

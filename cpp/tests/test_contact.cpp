#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "echinus/contact.hpp"

using namespace echinus;

TEST(Contact, NormalForceSpringDamperNoTension) {
    ContactParams p{1000.0, 10.0, 0.0, 0.0, 0.5};
    EXPECT_DOUBLE_EQ(normal_force(p, 0.01, 0.0), 10.0);         // Eq. (7)
    EXPECT_DOUBLE_EQ(normal_force(p, 0.01, -0.5), 15.0);        // approaching: damper adds, Eq. (11)
    EXPECT_DOUBLE_EQ(normal_force(p, 0.01, 2.0), 0.0);          // separating fast: never pulls
}

TEST(Contact, ContactPointAtMiddleOfEmbedment) {
    const Vec3 c{0, 0, 0.009};
    const Vec3 pc = contact_point(c, {0, 0, 1}, 0.01, 0.001);  // sphere bottom at -0.001, surface at 0
    EXPECT_NEAR(pc.z, -0.0005, 1e-15);
}

TEST(Contact, VelocityIncludesRotationAndExtension) {
    // Eq. (10): v_p = v + w x r_p + v_expand
    const Vec3 v = contact_velocity({1, 0, 0}, {0, 0, 2}, {0, -0.5, 0}, {0, 0, 0.1});
    EXPECT_DOUBLE_EQ(v.x, 2.0);
    EXPECT_DOUBLE_EQ(v.y, 0.0);
    EXPECT_DOUBLE_EQ(v.z, 0.1);
}

TEST(Contact, HistoryProjectedKeepsLength) {
    const Vec3 xi{0.3, 0.0, 0.4};
    const Vec3 r = project_history(xi, {0, 0, 1});
    EXPECT_NEAR(norm(r), 0.5, 1e-15);
    EXPECT_NEAR(r.z, 0.0, 1e-15);
    EXPECT_NEAR(r.x, 0.5, 1e-15);
}

TEST(Contact, StickThenSlipAtCoulombLimit) {
    ContactParams p{1e4, 0.0, 1000.0, 0.0, 0.5};
    Vec3 xi{};
    const double fn = 10.0, dt = 1e-3;
    // Stick: a small displacement gives the spring force -k_s xi (Eq. 14, 16 first case).
    Vec3 f = tangential_force(p, xi, {1.0, 0, 0}, fn, dt);
    EXPECT_NEAR(f.x, -1.0, 1e-12);
    EXPECT_NEAR(xi.x, 1e-3, 1e-15);
    // Keep sliding: the force saturates at mu F_N and the history stays at its elastic part.
    for (int i = 0; i < 1000; ++i) f = tangential_force(p, xi, {1.0, 0, 0}, fn, dt);
    EXPECT_NEAR(norm(f), 5.0, 1e-12);
    EXPECT_NEAR(f.x, -5.0, 1e-12);
    EXPECT_NEAR(xi.x, 5.0 / 1000.0, 1e-12);  // bounded: |k_s xi| = mu F_N
}

TEST(Contact, OneContactDropReboundsWithTheClampedDashpotRestitution) {
    // A free sphere (no gravity) hits a plane at v0 and is pushed by overlap() / contact_velocity() /
    // normal_force() alone. The no-tension clamp ends the push where k delta + c delta' = 0, i.e.
    // delta'' = 0, before the overlap closes; from delta = (v0/wd) e^{-g t} sin(wd t) that is at
    // phi = wd t = pi - atan(2 g wd / (wd^2 - g^2)) and the rebound is
    // e = -e^{-g t} (cos phi - (g / wd) sin phi) (Schwager & Poeschel 2007), above the unclamped
    // exp(-pi zeta / sqrt(1 - zeta^2)) the damping was chosen for.
    const double m = 1.0, e_lin = 0.5, r_s = 0.015, v0 = 1.0;
    const double le = std::log(e_lin), zeta = -le / std::sqrt(M_PI * M_PI + le * le);
    ContactParams p;
    p.k_n = 1e4;
    p.c_n = 2 * zeta * std::sqrt(m * p.k_n);
    const double w = std::sqrt(p.k_n / m), g = zeta * w, wd = w * std::sqrt(1 - zeta * zeta);
    const double phi = M_PI - std::atan(2 * g * wd / (wd * wd - g * g));
    const double e_clamped = -std::exp(-g * phi / wd) * (std::cos(phi) - g / wd * std::sin(phi));
    ASSERT_GT(e_clamped - e_lin, 0.04);  // the two laws are told apart far beyond the tolerance

    const Vec3 n{0, 0, 1};
    Vec3 c{0, 0, r_s}, v{0, 0, -v0};  // touching the plane z = 0, moving in
    const double dt = 1e-7;           // contact lasts ~ pi / wd = 32 ms: 3e5 steps
    double f_last = -1.0;
    for (int i = 0; i < 2000000 && !(c.z > r_s && v.z > 0); ++i) {
        const double delta = overlap(c.z, r_s);
        double f = 0.0;
        if (delta > 0) {
            const Vec3 pc = contact_point(c, n, r_s, delta);
            f = normal_force(p, delta, dot(contact_velocity(v, {}, pc - c, {}), n));
            f_last = f;
        }
        v += (dt * f / m) * n;  // semi-implicit Euler
        c += dt * v;
    }
    EXPECT_EQ(f_last, 0.0);  // the push ended at the clamp while the sphere still overlapped
    // Semi-implicit Euler errs by O(w dt) = 1e-5 of v0 over the contact (9e-7 measured).
    EXPECT_NEAR(v.z / v0, e_clamped, 2e-5);
}

namespace {
// project_history as it was before its shortcut (the general formula for every input).
Vec3 project_history_general(Vec3 xi, Vec3 n) {
    const double len2 = norm2(xi);
    if (len2 == 0.0) return xi;
    Vec3 t = xi - dot(xi, n) * n;
    const double t2 = norm2(t);
    if (t2 == 0.0) return Vec3{};
    return std::sqrt(len2 / t2) * t;
}
}  // namespace

// The shortcut (xi . n = +-0: return t without the rescale) must give the general formula's bits,
// signed zeros included: flat normals with tangential xi (xi.z = +-0, components +-0, tiny, huge),
// and tilted normals where xi . n is rarely exactly 0.
TEST(Contact, HistoryShortcutIsTheGeneralFormulaBitForBit) {
    const double vals[] = {0.0, -0.0, 1e-3, -2.5e-4, 1e-310, -3e-320, 7.0, 1e200, -1e300};
    const Vec3 normals[] = {{0, 0, 1}, {-0.0, 0, 1}, {0, -0.0, 1}, {0.6, 0.0, 0.8}, {-0.48, 0.6, 0.64}};
    int compared = 0;
    for (const Vec3& n : normals)
        for (double a : vals)
            for (double b : vals)
                for (double z : {0.0, -0.0, 1e-9}) {
                    const Vec3 xi{a, b, z};
                    const Vec3 r = project_history(xi, n), g = project_history_general(xi, n);
                    ASSERT_EQ(std::memcmp(&r, &g, sizeof(Vec3)), 0)
                        << "xi = (" << a << ", " << b << ", " << z << "), n = (" << n.x << ", " << n.y << ", " << n.z << ")";
                    ++compared;
                }
    EXPECT_EQ(compared, 5 * 9 * 9 * 3);
}

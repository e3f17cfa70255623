#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "echinus/world.hpp"
#include "fixtures.hpp"

using namespace echinus;
using echinus_test::tripod;

namespace {
Terrain flat() {
    Terrain t;
    t.add_plane({0, 0, 1}, 0.0);
    return t;
}
double geometric_height(const Robot& r) {
    const double th = 37.38 * M_PI / 180.0;
    return (r.leg_min - r.foot_radius) * std::cos(th) + r.foot_radius;
}
}  // namespace

TEST(World, RestsAtGeometryMinusStaticOverlap) {
    const Robot r = tripod();
    ContactParams c;
    World w(r, flat(), c, 5e-4);
    w.reset({0, 0, geometric_height(r)}, {1, 0, 0, 0}, nullptr, {}, {});
    const double u[4] = {0, 0, 0, 0};
    w.step(u, 20000);  // 10 s: the damped contact settles
    const double expect = geometric_height(r) - r.mass * 9.81 / 3.0 / c.k_n;
    const double overlap = geometric_height(r) - w.state().position.z;
    EXPECT_NEAR(overlap, r.mass * 9.81 / 3.0 / c.k_n, 0.01 * r.mass * 9.81 / 3.0 / c.k_n);
    EXPECT_NEAR(w.state().position.z, expect, 1e-6);
    double total = 0;
    for (const Vec3& f : w.contact_forces()) total += f.z;
    EXPECT_NEAR(total, r.mass * 9.81, 1e-6);
}

TEST(World, BitIdenticalRepeats) {
    const Robot r = tripod();
    auto run = [&]() {
        World w(r, flat(), ContactParams{}, 5e-4);
        w.reset({0, 0, 0.2}, normalized({1, 0.1, -0.05, 0.02}), nullptr, {0.1, 0, 0}, {0.2, 0, 0.1});
        const double u[4] = {0.05, -0.05, 0.02, 0};
        w.step(u, 4000);
        return w.state();
    };
    const State a = run(), b = run();
    EXPECT_EQ(std::memcmp(&a, &b, sizeof(State)), 0);
}

// Zero damping, legs still: total energy (kinetic + gravity + springs) is not conserved exactly by
// semi-implicit Euler, but its error is a bounded O(dt) oscillation (no drift): it must stay small
// and halve when dt halves.
namespace {
double max_energy_gain(double dt) {
    const Robot r = tripod();
    ContactParams c{2e4, 0.0, 2e4 * 2 / 7.0, 0.0, 0.6};
    World w(r, flat(), c, dt);
    w.reset({0, 0, geometric_height(r) + 0.03}, {1, 0, 0, 0}, nullptr, {}, {});
    const double e0 = w.energy();
    const double u[4] = {0, 0, 0, 0};
    double emax = e0;
    const long every = static_cast<long>(std::lround(1e-3 / dt));
    for (int k = 0; k < 5000; ++k) {  // 5 s, many bounces
        w.step(u, every);
        emax = std::max(emax, w.energy());
    }
    return emax - e0;
}
}  // namespace

TEST(World, EnergyErrorBoundedAndFirstOrder) {
    const Robot r = tripod();
    const double drop = r.mass * 9.81 * 0.03;  // energy scale of the bounce
    const double g1 = max_energy_gain(2e-4), g2 = max_energy_gain(1e-4);
    EXPECT_LT(g1, 0.03 * drop);
    EXPECT_GT(g2 / g1, 0.4);
    EXPECT_LT(g2 / g1, 0.6);
}

TEST(World, NonFiniteStopsWithLeg) {
    const Robot r = tripod();
    Robot r2 = r;
    r2.inertia = {0.01, 0.02, 0.03};
    World w(r2, flat(), ContactParams{}, 1e-3);
    // A spin so fast that the gyroscopic term of Eq. (4) overflows.
    w.reset({0, 0, 1.0}, {1, 0, 0, 0}, nullptr, {}, {1e160, 1e160, 1e160});
    const double u[4] = {0, 0, 0, 0};
    try {
        w.step(u, 100000);
        FAIL() << "expected SimulationError";
    } catch (const SimulationError& e) {
        EXPECT_NE(std::string(e.what()).find("leg"), std::string::npos);
        EXPECT_NE(std::string(e.what()).find("t = "), std::string::npos);
    }
}

// Pass 1 leaves out the stall and the back-drive (and the read of the loads) in a step after which
// no load exceeded its leg's force limit or the back-drive force. set_leg_fault, even with the values
// a leg already has, makes the next step take the full pass: world b calls it before every step, so
// it never takes the shortcut, and both must agree bit for bit. A light robot (loads below both
// limits) and a heavy one (stance legs stalled and back-driven) so that both cases occur.
TEST(World, PassOneWithoutLoadsMatchesTheFullPass) {
    for (const double mass_factor : {1.0, 12.0}) {
        Robot r = tripod();
        r.mass *= mass_factor;
        r.backdrive_force = 1.5 * r.force_limit;
        World a(r, flat(), ContactParams{}, 5e-4), b(r, flat(), ContactParams{}, 5e-4);
        for (World* w : {&a, &b}) w->reset({0, 0, 0.2}, normalized({1, 0.1, -0.05, 0.02}), nullptr, {}, {0.3, -0.2, 0.1});
        unsigned seed = 7;
        int over_limit = 0, over_backdrive = 0, loaded = 0, quiet = 0;  // quiet: the next step takes the shortcut
        double u[4];
        for (int k = 0; k < 20000; ++k) {
            if (k % 40 == 0)
                for (double& x : u) {
                    seed = seed * 1103515245u + 12345u;
                    x = ((seed >> 16) & 1 ? 1.0 : -1.0) * r.leg_speed;
                }
            b.set_leg_fault(0, b.leg_fault_gains()[0], b.leg_force_limits()[0]);
            a.step(u, 1);
            b.step(u, 1);
            ASSERT_EQ(std::memcmp(&a.state(), &b.state(), sizeof(State)), 0) << "step " << k;
            bool any = false;
            for (int i = 0; i < r.n_legs(); ++i) {
                any |= a.leg_loads()[i] > r.force_limit || a.leg_loads()[i] > r.backdrive_force;
                ASSERT_EQ(std::memcmp(&a.leg_lengths()[i], &b.leg_lengths()[i], sizeof(double)), 0);
                ASSERT_EQ(std::memcmp(&a.leg_rates()[i], &b.leg_rates()[i], sizeof(double)), 0);
                ASSERT_EQ(std::memcmp(&a.leg_loads()[i], &b.leg_loads()[i], sizeof(double)), 0);
                over_limit += a.leg_loads()[i] > r.force_limit;
                over_backdrive += a.leg_loads()[i] > r.backdrive_force;
                loaded += a.leg_loads()[i] > 0.0;
            }
            quiet += !any;
        }
        EXPECT_GT(loaded, 1000);  // feet on the ground
        EXPECT_GT(quiet, 1000);
        EXPECT_GT(over_limit, mass_factor > 1.0 ? 1000 : 10);  // light: landing impacts
        if (mass_factor > 1.0) {
            EXPECT_GT(over_backdrive, 100);
        }
    }
}

// On flat ground a foot touching only the floor takes the one-plane path, whose exact shortcuts
// (add_contact_up: the overlap and the normal velocity without the zero terms; F and T summed
// directly) must give the general path's bits. A far wall (never touched) sends the same robot
// through the general path: both runs must agree bit for bit, state, forces and loads, every block,
// also with a -0 in the external wrench (the sums then keep their 0 + f_c). Case 2: legs held at the
// symmetric start, where leg 0 (in the xz plane) has its foot at y = +0 exactly every step.
TEST(World, FlatGroundShortcutsMatchTheGeneralPath) {
    Robot r = tripod();
    r.dirs[2] = {r.dirs[1].x, -r.dirs[1].y, r.dirs[1].z};  // exactly mirror-symmetric about y = 0
    Terrain with_wall = flat();
    with_wall.add_plane({-1, 0, 0}, -100.0);  // solid beyond x = 100 m
    for (int wrench = 0; wrench < 3; ++wrench) {
        World a(r, flat(), ContactParams{}, 5e-4), b(r, with_wall, ContactParams{}, 5e-4);
        for (World* w : {&a, &b}) {
            if (wrench == 2) w->reset({0, 0, geometric_height(r) + 0.002}, {1, 0, 0, 0}, nullptr, {}, {});
            else w->reset({0, 0, 0.2}, normalized({1, 0.3, -0.2, 0.1}), nullptr, {0.3, -0.1, 0}, {0.5, -2.0, 1.0});
            if (wrench == 1) w->set_external_wrench({-0.0, 0.5, 0}, {0, -0.0, 0});
        }
        unsigned seed = 3;
        int touching = 0;
        for (int block = 0; block < 200; ++block) {
            double u[4];
            for (double& x : u) {
                seed = seed * 1103515245u + 12345u;
                x = wrench == 2 ? 0.0 : ((seed >> 16) & 1 ? 1.0 : -1.0) * r.leg_speed;
            }
            a.step(u, 40);
            b.step(u, 40);
            ASSERT_EQ(std::memcmp(&a.state(), &b.state(), sizeof(State)), 0) << "block " << block;
            for (int i = 0; i < r.n_legs(); ++i) {
                ASSERT_EQ(std::memcmp(&a.contact_forces()[i], &b.contact_forces()[i], sizeof(Vec3)), 0);
                ASSERT_EQ(std::memcmp(&a.leg_loads()[i], &b.leg_loads()[i], sizeof(double)), 0);
                touching += a.contact_forces()[i].z != 0.0;
            }
        }
        EXPECT_GT(touching, 200);  // the feet were on the ground most of the time
        if (wrench == 2) {
            EXPECT_EQ(a.state().position.y, 0.0);  // still symmetric: leg 0's foot at y = 0
        }
    }
}

// Broad phase (neighbour list over a static grid) and overlapping primitives as one surface.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "echinus/world.hpp"
#include "fixtures.hpp"

using namespace echinus;
using echinus_test::tripod;

namespace {
Mat3 yaw(double a) {
    Mat3 R;
    R.m[0][0] = std::cos(a); R.m[0][1] = -std::sin(a);
    R.m[1][0] = std::sin(a); R.m[1][1] = std::cos(a);
    return R;
}
// Uniform on [0, 1) from a 64-bit LCG: the same boards on every platform.
struct Lcg {
    uint64_t s;
    double operator()() {
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        return static_cast<double>(s >> 11) * (1.0 / 9007199254740992.0);
    }
};
// Floor plus piles of yawed, overlapping 2 cm boards (like Terrain.boards).
Terrain piles(int count, double half_area, uint64_t seed) {
    Terrain t;
    t.add_plane({0, 0, 1}, 0.0);
    Lcg u{seed};
    for (int p = 0; p < count; ++p) {
        const double cx = (2 * u() - 1) * half_area, cy = (2 * u() - 1) * half_area;
        const int layers = 1 + static_cast<int>(u() * 6);
        double a = u() * M_PI, hl = 0.15 + 0.25 * u(), hw = 0.05 + 0.1 * u();
        for (int k = 0; k < layers; ++k) {
            t.add_box({cx + 0.05 * (u() - 0.5), cy + 0.05 * (u() - 0.5), (k + 0.5) * 0.02}, {hl, hw, 0.01}, yaw(a));
            hl *= 0.85; hw *= 0.85; a += 0.5 * (u() - 0.5);
        }
    }
    return t;
}
// n legs spread evenly over the sphere (golden-angle spiral), as RobotSpec.fibonacci.
Robot fibonacci(int n) {
    Robot r;
    for (int i = 0; i < n; ++i) {
        const double z = 1.0 - (2.0 * i + 1.0) / n, rho = std::sqrt(1.0 - z * z), phi = i * M_PI * (3.0 - std::sqrt(5.0));
        r.dirs.push_back({rho * std::cos(phi), rho * std::sin(phi), z});
    }
    return r;
}
double geometric_height(const Robot& r) {
    const double th = 37.38 * M_PI / 180.0;
    return (r.leg_min - r.foot_radius) * std::cos(th) + r.foot_radius;
}
bool same(const World& a, const World& b) {
    const State &p = a.state(), &q = b.state();
    if (std::memcmp(&p, &q, sizeof(State)) != 0) return false;
    for (size_t i = 0; i < a.contact_forces().size(); ++i)
        if (std::memcmp(&a.contact_forces()[i], &b.contact_forces()[i], sizeof(Vec3)) != 0) return false;
    return a.leg_lengths() == b.leg_lengths();
}
}  // namespace

// A 32-leg robot driven across 1,000+ overlapping boards with random leg speeds: the neighbour list
// must not change a single bit of the trajectory, while testing only the primitives near the robot.
TEST(BroadPhase, BitIdenticalOnManyBoards) {
    const Robot r = fibonacci(32);
    const Terrain t = piles(600, 3.0, 7);
    ASSERT_GT(t.size(), 2000);
    World on(r, t, ContactParams{}, 5e-4, {0, 0, -9.81}, true);
    World off(r, t, ContactParams{}, 5e-4, {0, 0, -9.81}, false);
    World flat(r, piles(0, 1.5, 7), ContactParams{}, 5e-4, {0, 0, -9.81}, true);
    for (World* w : {&on, &off, &flat}) {
        w->reset({-1.2, -0.3, 0.45}, {1, 0, 0, 0}, nullptr, {0.8, 0.2, 0}, {0, 0, 0});
        w->set_external_wrench({4.0, 1.0, 0}, {0, 0, 0});
    }
    Lcg u{3};
    std::vector<double> speeds(r.n_legs());
    int max_cand = 0, touched_boxes = 0;
    for (int block = 0; block < 150; ++block) {  // 3 s
        for (double& s : speeds) s = (u() < 0.5 ? -1 : 1) * r.leg_speed;
        for (World* w : {&on, &off, &flat}) w->step(speeds.data(), 40);
        ASSERT_TRUE(same(on, off)) << "block " << block;
        max_cand = std::max(max_cand, on.candidates());
        for (const Vec3& f : on.contact_forces()) touched_boxes += std::hypot(f.x, f.y) > 0.5 * std::fabs(f.z);
    }
    EXPECT_EQ(off.candidates(), t.size() - 1);
    EXPECT_LT(max_cand, (t.size() - 1) / 10);  // far terrain is not looked at
    EXPECT_GT(std::fabs(on.state().position.x - flat.state().position.x), 0.01);  // the boards mattered
    EXPECT_GT(touched_boxes, 0);  // steep contact forces: board edges and sides, not the floor
    EXPECT_GT(on.state().position.x, -0.5);  // it travelled across the piles
}

// Primitives added far away cost nothing: the neighbour list near the robot is the same.
TEST(BroadPhase, ListIgnoresFarTerrain) {
    const Robot r = tripod();
    Terrain near_only, with_far;
    for (Terrain* t : {&near_only, &with_far}) {
        t->add_plane({0, 0, 1}, 0.0);
        t->add_box({0.5, 0, 0.01}, {0.2, 0.1, 0.01}, Mat3{});
    }
    for (int k = 0; k < 5000; ++k) with_far.add_box({5.0 + 0.01 * k, 3.0, 0.01}, {0.2, 0.1, 0.01}, Mat3{});
    World a(r, near_only, ContactParams{}, 5e-4), b(r, with_far, ContactParams{}, 5e-4);
    const double u[4] = {0, 0, 0, 0};
    for (World* w : {&a, &b}) {
        w->reset({0, 0, geometric_height(r)}, {1, 0, 0, 0}, nullptr, {}, {});
        w->step(u, 10);
    }
    EXPECT_EQ(a.candidates(), 1);
    EXPECT_EQ(b.candidates(), 1);
    EXPECT_TRUE(same(a, b));
}

namespace {
// Tripod at rest on `t` after 10 s; returns the mean overlap of its three feet below the geometric rest.
double rest_overlap(const Terrain& t, double top) {
    const Robot r = tripod();
    World w(r, t, ContactParams{}, 5e-4);
    w.reset({0, 0, top + geometric_height(r)}, {1, 0, 0, 0}, nullptr, {}, {});
    const double u[4] = {0, 0, 0, 0};
    w.step(u, 20000);
    return top + geometric_height(r) - w.state().position.z;
}
}  // namespace

// Two boards overlapping under all three feet, tops coplanar at 2 cm: one surface, so the static
// overlap is the weight share over k_n (0.30 mm) as on one board, not half of it (a sum of two).
TEST(Overlap, CoplanarBoardsAreOneSurface) {
    const double share = tripod().mass * 9.81 / 3.0 / ContactParams{}.k_n;
    Terrain one, two;
    for (Terrain* t : {&one, &two}) t->add_plane({0, 0, 1}, 0.0);
    one.add_box({0, 0, 0.01}, {1, 1, 0.01}, Mat3{});
    two.add_box({-0.2, 0, 0.01}, {1, 1, 0.01}, Mat3{});
    two.add_box({0.2, 0.1, 0.01}, {1, 1, 0.01}, yaw(0.4));
    EXPECT_NEAR(rest_overlap(one, 0.02), share, 0.01 * share);
    EXPECT_NEAR(rest_overlap(two, 0.02), share, 0.01 * share);
}

// A tripod pushed sideways so it slides from one board onto the overlapping next (tops coplanar):
// the acting primitive changes under each foot, and with the tangential history carried across the
// run is bit-identical to the same slide on a single board covering both.
TEST(Overlap, HistoryCarriedAcrossCoplanarBoards) {
    const Robot r = tripod();
    Terrain one, two;
    for (Terrain* t : {&one, &two}) t->add_plane({0, 0, 1}, 0.0);
    one.add_box({0, 0, 0.01}, {1.5, 1.5, 0.01}, Mat3{});
    two.add_box({-0.6, 0, 0.01}, {0.9, 1.5, 0.01}, Mat3{});  // x in [-1.5, 0.3]
    two.add_box({0.6, 0, 0.01}, {0.9, 1.5, 0.01}, Mat3{});   // x in [-0.3, 1.5]
    World a(r, one, ContactParams{}, 5e-4), b(r, two, ContactParams{}, 5e-4);
    const double u[4] = {0, 0, 0, 0};
    for (World* w : {&a, &b}) {
        w->reset({-0.3, 0, 0.02 + geometric_height(r)}, {1, 0, 0, 0}, nullptr, {}, {});
        w->step(u, 4000);  // settle, then push past friction along x, then let it stick again
        w->set_external_wrench({14.0, 0, 0}, {0, 0, 0});
        w->step(u, 2000);
        w->set_external_wrench({2.0, 0, 0}, {0, 0, 0});
        w->step(u, 2000);
    }
    EXPECT_GT(b.state().position.x, 0.5);  // every foot crossed both board edges
    EXPECT_TRUE(same(a, b));
}

// A foot pressed into the inner corner of a step (floor and the board's side, normals 90 deg apart)
// keeps both contacts: the merge is for one surface only.
TEST(Overlap, ConcaveCornerKeepsBothContacts) {
    Robot r;
    r.dirs = {{0, 0, -1}};
    r.leg_max = r.leg_min;
    Terrain t;
    t.add_plane({0, 0, 1}, 0.0);
    const double wall = 0.012;  // the box's face is 12 mm from the foot centre: 3 mm overlap
    t.add_box({wall + 0.1, 0, 0.05}, {0.1, 0.5, 0.05}, Mat3{});
    World w(r, t, ContactParams{}, 5e-4, {0, 0, 0});
    const double z = r.leg_min - r.foot_radius + 0.013;  // 2 mm into the floor
    w.reset({0, 0, z}, {1, 0, 0, 0}, nullptr, {}, {});
    const double u[1] = {0};
    w.step(u, 1);
    const Vec3 f = w.contact_forces()[0];
    const ContactParams c;
    EXPECT_NEAR(f.z, c.k_n * 0.002, 0.05 * c.k_n * 0.002);   // floor, at rest velocity ~0
    EXPECT_NEAR(f.x, -c.k_n * 0.003, 0.05 * c.k_n * 0.003);  // wall pushes back along -x
}

// The per-foot sublists of the neighbour list: a 12-leg robot rolled over a dense pile (more boards
// within a few cm of a foot than a sublist holds, so the fallback to the robot's list runs too) and
// over sparse boards (sublists rebuilt as the feet move): bit-identical to testing every primitive.
TEST(BroadPhase, FootSublistsBitIdentical) {
    const Robot r = fibonacci(12);
    Terrain t = piles(40, 1.0, 11);
    Lcg g{5};
    for (int k = 0; k < 60; ++k)  // a dense pile at the start: thin boards every 3 mm, all overlapping
        t.add_box({0.02 * (g() - 0.5), 0.02 * (g() - 0.5), 0.0015 + 0.003 * k}, {0.1, 0.06, 0.0015}, yaw(3.0 * g()));
    World on(r, t, ContactParams{}, 5e-4, {0, 0, -9.81}, true);
    World off(r, t, ContactParams{}, 5e-4, {0, 0, -9.81}, false);
    for (World* w : {&on, &off}) {
        w->reset({0, 0, 0.45}, {1, 0, 0, 0}, nullptr, {0.5, -0.1, 0}, {0, 0, 0});
        w->set_external_wrench({3.0, -0.5, 0}, {0, 0, 0});
    }
    Lcg u{9};
    std::vector<double> speeds(r.n_legs());
    for (int block = 0; block < 100; ++block) {  // 2 s
        for (double& s : speeds) s = (u() < 0.5 ? -1 : 1) * r.leg_speed;
        for (World* w : {&on, &off}) w->step(speeds.data(), 40);
        ASSERT_TRUE(same(on, off)) << "block " << block;
    }
    EXPECT_GT(std::fabs(on.state().position.x), 0.3);  // it left the pile
}

// Each foot's own top (the highest padded top of its sublist): a foot above it, though below the
// tallest top in the robot's list, takes the one-plane path or none. Tall posts among low boards keep
// the robot's top high while the feet walk the floor and the boards beside them: bit-identical to
// testing every primitive (broad phase off, which has no sublists and no per-foot top).
TEST(BroadPhase, FootTopBelowTheTallestTopBitIdentical) {
    const Robot r = fibonacci(12);
    Terrain t;
    t.add_plane({0, 0, 1}, 0.0);
    Lcg g{21};
    for (int k = 0; k < 80; ++k)  // low boards, 1-2 cm thick, over 2 x 2 m
        t.add_box({2.0 * g() - 0.6, 2.0 * g() - 1.0, 0.005}, {0.12, 0.05, 0.005 + 0.005 * g()}, yaw(3.0 * g()));
    for (int k = 0; k < 30; ++k)  // thin posts 0.4 m tall: the robot's list always holds one
        t.add_box({2.0 * g() - 0.6, 2.0 * g() - 1.0, 0.2}, {0.01, 0.01, 0.2}, Mat3{});
    World on(r, t, ContactParams{}, 5e-4, {0, 0, -9.81}, true);
    World off(r, t, ContactParams{}, 5e-4, {0, 0, -9.81}, false);
    World floor_only(r, piles(0, 1.0, 1), ContactParams{}, 5e-4, {0, 0, -9.81}, true);
    for (World* w : {&on, &off, &floor_only}) {
        w->reset({-0.4, 0, 0.45}, {1, 0, 0, 0}, nullptr, {0.4, 0.05, 0}, {0, 0, 0});
        w->set_external_wrench({3.0, 0.4, 0}, {0, 0, 0});
    }
    Lcg u{4};
    std::vector<double> speeds(r.n_legs());
    int min_cand = 1 << 30;
    for (int block = 0; block < 100; ++block) {  // 2 s
        for (double& s : speeds) s = (u() < 0.5 ? -1 : 1) * r.leg_speed;
        for (World* w : {&on, &off, &floor_only}) w->step(speeds.data(), 40);
        ASSERT_TRUE(same(on, off)) << "block " << block;
        if (block >= 5) min_cand = std::min(min_cand, on.candidates());
    }
    EXPECT_GE(min_cand, 8);  // every foot used its sublist (World::kFootListFrom)
    EXPECT_GT(std::fabs(on.state().position.x - floor_only.state().position.x), 0.01);  // the boards mattered
    EXPECT_GT(on.state().position.x, 0.0);  // it travelled
}

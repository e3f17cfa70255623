#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>

#include "echinus/terrain.hpp"

using namespace echinus;

TEST(Terrain, PlaneDistanceAndNormal) {
    Terrain t;
    t.add_plane({0, 0, 2}, 1.0);  // 2 z = 1, normalised to z = 0.5
    const SurfacePoint s = t.query(0, {1, 2, 0.8}, 0.0);
    EXPECT_NEAR(s.distance, 0.3, 1e-15);
    EXPECT_DOUBLE_EQ(s.normal.z, 1.0);
}

TEST(Terrain, TiltedPlane) {
    Terrain t;
    const double a = 0.3;
    t.add_plane({std::sin(a), 0, std::cos(a)}, 0.0);
    const SurfacePoint s = t.query(0, {0, 0, 1}, 0.0);
    EXPECT_NEAR(s.distance, std::cos(a), 1e-15);
}

TEST(Terrain, BoxOutsideFaceEdgeAndInside) {
    Terrain t;
    Mat3 R;  // yaw 90 deg: local x -> world y
    R.m[0][0] = 0; R.m[0][1] = -1; R.m[1][0] = 1; R.m[1][1] = 0;
    t.add_box({1, 0, 0.1}, {0.3, 0.1, 0.1}, R);
    // Above the top face.
    SurfacePoint s = t.query(0, {1, 0.2, 0.5}, 1.0);
    EXPECT_NEAR(s.distance, 0.3, 1e-12);
    EXPECT_NEAR(s.normal.z, 1.0, 1e-12);
    // Beside the long side: local y half-extent 0.1 lies along world -x.
    s = t.query(0, {1.5, 0, 0.1}, 1.0);
    EXPECT_NEAR(s.distance, 0.4, 1e-12);
    EXPECT_NEAR(s.normal.x, 1.0, 1e-12);
    // Off an edge: distance to the edge line.
    s = t.query(0, {1.2, 0, 0.3}, 1.0);
    EXPECT_NEAR(s.distance, std::sqrt(0.1 * 0.1 + 0.1 * 0.1), 1e-12);
    EXPECT_NEAR(s.normal.x, std::sqrt(0.5), 1e-12);
    EXPECT_NEAR(s.normal.z, std::sqrt(0.5), 1e-12);
    // Inside: negative, nearest face (top, 0.02 away).
    s = t.query(0, {1, 0, 0.18}, 1.0);
    EXPECT_NEAR(s.distance, -0.02, 1e-12);
    EXPECT_NEAR(s.normal.z, 1.0, 1e-12);
    // Broad phase: far away answers +inf.
    s = t.query(0, {10, 0, 0}, 0.05);
    EXPECT_TRUE(std::isinf(s.distance));
}

TEST(Terrain, HeightfieldPlanarRampIsExact) {
    // h = 0.5 x: a plane tilted by atan(0.5); the distance must be the true perpendicular distance.
    Terrain t;
    std::vector<double> h;
    const int nx = 5, ny = 4;
    for (int i = 0; i < nx; ++i)
        for (int j = 0; j < ny; ++j) h.push_back(0.5 * (i * 0.25));
    t.add_heightfield(h, nx, ny, 0.25, 0.0, 0.0);
    const Vec3 p{0.5, 0.3, 1.0};
    const SurfacePoint s = t.query(0, p, 10.0);
    const double expect = (1.0 - 0.25) / std::sqrt(1.25);
    EXPECT_NEAR(s.distance, expect, 1e-12);
    EXPECT_NEAR(s.normal.x, -0.5 / std::sqrt(1.25), 1e-12);
    // Outside the grid: no surface.
    EXPECT_TRUE(std::isinf(t.query(0, {-1, 0, 0}, 10.0).distance));
}

// A foot pressed deeper than half a thin board's thickness keeps the face it entered by.
TEST(Terrain, BoxHintKeepsTheEntryFace) {
    Terrain t;
    t.add_box({0, 0, 0.01}, {0.5, 0.5, 0.01}, Mat3{});  // a 2 cm board
    const Vec3 p{0.1, 0.0, 0.004};                       // 1.6 cm below the top, 0.4 cm above the floor
    SurfacePoint nearest = t.query(0, p, 1.0);
    EXPECT_NEAR(nearest.normal.z, -1.0, 1e-12);  // without history: the bottom face is nearer
    SurfacePoint hinted = t.query(0, p, 1.0, {0, 0, 1});
    EXPECT_NEAR(hinted.normal.z, 1.0, 1e-12);
    EXPECT_NEAR(hinted.distance, -0.016, 1e-12);
    // Outside the box the hint changes nothing.
    EXPECT_NEAR(t.query(0, {0.1, 0, 0.05}, 1.0, {1, 0, 0}).distance, 0.03, 1e-12);
}

// A steep heightfield cell: a foot touching its slope is not skipped by the broad phase.
TEST(Terrain, HeightfieldBroadPhaseUsesTheSlope) {
    Terrain t;
    t.add_heightfield({0.0, 0.0, 0.3, 0.3}, 2, 2, 0.1, 0.0, 0.0);  // 72 deg ramp along x
    const double rs = 0.015;
    const Vec3 p{0.099, 0.05, 0.3 + 0.0151};  // above hmax by more than r_s, yet near the slope
    const SurfacePoint exact = t.fields[0].query(p);
    ASSERT_LT(exact.distance, rs);
    EXPECT_NEAR(t.query(0, p, rs).distance, exact.distance, 1e-15);
}

TEST(Terrain, PlaneOffsetScalesWithTheNormal) {
    Terrain t;
    t.add_plane({0, 0, 2}, 1.0);  // 2 z = 1: the ground is at z = 0.5
    EXPECT_NEAR(t.query(0, {0, 0, 0.5}, 0.0).distance, 0.0, 1e-15);
}

// A box query with a finite reach answers +inf only where the exact distance exceeds the reach, and
// otherwise the same bits as the query without one (the early out changes no result it keeps).
TEST(Terrain, BoxReachEarlyOutIsExact) {
    Mat3 R;  // yaw 0.7, pitch-free: an oriented board
    const double a = 0.7;
    R.m[0][0] = std::cos(a); R.m[0][1] = -std::sin(a);
    R.m[1][0] = std::sin(a); R.m[1][1] = std::cos(a);
    Terrain t;
    t.add_box({0.3, -0.2, 0.05}, {0.25, 0.08, 0.05}, R);
    const Box& b = t.boxes[0];
    uint64_t s = 42;
    auto u = [&] { s = s * 6364136223846793005ULL + 1442695040888963407ULL; return static_cast<double>(s >> 11) * (1.0 / 9007199254740992.0); };
    int far = 0, kept = 0;
    for (int k = 0; k < 20000; ++k) {
        const Vec3 p{0.3 + 0.8 * (u() - 0.5), -0.2 + 0.8 * (u() - 0.5), 0.05 + 0.4 * (u() - 0.5)};
        const Vec3 hint = (k % 3 == 0) ? Vec3{0, 0, 1} : Vec3{};
        const double reach = 0.02 + 0.03 * u();
        const SurfacePoint full = b.query(p, hint), cut = b.query(p, hint, reach);
        if (std::isinf(cut.distance)) {
            ++far;
            EXPECT_GT(full.distance, reach);
        } else {
            ++kept;
            EXPECT_EQ(std::memcmp(&full, &cut, sizeof full), 0);
        }
    }
    EXPECT_GT(far, 1000);
    EXPECT_GT(kept, 1000);
}

// The pile detour (detour.hpp) on a scripted stall, as tests/test_detour.py scripts its Python twin.
// Bit-equality with the Python reference in the closed loop is tested in tests/test_detour.py.
#include <gtest/gtest.h>

#include <cmath>

#include "echinus/detour.hpp"
#include "fixtures.hpp"

using namespace echinus;
using echinus_test::line;

namespace {
const double flat[2] = {0.0, 0.0};  // the ground's rise the slope guard reads (off in these tests)
}  // namespace

TEST(Detour, OffDoesNothing) {
    const loop::Polyline r = line(3.0, 4);
    loop::Detour d;  // cfg.time < 0
    double h = 7.0;
    const double p[2] = {1.0, 0.0};
    for (int k = 0; k < 100; ++k) EXPECT_FALSE(d.update(r, 1.0, 1.0 * k, p, flat, h));
    EXPECT_EQ(h, 7.0);
    EXPECT_EQ(d.count, 0);
}

TEST(Detour, SideWaypointThenRejoinThenTheOtherSideFurtherOut) {
    const loop::Polyline r = line(3.0, 4);
    loop::Detour d;
    d.cfg = loop::DetourParams{5.0, 0.05, 0.4, 0.3, 0.6, 0.1, 30.0, 0.5};
    double h = 0;
    const double p[2] = {1.0, 0.05};  // left of the route
    EXPECT_FALSE(d.update(r, 1.0, 0.0, p, flat, h));
    EXPECT_FALSE(d.update(r, 1.0, 5.0, p, flat, h));  // not yet longer than `time`
    EXPECT_TRUE(d.update(r, 1.0, 5.1, p, flat, h));
    EXPECT_EQ(d.side, 1);
    EXPECT_NEAR(d.wp[0], 1.3, 1e-12);
    EXPECT_NEAR(d.wp[1], 0.4, 1e-12);
    EXPECT_NEAR(h, std::atan2(0.35, 0.3), 1e-12);
    const double near_wp[2] = {1.3, 0.35};  // within reach: on to the rejoin point (1.6, 0)
    EXPECT_TRUE(d.update(r, 1.3, 10.0, near_wp, flat, h));
    EXPECT_EQ(d.leg, 1);
    EXPECT_NEAR(h, std::atan2(-0.35, 0.3), 1e-12);
    const double q[2] = {1.4, 0.3};
    EXPECT_FALSE(d.update(r, 1.4, 40.0, q, flat, h));  // the limit: abandoned
    EXPECT_FALSE(d.update(r, 1.4, 40.1, q, flat, h));  // progress since the stall: the watch restarts
    EXPECT_TRUE(d.update(r, 1.4, 45.2, q, flat, h));   // stalled again before the rejoin point
    EXPECT_EQ(d.side, -1);
    EXPECT_NEAR(d.wp[1], -0.6, 1e-12);  // 1.5 x the offset
    EXPECT_FALSE(d.update(r, 1.4, 75.3, q, flat, h));  // abandoned, no progress since the stall:
    EXPECT_TRUE(d.update(r, 1.4, 75.4, q, flat, h));   // the next one at once, the side flipped, 2 x out
    EXPECT_EQ(d.side, 1);
    EXPECT_NEAR(d.wp[1], 0.8, 1e-12);
    const double past[2] = {1.95, 0.0};
    EXPECT_FALSE(d.update(r, 1.95, 80.0, past, flat, h));  // past the rejoin point: done
    EXPECT_FALSE(d.active);
    EXPECT_EQ(d.tries, 0);
    EXPECT_EQ(d.count, 3);
}

TEST(Detour, SlopeGuardHoldsBackStartsWhileTheGroundReadsSteep) {
    const loop::Polyline r = line(3.0, 4);
    loop::Detour d;
    // the guard at sin 0.06, the rise low-passed as a vector over 2 s
    d.cfg = loop::DetourParams{5.0, 0.05, 0.4, 0.3, 0.6, 0.1, 30.0, 0.5, 0.06, 2.0};
    double h = 0;
    const double p[2] = {1.0, 0.05};
    const double up[2] = {0.06, 0.08}, down[2] = {-0.06, -0.08}, flatter[2] = {0.024, 0.032};
    EXPECT_FALSE(d.update(r, 1.0, 0.0, p, up, h));  // the first reading as it is: |(0.06, 0.08)| = 0.1
    EXPECT_NEAR(d.incline, 0.1, 1e-15);
    EXPECT_FALSE(d.update(r, 1.0, 5.5, p, up, h));  // stalled past `time`, but on a slope
    EXPECT_FALSE(d.active);
    EXPECT_EQ(d.guarded, 1);
    EXPECT_FALSE(d.update(r, 1.0, 6.5, p, flatter, h));  // g = 0.1 + 0.5 (0.04 - 0.1) = 0.07 along (3, 4) / 5
    EXPECT_NEAR(d.incline, 0.07, 1e-15);
    EXPECT_EQ(d.guarded, 2);
    EXPECT_TRUE(d.update(r, 1.0, 7.0, p, down, h));  // opposite readings cancel: 0.07 - 0.25 (0.1 + 0.07) = 0.0275
    EXPECT_NEAR(d.incline, 0.0275, 1e-15);
    EXPECT_EQ(d.count, 1);
    EXPECT_TRUE(d.update(r, 1.0, 7.5, p, up, h));  // a detour under way goes on whatever the ground
    loop::Detour off;  // the guard off: the ground reading is ignored
    off.cfg = loop::DetourParams{5.0, 0.05, 0.4, 0.3, 0.6, 0.1, 30.0, 0.5};
    EXPECT_FALSE(off.update(r, 1.0, 0.0, p, up, h));
    EXPECT_TRUE(off.update(r, 1.0, 5.5, p, up, h));
    EXPECT_EQ(off.incline, 0.0);
}

// The pile detour (detour.hpp) on a scripted stall, as tests/test_detour.py scripts its Python twin.
// Bit-equality with the Python reference in the closed loop is tested in tests/test_detour.py.
#include <gtest/gtest.h>

#include <cmath>

#include "echinus/detour.hpp"
#include "fixtures.hpp"

using namespace echinus;
using echinus_test::line;

TEST(Detour, OffDoesNothing) {
    const loop::Polyline r = line(3.0, 4);
    loop::Detour d;  // cfg.time < 0
    double h = 7.0;
    const double p[2] = {1.0, 0.0};
    for (int k = 0; k < 100; ++k) EXPECT_FALSE(d.update(r, 1.0, 1.0 * k, p, h));
    EXPECT_EQ(h, 7.0);
    EXPECT_EQ(d.count, 0);
}

TEST(Detour, SideWaypointThenRejoinThenTheOtherSideFurtherOut) {
    const loop::Polyline r = line(3.0, 4);
    loop::Detour d;
    d.cfg = loop::DetourParams{5.0, 0.05, 0.4, 0.3, 0.6, 0.1, 30.0, 0.5};
    double h = 0;
    const double p[2] = {1.0, 0.05};  // left of the route
    EXPECT_FALSE(d.update(r, 1.0, 0.0, p, h));
    EXPECT_FALSE(d.update(r, 1.0, 5.0, p, h));  // not yet longer than `time`
    EXPECT_TRUE(d.update(r, 1.0, 5.1, p, h));
    EXPECT_EQ(d.side, 1);
    EXPECT_NEAR(d.wp[0], 1.3, 1e-12);
    EXPECT_NEAR(d.wp[1], 0.4, 1e-12);
    EXPECT_NEAR(h, std::atan2(0.35, 0.3), 1e-12);
    const double near_wp[2] = {1.3, 0.35};  // within reach: on to the rejoin point (1.6, 0)
    EXPECT_TRUE(d.update(r, 1.3, 10.0, near_wp, h));
    EXPECT_EQ(d.leg, 1);
    EXPECT_NEAR(h, std::atan2(-0.35, 0.3), 1e-12);
    const double q[2] = {1.4, 0.3};
    EXPECT_FALSE(d.update(r, 1.4, 40.0, q, h));  // the limit: abandoned
    EXPECT_FALSE(d.update(r, 1.4, 40.1, q, h));  // progress since the stall: the watch restarts
    EXPECT_TRUE(d.update(r, 1.4, 45.2, q, h));   // stalled again before the rejoin point
    EXPECT_EQ(d.side, -1);
    EXPECT_NEAR(d.wp[1], -0.6, 1e-12);  // 1.5 x the offset
    EXPECT_FALSE(d.update(r, 1.4, 75.3, q, h));  // abandoned, no progress since the stall:
    EXPECT_TRUE(d.update(r, 1.4, 75.4, q, h));   // the next one at once, the side flipped, 2 x out
    EXPECT_EQ(d.side, 1);
    EXPECT_NEAR(d.wp[1], 0.8, 1e-12);
    const double past[2] = {1.95, 0.0};
    EXPECT_FALSE(d.update(r, 1.95, 80.0, past, h));  // past the rejoin point: done
    EXPECT_FALSE(d.active);
    EXPECT_EQ(d.tries, 0);
    EXPECT_EQ(d.count, 3);
}

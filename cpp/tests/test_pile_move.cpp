// The pile move (pile_move.hpp) on a scripted stall, as tests/test_pile_move.py scripts its Python twin.
// Bit-equality with the Python reference in the closed loop is tested in tests/test_pile_move.py.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "echinus/pile_move.hpp"
#include "fixtures.hpp"

using namespace echinus;
using echinus_test::line;

TEST(PileMove, OffDoesNothing) {
    const loop::Polyline r = line(3.0, 4);
    loop::PileMove m;  // cfg.time < 0
    m.dirs = {0.0, 0.0, -1.0};
    const double p[2] = {1.0, 0.0}, q[4] = {1.0, 0.0, 0.0, 0.0};
    double u[1] = {7.0};
    for (int k = 0; k < 100; ++k) m.update(r, 1.0, 1.0 * k, p);
    EXPECT_FALSE(m.command(q, 0.0, 0.01, u));
    EXPECT_EQ(u[0], 7.0);
    EXPECT_EQ(m.count, 0);
}

TEST(PileMove, FieldInTheHeadingFrameThenTheLawAgain) {
    const loop::Polyline r = line(3.0, 4);
    loop::PileMove m;
    m.cfg.time = 5.0;
    m.cfg.phase = 0.5;
    m.cfg.speed = 0.02;
    m.cfg.phases = 2;
    const double w[2][4] = {{0.1, 2.0, 0.0, 0.0}, {0.0, 0.0, -1.0, 0.5}};
    std::copy(&w[0][0], &w[0][0] + 8, &m.cfg.w[0][0]);
    m.dirs = {0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0};  // down, +x, +y (body = world: level)
    const double q[4] = {1.0, 0.0, 0.0, 0.0};
    const double right[2] = {1.0, -0.05};
    m.update(r, 1.0, 0.0, right);
    m.update(r, 1.0, 5.0, right);
    EXPECT_FALSE(m.active);  // not yet longer than `time`
    m.update(r, 1.0, 5.1, right);
    ASSERT_TRUE(m.active);
    EXPECT_EQ(m.ws[1][3], -0.5);  // right of the route: side -1
    double u[3];
    ASSERT_TRUE(m.command(q, 0.0, 0.01, u));
    EXPECT_DOUBLE_EQ(u[0], 0.02);        // clip(0.1 + 2 x 1) = 1
    EXPECT_DOUBLE_EQ(u[1], 0.02 * 0.1);  // horizontal legs: the bias
    for (int k = 0; k < 49; ++k) ASSERT_TRUE(m.command(q, 0.0, 0.01, u));
    ASSERT_TRUE(m.command(q, 0.0, 0.01, u));  // phase 1 at heading 0: -ahead - 0.5 lateral (left)
    EXPECT_NEAR(u[0], 0.0, 1e-15);
    EXPECT_NEAR(u[1], -0.02, 1e-15);
    EXPECT_NEAR(u[2], -0.01, 1e-15);
    for (int k = 0; k < 49; ++k) ASSERT_TRUE(m.command(q, 0.0, 0.01, u));
    EXPECT_FALSE(m.command(q, 0.0, 0.01, u));  // two phases of 0.5 s: 100 ticks, then the law
    EXPECT_FALSE(m.active);
    const double on[2] = {1.0, 0.0};
    m.update(r, 1.0, 11.0, on);  // the watch restarted at the move's end (6.1 s)
    EXPECT_FALSE(m.active);
    m.update(r, 1.0, 11.2, on);
    EXPECT_TRUE(m.active);
    EXPECT_EQ(m.count, 2);
}

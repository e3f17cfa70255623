// The tracker of Fig. 6 (tracker.hpp) against closed forms: the closest point, the circle rule, progress.
// Bit-equality with the Python reference is tested in tests/test_control.py.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "echinus/tracker.hpp"
#include "fixtures.hpp"

using namespace echinus;
using echinus_test::line;

TEST(Tracker, ClosestPointOnALineIsTheFootOfThePerpendicular) {
    const loop::Polyline r = line(2.0, 4);
    double s = 0, foot[2], d = 0;
    const double q[2] = {0.7, 0.3};
    r.closest(q, 0.0, 2.0, s, foot, d);
    EXPECT_DOUBLE_EQ(s, 0.7);
    EXPECT_DOUBLE_EQ(foot[0], 0.7);
    EXPECT_DOUBLE_EQ(d, 0.3);
    r.closest(q, 1.0, 2.0, s, foot, d);  // the window starts ahead: the nearest point is its start
    EXPECT_DOUBLE_EQ(s, 1.0);
    EXPECT_NEAR(d, std::hypot(0.3, 0.3), 1e-15);
}

TEST(Tracker, CircleRuleHeadsToTheLookaheadCircle) {
    loop::Tracker t;
    t.path = line(2.0, 20);
    t.lookahead = 0.2;
    double h = 0;
    int mode = 0;
    const double p[2] = {0.5, 0.1};  // 0.1 off the line, inside L: the target is where |x - p| = L on the line
    EXPECT_FALSE(t.update(p, h, mode));
    EXPECT_EQ(mode, loop::Mode::follow);
    EXPECT_NEAR(h, std::atan2(-0.1, std::sqrt(0.04 - 0.01)), 1e-12);
    const double far[2] = {1.0, 0.5};  // beyond L: straight to the closest point
    t.update(far, h, mode);
    EXPECT_EQ(mode, loop::Mode::approach);
    EXPECT_NEAR(h, -M_PI / 2, 1e-12);
    const double end[2] = {1.99, 0.0};
    EXPECT_TRUE(t.update(end, h, mode));
}

TEST(Tracker, ProgressNeverDecreases) {
    loop::Tracker t;
    t.path = line(2.0, 20);
    double h = 0;
    int mode = 0;
    const double a[2] = {1.0, 0.0}, b[2] = {0.5, 0.0};
    t.update(a, h, mode);
    const double s = t.progress;
    t.update(b, h, mode);
    EXPECT_EQ(t.progress, s);
    EXPECT_EQ(mode, loop::Mode::approach);  // behind its progress: straight to the path ahead of it
    EXPECT_NEAR(h, 0.0, 1e-12);
}

// The yaw alignment (yaw_align.hpp) on pure rolling, where its odometry is exact.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "echinus/math.hpp"
#include "echinus/yaw_align.hpp"

using namespace echinus;

namespace {
Quat axis_angle(double x, double y, double z, double a) {
    const double s = std::sin(0.5 * a);
    return {std::cos(0.5 * a), s * x, s * y, s * z};
}
}  // namespace

// A ball of height h rolling without slip along a heading that turns (the odometry's model exactly), its
// IMU reading q_z(A) q_true: every window's angle is A, the estimate too; a frozen IMU gives none.
TEST(YawAlign, YawAlignRecoversTheOffsetOfPureRolling) {
    const double h = 0.17, tick = 0.01, step = 0.04 * tick;
    for (const double A : {0.5, -1.6, 3.0}) {
        for (const bool frozen : {false, true}) {
            loop::YawAlign ya;
            loop::YawAlignParams c;
            c.enabled = true;
            c.height = h;
            ya.configure(c, 4);
            Quat q{1, 0, 0, 0};
            const Quat qa = axis_angle(0, 0, 1, A);
            const Quat q0 = qa * q;
            double p[2] = {0.0, 0.0}, th = 0.3;
            int changes = 0;
            for (long k = 0; k < 3000; ++k) {
                const double t = static_cast<double>(k) * tick;
                const Quat m = frozen ? q0 : qa * q;
                const double r[4] = {m.w, m.x, m.y, m.z};
                ya.imu(r);
                if (k % 3 == 0) changes += ya.frame(t, p, t, tick);
                q = axis_angle(-std::sin(th), std::cos(th), 0.0, step / h) * q;
                p[0] += step * std::cos(th);
                p[1] += step * std::sin(th);
                th += 0.2 * tick;
            }
            EXPECT_GE(ya.windows(), 6);
            if (frozen) {
                EXPECT_EQ(ya.used(), 0);
                EXPECT_FALSE(ya.ready());
            } else {
                EXPECT_EQ(ya.used(), ya.windows());
                EXPECT_EQ(changes, ya.used());
                EXPECT_NEAR(std::remainder(ya.estimate() - A, 2.0 * 3.141592653589793), 0.0, 1e-9) << A;
            }
        }
    }
}

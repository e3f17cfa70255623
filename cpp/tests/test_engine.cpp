// The compiled closed loop (engine.hpp): the camera's latency and dropout against their definitions,
// events, IMU faults, the fell rule and GaitDrive's yaw alignment. Bit-equality with the Python
// reference is tested in tests/test_control.py.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "echinus/engine.hpp"
#include "fixtures.hpp"

using namespace echinus;
using echinus_test::line;
using echinus_test::tripod;

namespace {
// A drive that commands nothing: the robot stands still.
struct Still final : loop::Drive {
    int kicks = 0;
    void tick(loop::Plant& p, const double*, double, double, long steps, double* u) override {
        for (int i = 0; i < 4; ++i) u[i] = 0.0;
        p.step(u, steps);
    }
    void kick(double) override { ++kicks; }
};
}  // namespace

// The tripod released 0.3 m above flat ground at rest, dt = 1 ms.
static World tripod_dropped_on_flat() {
    Terrain flat;
    flat.add_plane({0, 0, 1}, 0.0);
    World w(tripod(), flat, ContactParams{}, 1e-3);
    w.reset({0, 0, 0.3}, {1, 0, 0, 0}, nullptr, {0, 0, 0}, {0, 0, 0});
    return w;
}

TEST(Engine, CameraLatencyDropoutAndTheFellRule) {
    World w = tripod_dropped_on_flat();
    const long n_max = 100;  // 1 s of 10 ms ticks
    loop::Engine e(4, 0.01, 10, 0.01, n_max, 0.0);
    e.tracker.path = line(2.0, 2);
    std::vector<std::uint8_t> lost(40, 0);
    lost[2] = 1;  // the third capture is dropped
    std::vector<double> noise(80, 0.0), imu(8 * n_max, 0.0), cam(2 * n_max, NAN), pos(3 * n_max);
    for (long k = 0; k < n_max; ++k) imu[8 * k] = imu[8 * k + 4] = 1.0;  // identity errors
    e.camera = loop::CameraModel{20.0, 0.1, lost.data(), noise.data(), 40};
    e.configure_camera_queue();
    e.set_imu(imu.data(), 0, n_max);
    e.rec.camera = cam.data();
    e.rec.position = pos.data();
    e.terrain = &w.terrain();
    e.events.push_back({0.5, loop::EventKind::wrench, {0, 0, -3e4}, {0, 0, 0}});
    loop::WorldPlant plant(w);
    Still drive;
    EXPECT_EQ(e.run(plant, drive), loop::Stop::finished);
    // 20 Hz captures at 0, 0.05, ... delivered 0.1 s later (tick 10, 15, ...), capture 2 (tick 20) lost
    EXPECT_FALSE(std::isnan(cam[2 * 10]));
    EXPECT_FALSE(std::isnan(cam[2 * 15]));
    EXPECT_TRUE(std::isnan(cam[2 * 20]));
    EXPECT_FALSE(std::isnan(cam[2 * 25]));
    for (long k = 0; k < 10; ++k) EXPECT_TRUE(std::isnan(cam[2 * k]));
    // the downward force from 0.5 s drives the centre into the floor: "fell" on the first tick below 0
    EXPECT_EQ(e.outcome(), loop::Outcome::fell);
    const long k = e.tick_index();
    EXPECT_GT(k, 50);
    EXPECT_LT(pos[3 * (k - 1) + 2], 0.0);
    EXPECT_GE(pos[3 * (k - 2) + 2], 0.0);
}

// A drive that extends every leg and counts its calls (the law is not called while the legs are stopped).
struct Extend final : loop::Drive {
    int calls = 0;
    double last_q[4] = {0, 0, 0, 0};
    void tick(loop::Plant& p, const double* q, double, double, long steps, double* u) override {
        ++calls;
        for (int i = 0; i < 4; ++i) { u[i] = 0.05; last_q[i] = q[i]; }
        p.step(u, steps);
    }
    void kick(double) override {}
};

TEST(Engine, ImuFaultWindowsAndLegFaultEvents) {
    World w = tripod_dropped_on_flat();
    const Robot& r = w.robot();
    const long n_max = 100;
    loop::Engine e(4, 0.01, 10, 0.01, n_max, 0.0);
    e.tracker.path = line(2.0, 2);
    std::vector<std::uint8_t> lost(40, 1);  // no camera at all
    std::vector<double> noise(80, 0.0), imu(8 * n_max, 0.0), cmd(4 * n_max), legs(4 * n_max), q(4 * n_max);
    for (long k = 0; k < n_max; ++k) {  // a reading turning about z by 0.01 rad a tick: every tick differs
        imu[8 * k] = std::cos(0.005 * k);
        imu[8 * k + 3] = std::sin(0.005 * k);
        imu[8 * k + 4] = 1.0;
    }
    e.camera = loop::CameraModel{20.0, 0.0, lost.data(), noise.data(), 40};
    e.configure_camera_queue();
    e.set_imu(imu.data(), 0, n_max);
    e.rec.commands = cmd.data();
    e.rec.leg_lengths = legs.data();
    e.rec.imu = q.data();
    e.imu_faults.push_back({0.2, 0.3, loop::ImuFaultKind::imu_frozen});
    e.imu_faults.push_back({0.5, 0.8, loop::ImuFaultKind::imu_outage});
    e.events.push_back({0.0, loop::EventKind::leg_fault, {1, 0.0, 25.0}, {0, 0, 0}});  // leg 1 stuck
    e.events.push_back({0.0, loop::EventKind::leg_fault, {2, 0.5, 25.0}, {0, 0, 0}});  // leg 2 at half speed
    loop::WorldPlant plant(w);
    Extend drive;
    e.run(plant, drive);
    ASSERT_EQ(e.tick_index(), n_max);
    // frozen [0.2, 0.3): ticks 20..29 see tick 19's reading
    for (long k = 20; k < 30; ++k)
        for (int i = 0; i < 4; ++i) EXPECT_EQ(q[4 * k + i], q[4 * 19 + i]) << k;
    EXPECT_NE(q[4 * 30], q[4 * 19]);
    // outage [0.5, 0.8): the law on the last reading for the 0.1 s failsafe, then legs stopped (the
    // times as the loop computes them: t = k * tick; 0.6 - 0.5 < 0.1 in binary, so tick 60 still runs)
    int stopped = 0;
    for (long k = 50; k < 80; ++k) {
        const bool stop = static_cast<double>(k) * 0.01 - 0.5 >= 0.1;
        stopped += stop;
        for (int i = 0; i < 4; ++i) EXPECT_EQ(q[4 * k + i], q[4 * 49 + i]) << k;
        for (int i = 0; i < 4; ++i) EXPECT_EQ(cmd[4 * k + i], stop ? 0.0 : 0.05) << k;
    }
    EXPECT_GE(stopped, 19);
    EXPECT_LE(stopped, 20);
    EXPECT_EQ(drive.calls, n_max - stopped);
    // leg faults: leg 1 never moved, leg 2 at half of leg 0's rate (both free in the air: leg 3 points up)
    EXPECT_EQ(legs[4 * (n_max - 1) + 1], r.leg_min);
    const double up = legs[3 * 4 + 3] - r.leg_min, half = legs[3 * 4 + 2] - r.leg_min;  // after 4 ticks
    EXPECT_GT(up, 0.0);
    EXPECT_NEAR(half, 0.5 * up, 1e-12);
}

namespace {
Quat axis_angle(double x, double y, double z, double a) {
    const double s = std::sin(0.5 * a);
    return {std::cos(0.5 * a), s * x, s * y, s * z};
}
}  // namespace

// GaitDrive::align: the law at heading psi + yaw on q_z(yaw) q gives the legs of heading psi on q.
TEST(Engine, GaitDriveAlignIsTheFirmwaresYawAlign) {
    const Robot r = tripod();
    Terrain flat;
    flat.add_plane({0, 0, 1}, 0.0);
    World w1(r, flat, ContactParams{}, 1e-3), w2(r, flat, ContactParams{}, 1e-3);
    const Quat q = axis_angle(0.6, -0.8, 0.0, 0.7);
    const double yaw = 0.4;
    const Quat qy = axis_angle(0, 0, 1, yaw) * q;
    const double a[4] = {q.w, q.x, q.y, q.z}, b[4] = {qy.w, qy.x, qy.y, qy.z};
    std::vector<double> dirs;
    for (const Vec3& d : r.dirs) dirs.insert(dirs.end(), {d.x, d.y, d.z});
    const gait::Params<double> p = gait::make_params<double>(0.26, 1.31, 0.056, gait::Law::paper);
    loop::GaitDrive d1(p, dirs.data(), r.n_legs()), d2(p, dirs.data(), r.n_legs());
    d2.align(yaw);
    loop::WorldPlant p1(w1), p2(w2);
    std::vector<double> u1(r.n_legs()), u2(r.n_legs());
    for (const double psi : {0.0, 1.0, 2.5, -2.0}) {
        d1.tick(p1, a, psi, 0.01, 1, u1.data());
        d2.tick(p2, b, psi, 0.01, 1, u2.data());
        for (int i = 0; i < r.n_legs(); ++i) EXPECT_EQ(u1[i], u2[i]) << psi << " leg " << i;
    }
}

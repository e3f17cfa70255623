// Python twin: echinus.control.reference (run_reference, bit-equal; its controller: echinus.control.controller).
// echinus/engine.hpp -- the whole closed loop of Fig. 7, compiled (docs/control.md, "The loop").
//
// One control tick k (period tick = steps * dt, the IMU period) at t = k * tick, in this order:
//   1. scheduled events with time <= t: impulse / wrench on the plant, or a pause that hands control
//      back to Python (an obstacle appears: Python replans the path and calls set_route);
//   2. camera (rate, noise, latency queue, dropout): a capture of the true x, y if one is due; the
//      newest delivered frame, if any, goes to the tracker (Fig. 6), the heading deadband, the camera
//      progress watchdog (-> kick) and the stuck watchdog; done -> "reached";
//   3. IMU: the reading l (x) q_true (x) r, normalised (l = yaw drift, r = noise; drawn by Python);
//      the yaw alignment (YawAlign, when on) adds its rolling odometry and, with this tick's camera
//      frame, may update its estimate of the IMU's yaw off the camera frame -> drive.align(estimate);
//   4. the drive: the gait law (gait.hpp) on that reading and the plant stepped `steps` times (or
//      another law behind the Drive interface, e.g. the SIL firmware); while a pile move
//      (pile_move.hpp, off by default) runs, its leg speeds instead;
//   5. record the tick; fell = the centre is inside the terrain (signed distance < 0).
// Outcomes: reached, stuck, fell, timeout (n_max ticks). Every random number comes in from Python
// (echinus.control.sensors), so the Python reference (echinus.control.reference) consumes the same.
// The tick loop allocates nothing: buffers are sized in set_route / configure and by the caller.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include "echinus/detour.hpp"
#include "echinus/pile_move.hpp"
#include "echinus/gait.hpp"
#include "echinus/math.hpp"
#include "echinus/plant.hpp"
#include "echinus/terrain.hpp"
#include "echinus/tracker.hpp"
#include "echinus/yaw_align.hpp"

namespace echinus {
namespace loop {

// The law of one control tick: reads the IMU attitude q and the heading, writes the leg speeds it
// applied and steps the plant through the tick.
class Drive {
  public:
    virtual ~Drive() = default;
    virtual void tick(Plant& plant, const double q[4], double heading, double tick_dt, long steps, double* u) = 0;
    // The camera progress watchdog asks for a heading kick (as the law's own watchdog would start one).
    virtual void kick(double duration) = 0;
    // The yaw alignment's new estimate [rad] of the IMU's yaw off the camera frame (the IMU reads
    // q_z(yaw) q_true): from now on the law must see the true geometry, as the firmware does after a
    // YAW_ALIGN frame (docs/protocol.md): H(psi + yaw)^T R(q_z(yaw) q) = H(psi)^T R(q).
    virtual void align(double yaw) { (void)yaw; }
    // The heading [rad] of the route's tangent at the tracker's progress, after each camera update (the
    // policy's route turn signal; the law ignores it).
    virtual void route(double psi) { (void)psi; }
    // The ground's rise by the controller's own ground estimate, a horizontal vector whose length is the sine
    // of the inclination (the detour's slope guard); false when it keeps none.
    virtual bool ground(double x[2]) const { (void)x; return false; }
};

// A kick the loop orders (its stall watchdog, reference.kick in Python): the law turns the other way for
// `duration` unless a kick already runs. GaitDrive applies it to its law, PolicyDrive to the law underneath.
inline void kick_law(gait::State<double>& st, const gait::Params<double>& p, double duration) {
    if (st.kick_time <= 0.0) {
        st.sign = static_cast<signed char>(-st.sign);
        st.kick_time = gait::kick_length(st, p, duration);
        st.still_time = 0.0;
        st.progress = 0.0;
        if (p.dead_stalls > 0) gait::on_stall(st, duration);
    }
}

// The rise of a ground with upward normal n (not normalised): -n_xy / |n|, the uphill direction times the
// sine of the inclination (0 for n = 0).
inline void ground_rise(const double n[3], double x[2]) {
    const double nn = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    x[0] = nn > 1e-12 ? -n[0] / nn : 0.0;
    x[1] = nn > 1e-12 ? -n[1] / nn : 0.0;
}

class GaitDrive final : public Drive {
  public:
    GaitDrive(const gait::Params<double>& p, const double* dirs, int n) : p_(p), dirs_(dirs, dirs + 3 * n), n_(n) {
        gait::reset_state(st_);
    }
    void tick(Plant& plant, const double q[4], double heading, double tick_dt, long steps, double* u) override {
        gait::step(st_, p_, dirs_.data(), n_, q, aligned_ ? heading + yaw_ : heading, tick_dt, u);
        plant.step(u, steps);
    }
    // As the firmware's YAW_ALIGN: the heading the law sees is the host's plus yaw (the IMU's frame).
    void align(double yaw) override {
        yaw_ = yaw;
        aligned_ = true;
    }
    void kick(double duration) override { kick_law(st_, p_, duration); }
    // The traverse's low-passed ground normal (kept only with the traverse on), in the world frame.
    bool ground(double x[2]) const override {
        if (!(p_.law == gait::Law::omni && p_.traverse_grade > 0.0 && n_ <= gait::kMaxLegs)) return false;
        ground_rise(st_.ground, x);
        return true;
    }
    gait::State<double>& state() { return st_; }
    const gait::Params<double>& params() const { return p_; }

  private:
    gait::Params<double> p_;
    gait::State<double> st_;
    std::vector<double> dirs_;
    int n_;
    double yaw_ = 0.0;
    bool aligned_ = false;
};

// Sensor figures and random draws (echinus.control.sensors; drawn in Python from the run's seed).
struct CameraModel {
    double rate = 30.0, latency = 0.0;
    const std::uint8_t* lost = nullptr;  // per capture: 1 = dropped
    const double* noise = nullptr;        // per capture: x, y noise [m]
    long n_draws = 0;
};

struct ControllerConfig {
    double deadband = 0.0;         // [rad] heading deadband
    double stall_distance = 0.03;  // [m] camera watchdog
    double stall_smoothing = 0.5;  // [s]
    double stall_time = 3.0;       // [s]
    bool watchdog = true;          // camera watchdog kicks (law "omni")
    double kick_duration = 2.0;    // [s]
    double stuck_time = -1.0;      // [s] stuck watchdog: tracker progress gained < stuck_progress for this long; < 0 = off
    double stuck_progress = 0.05;  // [m]
};

enum EventKind : int { impulse = 0, wrench = 1, pause = 2, leg_fault = 3 };
struct Event {
    double time;  // [s] fires at the first tick with t >= time
    int kind;
    Vec3 a, b;    // impulse [N s] + angular impulse [N m s], or force [N] + torque [N m], or a leg
                  // fault: a = (leg, speed factor, force limit [N])
};

// An IMU fault window [start, end) [s] (echinus.sim.faults): frozen = the reading the law saw last is
// repeated; outage = no reading: the law runs on the last one for `failsafe` [s] (the firmware's
// IMU timeout), then every leg is stopped (speed 0, the law not called) until the IMU is back.
enum ImuFaultKind : int { imu_frozen = 0, imu_outage = 1 };
struct ImuFault {
    double start, end;
    int kind;
};

enum Outcome : int { running = 0, reached = 1, stuck = 2, fell = 3, timeout = 4 };
enum Stop : int { finished = 0, need_imu = 1, paused = 2, camera_due = 3 };

// Per-tick records, caller-owned, n_max rows each (null = not recorded).
struct Records {
    double* time = nullptr;         // [s]
    double* position = nullptr;     // x 3
    double* orientation = nullptr;  // x 4
    double* leg_lengths = nullptr;  // x N
    double* commands = nullptr;     // x N [m/s]
    double* heading = nullptr;      // [rad]
    double* imu = nullptr;          // x 4, the attitude the law saw
    double* camera = nullptr;       // x 2, the frame that arrived at the tick's start (left untouched if none)
    double* yaw = nullptr;          // the yaw alignment's estimate the law used [rad] (nan before the first)

    // Row k of the plant's state and the commands u (n legs): the columns every loop records.
    void plant_row(long k, const PlantView& v, const double* u, int n) const {
        if (time) time[k] = v.time;
        if (position) { double* r = position + 3 * k; r[0] = v.position.x; r[1] = v.position.y; r[2] = v.position.z; }
        if (orientation) {
            double* r = orientation + 4 * k;
            r[0] = v.orientation.w; r[1] = v.orientation.x; r[2] = v.orientation.y; r[3] = v.orientation.z;
        }
        if (leg_lengths) for (int i = 0; i < n; ++i) leg_lengths[k * n + i] = v.leg_lengths[i];
        if (commands) for (int i = 0; i < n; ++i) commands[k * n + i] = u[i];
    }
};

class Engine {
  public:
    // tick [s] = the IMU period, t_k = k * tick; tick_dt [s] = steps * dt, the law's time step.
    Engine(int n_legs, double tick, long steps, double tick_dt, long n_max, double heading0)
        : n_(n_legs), tick_(tick), steps_(steps), n_max_(n_max), tick_dt_(tick_dt), heading_(heading0),
          u_(n_legs, 0.0) {}

    Tracker tracker;
    Detour detour;  // the pile detour (detour.hpp); off unless detour.cfg.time >= 0
    PileMove pile_move;  // the pile move (pile_move.hpp); off unless pile_move.cfg.time >= 0
    CameraModel camera;
    ControllerConfig ctl;
    Records rec;
    std::vector<Event> events;  // sorted by time
    std::vector<ImuFault> imu_faults;
    double imu_failsafe = 0.1;  // [s]
    YawAlign yaw_align;                // off unless configure_yaw_align(enabled)
    const Terrain* terrain = nullptr;  // fell rule; null = flat ground at z = 0
    bool pause_on_camera = false;       // hand control back at every tick with camera work (Python callbacks)

    // IMU error quaternions (l | r) for ticks [k0, k0 + count), caller-owned.
    void set_imu(const double* err, long k0, long count) { imu_ = err; imu_k0_ = k0; imu_count_ = count; }
    void configure_camera_queue() {
        queue_.assign(static_cast<size_t>(std::ceil(camera.latency * camera.rate)) + 4, Frame{});
        head_ = size_ = 0;
    }

    // The yaw alignment's ring holds the odometry of the last ceil(latency / tick) + 4 ticks (after set_camera).
    void configure_yaw_align(const YawAlignParams& c) {
        yaw_align.configure(c, static_cast<long>(std::ceil(camera.latency / tick_)) + 4);
    }
    long tick_index() const { return k_; }
    int outcome() const { return outcome_; }
    double heading() const { return heading_; }
    bool done() const { return done_; }
    int mode() const { return mode_; }
    long captures() const { return cap_; }
    void finish(int outcome) { outcome_ = outcome; }

    // Runs ticks until the run ends (returns finished), the IMU errors run out (need_imu), a pause
    // event fires (paused) or, with pause_on_camera, a tick has camera work (camera_due; resuming
    // continues that tick).
    int run(Plant& plant, Drive& drive) {
        while (outcome_ == Outcome::running) {
            if (k_ >= n_max_) { outcome_ = Outcome::timeout; break; }
            const double t = static_cast<double>(k_) * tick_;
            if (pause_on_camera && paused_at_ != k_ && camera_work(t)) {
                paused_at_ = k_;
                return Stop::camera_due;
            }
            while (ev_ < events.size() && t >= events[ev_].time) {
                const Event& e = events[ev_++];
                if (e.kind == EventKind::impulse) plant.apply_impulse(e.a, e.b);
                else if (e.kind == EventKind::wrench) plant.set_external_wrench(e.a, e.b);
                else if (e.kind == EventKind::leg_fault) plant.set_leg_fault(static_cast<int>(e.a.x), e.a.y, e.a.z);
                else return Stop::paused;
            }
            if (k_ < imu_k0_ || k_ >= imu_k0_ + imu_count_) return Stop::need_imu;
            PlantView v = plant.view();
            double frame[3];
            const bool got = camera_read(t, v.position, frame);
            if (got) {
                if (rec.camera) { rec.camera[2 * k_] = frame[1]; rec.camera[2 * k_ + 1] = frame[2]; }
                on_camera(frame[0], frame + 1, drive);
                if (done_) { outcome_ = Outcome::reached; break; }
                if (ctl.stuck_time >= 0.0) {  // stuck watchdog on the tracker's progress
                    if (tracker.progress > stuck_s_ + ctl.stuck_progress) { stuck_t_ = t; stuck_s_ = tracker.progress; }
                    else if (t - stuck_t_ > ctl.stuck_time) { stuck_at_ = t; outcome_ = Outcome::stuck; break; }
                }
            }
            const double* e = imu_ + 8 * (k_ - imu_k0_);
            const Quat& qt = v.orientation;
            Quat q = (Quat{e[0], e[1], e[2], e[3]} * qt) * Quat{e[4], e[5], e[6], e[7]};
            const double s = norm(q);
            double qa[4] = {q.w / s, q.x / s, q.y / s, q.z / s};
            bool stop = false;
            for (const ImuFault& f : imu_faults) {
                if (t < f.start || t >= f.end) continue;
                if (have_q_) std::copy(q_last_, q_last_ + 4, qa);  // no new reading: the last one again
                stop = f.kind == ImuFaultKind::imu_outage && t - f.start >= imu_failsafe;
                break;
            }
            std::copy(qa, qa + 4, q_last_);
            have_q_ = true;
            if (yaw_align.cfg.enabled) {
                yaw_align.imu(qa);
                if (got && yaw_align.frame(frame[0], frame + 1, t, tick_)) {
                    drive.align(yaw_align.estimate());
                    move_yaw_ = yaw_align.estimate();
                    move_aligned_ = true;
                }
            }
            if (stop) {
                std::fill(u_.begin(), u_.end(), 0.0);
                plant.step(u_.data(), steps_);
            } else if (pile_move.command(qa, move_aligned_ ? heading_ + move_yaw_ : heading_, tick_dt_, u_.data())) {
                plant.step(u_.data(), steps_);  // a pile move: the law is not called
            } else {
                drive.tick(plant, qa, heading_, tick_dt_, steps_, u_.data());
            }
            v = plant.view();
            record(v, qa);
            ++k_;
            const double dist = terrain ? terrain->nearest(v.position).distance : v.position.z;
            if (dist < 0.0) { outcome_ = Outcome::fell; break; }
        }
        return Stop::finished;
    }
    double stuck_at() const { return stuck_at_; }
    size_t next_event() const { return ev_; }

  private:
    struct Frame {
        double time, x, y, received;
    };

    bool camera_work(double t) const {
        if (std::floor(t * camera.rate + 1e-9) >= static_cast<double>(cam_k_)) return true;
        return size_ > 0 && queue_[head_].received <= t + 1e-12;
    }
    // sensors.Camera.read: capture if due, then the newest delivered frame (time, x, y).
    bool camera_read(double t, Vec3 p, double out[3]) {
        const double kt = std::floor(t * camera.rate + 1e-9);
        if (kt >= static_cast<double>(cam_k_)) {
            cam_k_ = static_cast<long>(kt) + 1;
            const double tk = kt / camera.rate;
            if (cap_ >= camera.n_draws) throw std::runtime_error("loop: camera draws exhausted");
            const long c = cap_++;
            if (!camera.lost[c]) {
                if (size_ == queue_.size()) throw std::runtime_error("loop: camera queue overflow");
                queue_[(head_ + size_) % queue_.size()] =
                    Frame{tk, p.x + camera.noise[2 * c], p.y + camera.noise[2 * c + 1], tk + camera.latency};
                ++size_;
            }
        }
        bool got = false;
        while (size_ > 0 && queue_[head_].received <= t + 1e-12) {
            const Frame& f = queue_[head_];
            out[0] = f.time; out[1] = f.x; out[2] = f.y;
            head_ = (head_ + 1) % queue_.size();
            --size_;
            got = true;
        }
        return got;
    }
    // ClosedLoopController.on_camera
    void on_camera(double time, const double p[2], Drive& drive) {
        double h = 0.0;
        int mode = Mode::none;
        done_ = tracker.update(p, h, mode);
        double rise[2] = {0.0, 0.0};
        if (detour.cfg.slope_sin >= 0.0) drive.ground(rise);
        if (!done_ && detour.update(tracker.path, tracker.progress, time, p, rise, h)) mode = Mode::detour;
        if (!done_) pile_move.update(tracker.path, tracker.progress, time, p);
        const double* tg = tracker.path.tangent_at(tracker.progress);
        drive.route(std::atan2(tg[1], tg[0]));
        const double turn = std::remainder(h - heading_, 2.0 * 3.141592653589793);
        if (std::fabs(turn) > ctl.deadband || mode != mode_) heading_ = h;
        mode_ = mode;
        if (!have_smooth_) {
            have_smooth_ = true;
            smooth_t_ = time; smooth_[0] = p[0]; smooth_[1] = p[1];
        } else {
            const double a = 1.0 - std::exp(-(time - smooth_t_) / ctl.stall_smoothing);
            smooth_t_ = time;
            smooth_[0] = smooth_[0] + a * (p[0] - smooth_[0]);
            smooth_[1] = smooth_[1] + a * (p[1] - smooth_[1]);
        }
        const double dx = smooth_[0] - anchor_[0], dy = smooth_[1] - anchor_[1];
        if (!have_anchor_ || std::sqrt(dx * dx + dy * dy) > ctl.stall_distance) {
            have_anchor_ = true;
            anchor_t_ = time; anchor_[0] = smooth_[0]; anchor_[1] = smooth_[1];
        } else if (time - anchor_t_ >= ctl.stall_time && ctl.watchdog) {
            drive.kick(ctl.kick_duration);
            anchor_t_ = time; anchor_[0] = smooth_[0]; anchor_[1] = smooth_[1];
        }
    }
    void record(const PlantView& v, const double q[4]) {
        const long k = k_;
        rec.plant_row(k, v, u_.data(), n_);
        if (rec.heading) rec.heading[k] = heading_;
        if (rec.imu) for (int i = 0; i < 4; ++i) rec.imu[4 * k + i] = q[i];
        if (rec.yaw) rec.yaw[k] = yaw_align.ready() ? yaw_align.estimate() : std::numeric_limits<double>::quiet_NaN();
    }

    int n_;
    double tick_;
    long steps_, n_max_;
    double tick_dt_;
    double heading_;
    double move_yaw_ = 0.0;  // the yaw estimate the pile move adds to the heading (as the drive's align)
    bool move_aligned_ = false;
    std::vector<double> u_;
    long k_ = 0;
    int outcome_ = Outcome::running;
    long paused_at_ = -1;
    size_t ev_ = 0;
    const double* imu_ = nullptr;
    long imu_k0_ = 0, imu_count_ = 0;
    // camera
    long cam_k_ = 0, cap_ = 0;
    std::vector<Frame> queue_ = std::vector<Frame>(4);
    size_t head_ = 0, size_ = 0;
    // controller
    bool done_ = false;
    int mode_ = Mode::none;
    bool have_smooth_ = false, have_anchor_ = false;
    double smooth_t_ = 0.0, smooth_[2] = {0.0, 0.0}, anchor_t_ = 0.0, anchor_[2] = {0.0, 0.0};
    double stuck_t_ = 0.0, stuck_s_ = 0.0, stuck_at_ = -1.0;
    // IMU faults
    bool have_q_ = false;
    double q_last_[4] = {1.0, 0.0, 0.0, 0.0};
};

// Open-loop law ticks at a fixed heading (no camera): the omnidirectional trials and cross-checks.
// err: ticks x 8 IMU error quaternions or null (ideal IMU).
inline void gait_ticks(Plant& plant, GaitDrive& drive, int n, double heading, double tick_dt, long steps, long ticks,
                       const double* err, double* u /* n */, const Records& rec) {
    for (long k = 0; k < ticks; ++k) {
        const PlantView v = plant.view();
        Quat q = v.orientation;
        if (err) {
            const double* e = err + 8 * k;
            q = (Quat{e[0], e[1], e[2], e[3]} * q) * Quat{e[4], e[5], e[6], e[7]};
            const double s = norm(q);
            q = {q.w / s, q.x / s, q.y / s, q.z / s};
        }
        const double qa[4] = {q.w, q.x, q.y, q.z};
        drive.tick(plant, qa, heading, tick_dt, steps, u);
        rec.plant_row(k, plant.view(), u, n);
    }
}

}  // namespace loop
}  // namespace echinus

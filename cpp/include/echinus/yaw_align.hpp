// Python twin: echinus.control.yaw_align (YawAlign, and YawAlignParams as its core_args(height) gives it).
// echinus/yaw_align.hpp -- the IMU-to-camera yaw estimator of the compiled loop (docs/control.md).
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace echinus {
namespace loop {

// The IMU-to-camera yaw alignment (echinus.control.yaw_align, docs/control.md "Yaw alignment"): from
// what the robot senses only. The IMU's rolling odometry (gait.hpp step 1: a roll by the angle a about a
// horizontal axis moves the centre by h a perpendicular to it) is summed in the IMU's frame, D [centre
// heights]; over each window of at least `window` [m] of camera-measured travel d the angle from d to
// the odometry's displacement dD is one measurement z of the IMU's yaw off the camera frame, taken when
// the travels agree (ratio_min h |dD| <= |d| <= ratio_max h |dD|: no slip, push or frozen IMU). A scalar
// Kalman filter on the angle (random walk of `process` [rad / sqrt(s)], the IMU's drift; measurement std
// noise * window / |d| [rad]) gives the estimate; the first accepted window sets it. The odometry of the
// capture tick is looked up in a ring of the last ticks (the camera's latency).
// YawAlignParams in SI units (the Python one's noise_deg, process_deg in rad) with the centre height.
struct YawAlignParams {
    bool enabled = false;
    double window = 0.15;       // [m] camera travel per measurement
    double noise = 0.0873;      // [rad] std of one measurement at `window` of travel
    double process = 0.0052;    // [rad / sqrt(s)] random walk of the offset (drift)
    double ratio_min = 0.5;     // camera travel / (height x rolled angle) accepted in [ratio_min, ratio_max]
    double ratio_max = 3.0;
    double height = 0.167;      // [m] the centre height the odometry's angles are scaled by
};

class YawAlign {
  public:
    YawAlignParams cfg;

    void configure(const YawAlignParams& c, long ring) {
        cfg = c;
        m_ = ring < 1 ? 1 : ring;
        ring_.assign(static_cast<size_t>(2 * m_), 0.0);
    }
    // One IMU reading (every control tick, in order): the odometry since the previous one.
    void imu(const double q[4]) {
        if (have_q_) {
            const double* o = q_prev_;
            const double dw = q[0] * o[0] + q[1] * o[1] + q[2] * o[2] + q[3] * o[3];
            const double dx = -q[0] * o[1] + q[1] * o[0] - q[2] * o[3] + q[3] * o[2];
            const double dy = -q[0] * o[2] + q[1] * o[3] + q[2] * o[0] - q[3] * o[1];
            const double ax = dw < 0.0 ? -(dx + dx) : dx + dx;
            const double ay = dw < 0.0 ? -(dy + dy) : dy + dy;
            odo_[0] = odo_[0] + ay;
            odo_[1] = odo_[1] - ax;
        }
        std::copy(q, q + 4, q_prev_);
        have_q_ = true;
        const long j = n_ % m_;
        ring_[2 * j] = odo_[0];
        ring_[2 * j + 1] = odo_[1];
        ++n_;
    }
    // A camera frame captured at tc [s] at p, arriving at the tick at t [s] (after that tick's imu());
    // true when the estimate changed.
    bool frame(double tc, const double p[2], double t, double tick) {
        const long lag = static_cast<long>(std::floor((t - tc) / tick + 1e-6));
        if (lag < 0 || lag >= m_ || lag >= n_) return false;
        const long j = (n_ - 1 - lag) % m_;
        const double d0 = ring_[2 * j], d1 = ring_[2 * j + 1];
        if (!anchor_) {
            anchor_ = true;
            ap_[0] = p[0]; ap_[1] = p[1]; ad_[0] = d0; ad_[1] = d1;
            return false;
        }
        const double cx = p[0] - ap_[0], cy = p[1] - ap_[1];
        const double dist = std::sqrt(cx * cx + cy * cy);
        if (dist < cfg.window) return false;
        const double ex = d0 - ad_[0], ey = d1 - ad_[1];
        const double roll = std::sqrt(ex * ex + ey * ey) * cfg.height;
        ap_[0] = p[0]; ap_[1] = p[1]; ad_[0] = d0; ad_[1] = d1;
        ++windows_;
        if (!(dist >= cfg.ratio_min * roll && dist <= cfg.ratio_max * roll)) return false;
        ++used_;
        const double z = std::atan2(cx * ey - cy * ex, cx * ex + cy * ey);
        const double r = cfg.noise * cfg.window / dist;
        const double R = r * r;
        if (!init_) {
            x_ = z;
            p_ = R;
            init_ = true;
        } else {
            const double two_pi = 2.0 * 3.141592653589793;
            p_ = p_ + cfg.process * cfg.process * (tc - t_last_);
            const double k = p_ / (p_ + R);
            x_ = std::remainder(x_ + k * std::remainder(z - x_, two_pi), two_pi);
            p_ = (1.0 - k) * p_;
        }
        t_last_ = tc;
        return true;
    }
    bool ready() const { return init_; }
    double estimate() const { return x_; }  // [rad], in [-pi, pi]
    double variance() const { return p_; }  // [rad^2]
    long windows() const { return windows_; }
    long used() const { return used_; }

  private:
    long m_ = 1, n_ = 0, windows_ = 0, used_ = 0;
    std::vector<double> ring_ = std::vector<double>(2, 0.0);
    bool have_q_ = false, anchor_ = false, init_ = false;
    double q_prev_[4] = {1.0, 0.0, 0.0, 0.0};
    double odo_[2] = {0.0, 0.0}, ap_[2] = {0.0, 0.0}, ad_[2] = {0.0, 0.0};
    double x_ = 0.0, p_ = 0.0, t_last_ = 0.0;
};

}  // namespace loop
}  // namespace echinus

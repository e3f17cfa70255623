// Python twin: echinus.control.detour (Detour.update, bit-equal).
// echinus/detour.hpp -- the pile detour (docs/tuning.md, "A detour round the pile"; off by default).
//
// On boards the robot stalls rocking at or beside a pile, its escapes alternating sides and undoing each
// other. The detour uses only what the host knows: the camera position and the tracker's progress along
// the route. When the progress gains less than `progress` [m] in `time` [s], the stall point is taken as
// impassable: the heading goes to a waypoint `offset` [m] to one side of the route, `ahead` [m] past the
// stall (in arc length), then to the route itself `rejoin` [m] past the stall, after which the tracker
// takes over again. A waypoint counts as passed when the centre is within `reach` [m] of it or the
// progress has passed its arc length (the side waypoint: at least `reach` past the stall, so that one
// level with or behind the stall, ahead <= 0, backs off first). A detour lasting `limit` [s] is
// abandoned, and unless the progress has gained `progress` since the stall the next starts at once. The
// side is the one the robot is on at the stall (left of the route: left); a new stall before the last
// detour's rejoin point takes the other side, `grow` x offset further out for each earlier try there.
//
// It only replaces the heading: the tracker keeps measuring the progress along the route itself (closest
// point within its window), so the stuck watchdog and the scoring see exactly what they saw without it.
//
// The slope guard (slope_sin >= 0; off by default): on a climb 15 s without 5 cm of progress happens too, and
// the side trip does not help there. At each camera frame the controller's own ground estimate (the plane of
// its three lowest estimated feet, gait.hpp lowest_plane: the policy's slope signals along and across its
// heading, or the law's traverse estimate in the world frame) hands the ground's rise as a horizontal vector
// x (|x| = the sine of its inclination). One reading jumps by degrees as the lowest feet change, so it is
// low-passed as a vector, g += k (x - g), k = min(dt / slope_filter, 1) (slope_filter = 0: the newest
// reading), and no detour starts while |g| > slope_sin. A detour already under way goes on. The watch is not
// touched: once the ground reads flatter, a stall that has lasted `time` starts one at once.
#pragma once

#include <algorithm>
#include <cmath>

#include "echinus/route.hpp"

namespace echinus {
namespace loop {

struct DetourParams {
    double time = -1.0;     // [s] stalled this long starts a detour; < 0 = off
    double progress = 0.05; // [m] progress gained within `time` = not stalled
    double offset = 0.4;    // [m] the waypoint's distance to the side of the route
    double ahead = 0.3;     // [m] the waypoint's arc length past the stall
    double rejoin = 0.6;    // [m] the rejoin point's arc length past the stall
    double reach = 0.1;     // [m] a waypoint this near is passed
    double limit = 30.0;    // [s] a detour this long is abandoned
    double grow = 0.5;      // the offset grows by this x offset for each earlier try at the same place
    double slope_sin = -1.0;   // the guard: no detour starts while the ground's inclination has a sine above
                               // this; < 0 = off (every detour as without the guard)
    double slope_filter = 0.0; // [s] the guard's low-pass time constant; 0 = the newest reading
};

struct Detour {
    DetourParams cfg;
    bool active = false;
    int leg = 0;      // 0: to the side waypoint, 1: to the rejoin point
    int side = 0;     // +1 left of the route, -1 right (0 before any)
    int tries = 0;    // detours started since the last one that ended past its rejoin point
    long count = 0;   // detours started
    double s0 = 0.0, start_t = 0.0, watch_t = 0.0, watch_s = 0.0, end_s = -1.0;
    double wp[2] = {0.0, 0.0}, rp[2] = {0.0, 0.0};
    double ground[2] = {0.0, 0.0};  // the guard's low-passed rise of the ground (sines)
    double incline = 0.0, incline_t = 0.0;  // |ground|, the sine of the inclination; the time of the last reading
    bool have_incline = false;
    long guarded = 0;  // camera frames on which the guard held back a detour that would have started

    // After the tracker's update (progress s, centre p at camera time t; x: the controller's rise of the
    // ground, read only with the guard on): true and the heading [rad] when a detour steers this frame.
    bool update(const Polyline& path, double s, double t, const double p[2], const double x[2], double& heading) {
        if (cfg.time < 0.0) return false;
        if (cfg.slope_sin >= 0.0) {
            if (!have_incline || cfg.slope_filter <= 0.0) {
                ground[0] = x[0];
                ground[1] = x[1];
            } else {
                double k = (t - incline_t) / cfg.slope_filter;
                k = k > 1.0 ? 1.0 : k;
                ground[0] = ground[0] + k * (x[0] - ground[0]);
                ground[1] = ground[1] + k * (x[1] - ground[1]);
            }
            incline = std::sqrt(ground[0] * ground[0] + ground[1] * ground[1]);
            have_incline = true;
            incline_t = t;
        }
        if (!active) {
            if (s > watch_s + cfg.progress) {
                watch_t = t;
                watch_s = s;
                return false;
            }
            if (t - watch_t <= cfg.time) return false;
            if (cfg.slope_sin >= 0.0 && incline > cfg.slope_sin) {  // on a slope: no detour
                ++guarded;
                return false;
            }
            start(path, s, t, p);
        }
        if (leg == 0) {
            const double dx = wp[0] - p[0], dy = wp[1] - p[1];
            if (std::sqrt(dx * dx + dy * dy) <= cfg.reach || s >= s0 + std::max(cfg.ahead, cfg.reach)) leg = 1;
        }
        if (leg == 1) {
            const double dx = rp[0] - p[0], dy = rp[1] - p[1];
            if (std::sqrt(dx * dx + dy * dy) <= cfg.reach || s >= s0 + cfg.rejoin - cfg.reach) {
                if (s >= end_s) tries = 0;  // past the rejoin point: the next stall is a new place
                return finish(s, t);
            }
        }
        if (t - start_t > cfg.limit) {  // abandoned: the watch keeps the stall's time, so a stall goes on
            active = false;               // to the other side at once
            return false;
        }
        const double* g = leg == 0 ? wp : rp;
        heading = std::atan2(g[1] - p[1], g[0] - p[0]);
        return true;
    }

  private:
    void start(const Polyline& path, double s, double t, const double p[2]) {
        double f[2];
        path.point_at(s, f);
        const double* tg = path.tangent_at(s);
        const double cross = tg[0] * (p[1] - f[1]) - tg[1] * (p[0] - f[0]);  // > 0: left of the route
        if (tries > 0 && s < end_s) side = -side;  // stalled again before the last rejoin point
        else { tries = 0; side = cross >= 0.0 ? 1 : -1; }
        const double off = static_cast<double>(side) * cfg.offset * (1.0 + cfg.grow * static_cast<double>(tries));
        double a[2];
        path.point_at(s + cfg.ahead, a);
        const double* ta = path.tangent_at(s + cfg.ahead);
        wp[0] = a[0] - off * ta[1];
        wp[1] = a[1] + off * ta[0];
        path.point_at(s + cfg.rejoin, rp);
        s0 = s;
        end_s = s + cfg.rejoin - cfg.reach;
        start_t = t;
        leg = 0;
        active = true;
        ++tries;
        ++count;
    }
    bool finish(double s, double t) {
        active = false;
        watch_t = t;
        watch_s = s;
        return false;
    }
};

}  // namespace loop
}  // namespace echinus

// Python twin: echinus.control.pile_move (PileMove.update / PileMove.command, bit-equal).
// echinus/pile_move.hpp -- the pile move (docs/learning.md, "A move off the pile"; off by default).
//
// When the tracker's progress along the route gains less than `progress` [m] in `time` [s], the law is set
// aside for n phases of `phase` [s]: in phase j leg i gets
//     u_i = speed * clamp(b_j + d_j down_i + a_j ahead_i + s_j side lateral_i, -1, 1)
// with (ahead, lateral, -down) the leg's direction in the heading frame of the IMU attitude (Eq. 17's frame)
// and side = +1 when the robot is left of the route at the stall, else -1. After the move the law drives
// again; the stall watch restarts from the move's end. The tick loop allocates nothing (dirs sized once).
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "echinus/gait.hpp"
#include "echinus/route.hpp"

namespace echinus {
namespace loop {

constexpr int kPileMoveMaxPhases = 6;  // pile_move.py MAX_PHASES

struct PileMoveParams {
    double time = -1.0;     // [s] stalled this long starts a move; < 0 = off
    double progress = 0.05; // [m] progress gained within `time` = not stalled
    double phase = 1.0;     // [s] each phase's length
    double speed = 0.0;     // [m/s] the law's leg speed
    int phases = 0;
    double w[kPileMoveMaxPhases][4] = {};  // per phase: bias, down, ahead, side
};

struct PileMove {
    PileMoveParams cfg;
    std::vector<double> dirs;  // 3 n, body frame
    bool active = false;
    long k = 0;      // ticks into the move
    long count = 0;  // moves started
    double watch_t = 0.0, watch_s = 0.0;
    double ws[kPileMoveMaxPhases][4] = {};  // this move's weights (side applied)

    // After the tracker's update (progress s, centre p at camera time t).
    void update(const Polyline& path, double s, double t, const double p[2]) {
        if (cfg.time < 0.0 || active) return;
        if (s > watch_s + cfg.progress) {
            watch_t = t;
            watch_s = s;
            return;
        }
        if (t - watch_t <= cfg.time) return;
        double f[2];
        path.point_at(s, f);
        const double* tg = path.tangent_at(s);
        const double cross = tg[0] * (p[1] - f[1]) - tg[1] * (p[0] - f[0]);  // > 0: left of the route
        const double side = cross >= 0.0 ? 1.0 : -1.0;
        for (int j = 0; j < cfg.phases; ++j) {
            ws[j][0] = cfg.w[j][0];
            ws[j][1] = cfg.w[j][1];
            ws[j][2] = cfg.w[j][2];
            ws[j][3] = side * cfg.w[j][3];
        }
        active = true;
        k = 0;
        ++count;
        watch_t = t + cfg.phase * static_cast<double>(cfg.phases);  // the watch restarts when the move ends
        watch_s = s;
    }

    // At an IMU tick: true and the leg speeds u (n) while a move runs; false: the law drives.
    bool command(const double q[4], double heading, double dt, double* u) {
        if (!active) return false;
        const int j = static_cast<int>(static_cast<double>(k) * dt / cfg.phase);
        if (j >= cfg.phases) {
            active = false;
            return false;
        }
        ++k;
        const double b = ws[j][0], wd = ws[j][1], wa = ws[j][2], wl = ws[j][3];
        double m[9];
        gait::quat_matrix(q, m);
        const double ch = std::cos(heading), sh = std::sin(heading);
        const int n = static_cast<int>(dirs.size() / 3);
        for (int i = 0; i < n; ++i) {
            const double* d = dirs.data() + 3 * i;
            const double wx = m[0] * d[0] + m[1] * d[1] + m[2] * d[2];
            const double wy = m[3] * d[0] + m[4] * d[1] + m[5] * d[2];
            const double wz = m[6] * d[0] + m[7] * d[1] + m[8] * d[2];
            const double ahead = ch * wx + sh * wy;
            const double lateral = -sh * wx + ch * wy;
            const double g = b + wd * -wz + wa * ahead + wl * lateral;
            u[i] = cfg.speed * std::min(std::max(g, -1.0), 1.0);
        }
        return true;
    }
};

}  // namespace loop
}  // namespace echinus

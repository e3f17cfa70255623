// Python twin: echinus.control.tracker (Tracker.update, lookahead_point, _heading_to, _avoid).
// echinus/tracker.hpp -- the circle-drawing tracker of Fig. 6 on a route (route.hpp).
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "echinus/route.hpp"

namespace echinus {
namespace loop {

// Command.mode's strings ('approach' = far rule, 'follow' = circle rule, 'avoid', 'done') as numbers;
// 'detour' is the engine's pile detour (detour.hpp), not a tracker rule.
enum Mode : int { none = 0, approach = 1, follow = 2, avoid = 3, done = 4, detour = 5 };

// An obstacle as the tracker's last rule sees it: the bounding circle [m] of a CircleObstacle or a
// BoxObstacle (their bounding()); Python replans the path around them before the loop gets it.
struct Obstacle {
    double x, y, r;  // bounding circle [m]
};

// The circle-drawing tracker of Fig. 6 (echinus.control.tracker.Tracker.update, operation for operation).
struct Tracker {
    Polyline path;
    std::vector<Obstacle> obstacles;
    double lookahead = 0.2, window = 0.8, goal_tolerance = 0.05, clearance = 0.3;
    double progress = 0.0;

    static double heading_to(double dx, double dy, const double* fallback) {
        if (std::sqrt(dx * dx + dy * dy) < 1e-12) { dx = fallback[0]; dy = fallback[1]; }
        return std::atan2(dy, dx);
    }
    // Tracker.lookahead_point
    void lookahead_point(const double p[2], double s0, double out[2]) const {
        const double L = lookahead;
        const int k0 = path.upper(s0);
        double prev[2];
        path.point_at(s0, prev);
        prev[0] -= p[0];
        prev[1] -= p[1];
        for (int j = k0; j < path.n; ++j) {
            const double rx = path.pts[2 * j] - p[0], ry = path.pts[2 * j + 1] - p[1];
            if (rx * rx + ry * ry >= L * L) {
                double a1[2] = {prev[0], prev[1]};
                if (j != k0) { a1[0] = path.pts[2 * j - 2] - p[0]; a1[1] = path.pts[2 * j - 1] - p[1]; }
                // circle_segment_intersection(a1, r, L)
                const double dx = rx - a1[0], dy = ry - a1[1];
                const double a = dx * dx + dy * dy;
                double cx = a1[0], cy = a1[1];
                if (a != 0.0) {
                    const double b = a1[0] * dx + a1[1] * dy;
                    const double c = (a1[0] * a1[0] + a1[1] * a1[1]) - L * L;
                    const double disc = b * b - a * c;
                    const double t = (-b + std::sqrt(disc < 0.0 ? 0.0 : disc)) / a;
                    const double tt = std::min(std::max(t, 0.0), 1.0);
                    cx = a1[0] + tt * dx;
                    cy = a1[1] + tt * dy;
                }
                out[0] = p[0] + cx;
                out[1] = p[1] + cy;
                return;
            }
        }
        out[0] = path.pts[2 * path.n - 2];
        out[1] = path.pts[2 * path.n - 1];
    }
    // Tracker.update: heading [rad] and mode for the centre at p; true when done.
    bool update(const double p[2], double& heading, int& mode) {
        const double L = lookahead;
        double s_c = 0.0, foot[2] = {0.0, 0.0}, d = 0.0;
        path.closest(p, progress, progress + window, s_c, foot, d);
        if (s_c > progress) progress = s_c;
        const double ex = path.pts[2 * path.n - 2], ey = path.pts[2 * path.n - 1];
        const double edx = ex - p[0], edy = ey - p[1];
        const double end_dist = std::sqrt(edx * edx + edy * edy);
        const double len = path.length();
        if (progress >= len - L && end_dist <= goal_tolerance) {
            heading = heading_to(edx, edy, path.tangent_at(len));
            mode = Mode::done;
            return true;
        }
        double target[2];
        if (d > L) {
            target[0] = foot[0];
            target[1] = foot[1];
            mode = Mode::approach;
        } else {
            lookahead_point(p, s_c, target);
            mode = Mode::follow;
            if (progress >= len - L) { target[0] = ex; target[1] = ey; }
        }
        heading = heading_to(target[0] - p[0], target[1] - p[1], path.tangent_at(progress));
        for (const Obstacle& o : obstacles) {  // Tracker._avoid: inside r + clearance / 2, head straight out
            const double wx = o.x - p[0], wy = o.y - p[1];
            const double dist = std::sqrt(wx * wx + wy * wy);
            if (dist <= o.r + 0.5 * clearance) {
                if (dist > 1e-12) heading = std::atan2(-wy, -wx);
                mode = Mode::avoid;
                break;
            }
        }
        return false;
    }
};

}  // namespace loop
}  // namespace echinus

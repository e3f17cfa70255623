// Python twin: echinus.control.routes (Route; Polyline holds its arrays).
// echinus/route.hpp -- the desired path as the tracker and the scoring see it (docs/experiments.md, scoring).
//
// Polyline holds the arrays of echinus.control.routes.Route and repeats its floating-point operations, so
// the tracker's nearest point is the Python reference's bit for bit. cross_track and progress are the
// scoring's two per-sample measures, compiled because in Python they cost more than the runs they score.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace echinus {
namespace loop {

// A polyline with the arrays of echinus.control.routes.Route (same floating-point operations).
struct Polyline {
    std::vector<double> pts, dir, s, seg_len;  // n x 2, (n-1) x 2, n, n-1
    int n = 0;

    void assign(const double* p, const double* d, const double* sv, const double* sl, int count) {
        if (count < 2) throw std::invalid_argument("Polyline: at least 2 points");
        n = count;
        pts.assign(p, p + 2 * n);
        dir.assign(d, d + 2 * (n - 1));
        s.assign(sv, sv + n);
        seg_len.assign(sl, sl + (n - 1));
    }
    double length() const { return s[n - 1]; }
    int nseg() const { return n - 1; }
    int upper(double x) const { return static_cast<int>(std::upper_bound(s.begin(), s.end(), x) - s.begin()); }
    int lower(double x) const { return static_cast<int>(std::lower_bound(s.begin(), s.end(), x) - s.begin()); }
    int clamp_seg(int k) const { return k < 0 ? 0 : (k > nseg() - 1 ? nseg() - 1 : k); }
    int segment(double& x) const {  // x clamped to [0, length]; returns the segment of x
        x = x < 0.0 ? 0.0 : (x > length() ? length() : x);
        return clamp_seg(upper(x) - 1);
    }
    void point_at(double x, double out[2]) const {
        const int k = segment(x);
        const double u = x - s[k];
        out[0] = pts[2 * k] + dir[2 * k] * u;
        out[1] = pts[2 * k + 1] + dir[2 * k + 1] * u;
    }
    const double* tangent_at(double x) const { return &dir[2 * segment(x)]; }
    // Route.closest: the nearest point within arc lengths [s_min, s_max]; ties to the smallest s.
    void closest(const double q[2], double s_min, double s_max, double& s_out, double foot[2], double& d_out) const {
        const double lo = s_min > 0.0 ? s_min : 0.0;
        double hi = s_max < length() ? s_max : length();
        if (hi < lo) hi = lo;
        const int k0 = clamp_seg(upper(lo) - 1);
        const int k1 = std::max(k0, clamp_seg(lower(hi) - 1));
        d_out = std::numeric_limits<double>::infinity();
        for (int k = k0; k <= k1; ++k) {
            const double t = (q[0] - pts[2 * k]) * dir[2 * k] + (q[1] - pts[2 * k + 1]) * dir[2 * k + 1];
            const double tc = std::min(std::max(t, 0.0), seg_len[k]);
            const double ss = std::min(std::max(s[k] + tc, lo), hi);
            double p[2];
            point_at(ss, p);
            const double dx = p[0] - q[0], dy = p[1] - q[1];
            const double d = std::sqrt(dx * dx + dy * dy);
            if (d < d_out) {
                d_out = d;
                s_out = ss;
                foot[0] = p[0];
                foot[1] = p[1];
            }
        }
    }
};

// Squared distance from q to segment k (the operations of Route.cross_track's exact step).
inline double segment_d2(const Polyline& pl, const double q[2], int k) {
    const double r0 = q[0] - pl.pts[2 * k], r1 = q[1] - pl.pts[2 * k + 1];
    const double d0 = pl.dir[2 * k], d1 = pl.dir[2 * k + 1];
    const double t = std::min(std::max(r0 * d0 + r1 * d1, 0.0), pl.seg_len[k]);
    const double e0 = r0 - d0 * t, e1 = r1 - d1 * t;
    return e0 * e0 + e1 * e1;
}

// Unsigned distance of each of the K points xy (K x 2) to the whole path, exact: the minimum over
// every segment. Segments are grouped in chunks with a bounding circle; a chunk whose circle is
// farther than the best distance so far (plus 1 nm for rounding) cannot hold the minimum and is
// skipped. sqrt is monotone, so sqrt(min d^2) is the minimum of the segments' distances.
inline void cross_track(const Polyline& pl, const double* xy, long K, double* out) {
    constexpr int C = 16;
    const int nseg = pl.nseg(), nch = (nseg + C - 1) / C;
    std::vector<double> cx(nch), cy(nch), cr(nch);
    for (int j = 0; j < nch; ++j) {
        const int a = j * C, b = std::min(nseg, a + C);  // points a..b
        double x0 = pl.pts[2 * a], x1 = x0, y0 = pl.pts[2 * a + 1], y1 = y0;
        for (int i = a; i <= b; ++i) {
            x0 = std::min(x0, pl.pts[2 * i]); x1 = std::max(x1, pl.pts[2 * i]);
            y0 = std::min(y0, pl.pts[2 * i + 1]); y1 = std::max(y1, pl.pts[2 * i + 1]);
        }
        cx[j] = 0.5 * (x0 + x1); cy[j] = 0.5 * (y0 + y1);
        double r = 0.0;
        for (int i = a; i <= b; ++i) r = std::max(r, std::hypot(pl.pts[2 * i] - cx[j], pl.pts[2 * i + 1] - cy[j]));
        cr[j] = r;
    }
    int hint = 0;  // the previous point's nearest segment: a good first bound for the next point
    for (long n = 0; n < K; ++n) {
        const double q[2] = {xy[2 * n], xy[2 * n + 1]};
        double best = segment_d2(pl, q, hint), bound = std::sqrt(best) + 1e-9;
        for (int j = 0; j < nch; ++j) {
            const double ex = q[0] - cx[j], ey = q[1] - cy[j];
            if (std::sqrt(ex * ex + ey * ey) - cr[j] > bound) continue;
            const int b = std::min(nseg, (j + 1) * C);
            for (int k = j * C; k < b; ++k) {
                const double d2 = segment_d2(pl, q, k);
                if (d2 < best) {
                    best = d2;
                    hint = k;
                    bound = std::sqrt(best) + 1e-9;
                }
            }
        }
        out[n] = std::sqrt(best);
    }
}

// Forward-only progress [m] along the path of K points (K x 2), as the tracker measures it: each
// point's nearest arc length within [s, s + window] of the progress s so far (echinus.eval.scoring.path_progress).
inline void progress(const Polyline& pl, const double* xy, long K, double window, double* out) {
    double s = 0.0;
    for (long n = 0; n < K; ++n) {
        double s_c = s, foot[2], d;
        pl.closest(&xy[2 * n], s, s + window, s_c, foot, d);
        s = std::max(s, s_c);
        out[n] = s;
    }
}

}  // namespace loop
}  // namespace echinus

// Python twin: echinus.model.terrain (Terrain and its primitives, validated and built there).
// Terrain primitives: each answers the signed distance from a point to its surface (positive outside
// the solid) and the outward unit normal there. Contact (Eq. 6) takes overlap and normal from these.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "echinus/math.hpp"

namespace echinus {

struct SurfacePoint {
    double distance;  // signed distance [m]; +inf when the primitive has no surface near the point
    Vec3 normal;      // outward unit normal
};

// Half-space below n . x = offset.
struct Plane {
    Vec3 n{0, 0, 1};
    double offset = 0.0;
    SurfacePoint query(Vec3 p) const { return {dot(n, p) - offset, n}; }
};

// Solid oriented box. R maps box-local axes to world.
struct Box {
    Vec3 center;
    Vec3 half;
    Mat3 R;
    SurfacePoint query(Vec3 p) const { return query(p, Vec3{}); }

    // With `hint` (the contact's normal on the previous step, or zero): a point inside the box is
    // pushed out through the face most aligned with the hint, not the nearest one, so a foot pressed
    // deep into a thin board keeps being pushed back the way it came instead of flipping to the far
    // face and being launched.
    // `reach`: a point whose distance exceeds it may answer +inf instead. Exact: when some q_i > reach
    // the point is outside and its distance, sqrt(o_x^2 + o_y^2 + o_z^2), is at least o_i (sqrt(x * x)
    // == x in IEEE arithmetic, and adding squares only rounds up from there), so it exceeds reach too.
    // The axes are rotated one at a time, each tested against reach as soon as it is known: the same
    // expressions as mul_t(R, p - center) and a - half, so the same bits, and a far foot (mostly beyond
    // one face) costs one axis, not three. "Some q_i > reach" is the test max(q) > reach was (a NaN
    // q_i fails both; a NaN centre then yields no touch either way).
    SurfacePoint query(Vec3 p, Vec3 hint, double reach = std::numeric_limits<double>::infinity()) const {
        const SurfacePoint far{std::numeric_limits<double>::infinity(), {0, 0, 1}};
        const Vec3 e = p - center;
        Vec3 l, q;
        l.x = R.m[0][0] * e.x + R.m[1][0] * e.y + R.m[2][0] * e.z;
        q.x = std::fabs(l.x) - half.x;
        if (q.x > reach) return far;
        l.y = R.m[0][1] * e.x + R.m[1][1] * e.y + R.m[2][1] * e.z;
        q.y = std::fabs(l.y) - half.y;
        if (q.y > reach) return far;
        l.z = R.m[0][2] * e.x + R.m[1][2] * e.y + R.m[2][2] * e.z;
        q.z = std::fabs(l.z) - half.z;
        if (q.z > reach) return far;
        const Vec3 o{std::max(q.x, 0.0), std::max(q.y, 0.0), std::max(q.z, 0.0)};
        const double outside = norm(o);
        Vec3 nl;
        double d;
        if (outside > 0.0) {
            d = outside;
            nl = (1.0 / outside) * o;
        } else if (norm2(hint) > 0.0) {
            const Vec3 h = mul_t(R, hint);
            const Vec3 ah{std::fabs(h.x), std::fabs(h.y), std::fabs(h.z)};
            int axis = (ah.x >= ah.y && ah.x >= ah.z) ? 0 : (ah.y >= ah.z ? 1 : 2);
            const double hs = axis == 0 ? h.x : (axis == 1 ? h.y : h.z);
            const double lc = axis == 0 ? l.x : (axis == 1 ? l.y : l.z);
            const double he = axis == 0 ? half.x : (axis == 1 ? half.y : half.z);
            // Distance (negative) to the hinted face: that face's plane, on the hint's side.
            d = std::copysign(1.0, hs) * lc - he;
            nl = Vec3{};
            (axis == 0 ? nl.x : (axis == 1 ? nl.y : nl.z)) = std::copysign(1.0, hs);
            return {d, R * nl};
        } else {
            // Inside: the nearest face is the axis of largest q (least negative).
            d = std::max(q.x, std::max(q.y, q.z));
            if (q.x >= q.y && q.x >= q.z) nl = {1, 0, 0};
            else if (q.y >= q.z) nl = {0, 1, 0};
            else nl = {0, 0, 1};
        }
        nl = {std::copysign(nl.x, l.x), std::copysign(nl.y, l.y), std::copysign(nl.z, l.z)};
        return {d, R * nl};
    }
};

// Ground z = h(x, y), bilinear between samples heights[i * ny + j] at (ox + i*cell, oy + j*cell).
// Distance is the vertical gap scaled by the local slope, exact for planar cells.
struct Heightfield {
    std::vector<double> h;
    int nx = 0, ny = 0;
    double cell = 1.0, ox = 0.0, oy = 0.0;
    double hmax = 0.0;
    double s_min = 1.0;  // smallest 1 / sqrt(1 + |grad h|^2) over the cells (the steepest slope)
    double u_max = 0.0, v_max = 0.0;  // nx - 1, ny - 1 as doubles (exact), not converted per query
    SurfacePoint query(Vec3 p) const {
        const double u = (p.x - ox) / cell, v = (p.y - oy) / cell;
        if (!(u >= 0.0 && v >= 0.0 && u <= u_max && v <= v_max))
            return {std::numeric_limits<double>::infinity(), {0, 0, 1}};
        const int i = std::min(static_cast<int>(u), nx - 2), j = std::min(static_cast<int>(v), ny - 2);
        const double fu = u - i, fv = v - j;
        const double h00 = h[i * ny + j], h10 = h[(i + 1) * ny + j];
        const double h01 = h[i * ny + j + 1], h11 = h[(i + 1) * ny + j + 1];
        const double z = h00 * (1 - fu) * (1 - fv) + h10 * fu * (1 - fv) + h01 * (1 - fu) * fv + h11 * fu * fv;
        const double gx = ((h10 - h00) * (1 - fv) + (h11 - h01) * fv) / cell;
        const double gy = ((h01 - h00) * (1 - fu) + (h11 - h10) * fu) / cell;
        const double s = 1.0 / std::sqrt(1.0 + gx * gx + gy * gy);
        return {(p.z - z) * s, {-gx * s, -gy * s, s}};
    }
};

// A terrain is the union of its primitives; each is a separate contact partner with its own
// tangential history (Eq. 12), so a foot on a board edge and the floor sees both.
struct Terrain {
    std::vector<Plane> planes;
    std::vector<Box> boxes;
    std::vector<Heightfield> fields;

    int size() const { return static_cast<int>(planes.size() + boxes.size() + fields.size()); }

    // Solid below n . x = offset; n need not be unit (offset scales with it).
    void add_plane(Vec3 n, double offset) {
        const double s = 1.0 / norm(n);
        planes.push_back({s * n, s * offset});
    }
    void add_box(Vec3 c, Vec3 half, const Mat3& R) {
        boxes.push_back(Box{c, half, R});
    }
    void add_heightfield(std::vector<double> heights, int nx, int ny, double cell, double ox, double oy) {
        Heightfield f;
        f.hmax = *std::max_element(heights.begin(), heights.end());
        f.h = std::move(heights);
        f.nx = nx; f.ny = ny; f.cell = cell; f.ox = ox; f.oy = oy;
        f.u_max = nx - 1; f.v_max = ny - 1;
        // The broad phase compares the vertical gap scaled by the steepest cell's slope factor, so it
        // never skips a foot the exact (slope-scaled) distance says is touching.
        double gmax = 0.0;
        for (int i = 0; i + 1 < nx; ++i)
            for (int j = 0; j + 1 < ny; ++j) {
                const double h00 = f.h[i * ny + j], h10 = f.h[(i + 1) * ny + j], h01 = f.h[i * ny + j + 1],
                             h11 = f.h[(i + 1) * ny + j + 1];
                const double gx = std::max(std::fabs(h10 - h00), std::fabs(h11 - h01)) / cell;
                const double gy = std::max(std::fabs(h01 - h00), std::fabs(h11 - h10)) / cell;
                gmax = std::max(gmax, gx * gx + gy * gy);
            }
        f.s_min = 1.0 / std::sqrt(1.0 + gmax);
        fields.push_back(std::move(f));
    }

    // Primitive k (planes, then boxes, then heightfields) at point p; `reach` lets far primitives
    // answer +inf without the exact query (broad phase).
    SurfacePoint query(int k, Vec3 p, double reach, Vec3 hint = Vec3{}) const {
        const int np = static_cast<int>(planes.size());
        if (k < np) return planes[k].query(p);
        return query_bounded(k - np, p, reach, hint);
    }
    // Bounded primitive b (boxes, then heightfields: primitive b + the number of planes), as query.
    SurfacePoint query_bounded(int b, Vec3 p, double reach, Vec3 hint = Vec3{}) const {
        const int nb = static_cast<int>(boxes.size());
        if (b < nb) return boxes[b].query(p, hint, reach);
        const Heightfield& f = fields[b - nb];
        if ((p.z - f.hmax) * f.s_min > reach) return {std::numeric_limits<double>::infinity(), {0, 0, 1}};
        return f.query(p);
    }

    // Nearest surface over all primitives (for inspection and tests).
    SurfacePoint nearest(Vec3 p) const {
        SurfacePoint best{std::numeric_limits<double>::infinity(), {0, 0, 1}};
        for (int k = 0; k < size(); ++k) {
            const SurfacePoint s = query(k, p, std::numeric_limits<double>::infinity());
            if (s.distance < best.distance) best = s;
        }
        return best;
    }
};

// Axis-aligned bounds of a primitive's solid.
struct Aabb {
    Vec3 lo, hi;
};
inline double distance2(Vec3 p, const Aabb& b) {
    const double dx = std::max(std::max(b.lo.x - p.x, 0.0), p.x - b.hi.x);
    const double dy = std::max(std::max(b.lo.y - p.y, 0.0), p.y - b.hi.y);
    const double dz = std::max(std::max(b.lo.z - p.z, 0.0), p.z - b.hi.z);
    return dx * dx + dy * dy + dz * dz;
}

// Static broad-phase index of the bounded primitives (boxes, heightfields; planes are unbounded and
// always tested): a uniform grid over x, y whose cells list, in increasing primitive index, every
// primitive whose AABB overlaps the cell. Built once; read-only afterwards (shared between worlds).
// `contact_radius` (the foot radius) pads each AABB so that "AABB farther than r" implies "no
// contact possible within r - contact_radius of a foot centre".
class TerrainGrid {
  public:
    TerrainGrid(const Terrain& t, double cell, double contact_radius) {
        n_planes_ = static_cast<int>(t.planes.size());
        const double inf = std::numeric_limits<double>::infinity();
        for (const Box& b : t.boxes) {
            Vec3 e;  // half extent of the rotated box along each world axis
            e.x = std::fabs(b.R.m[0][0]) * b.half.x + std::fabs(b.R.m[0][1]) * b.half.y + std::fabs(b.R.m[0][2]) * b.half.z;
            e.y = std::fabs(b.R.m[1][0]) * b.half.x + std::fabs(b.R.m[1][1]) * b.half.y + std::fabs(b.R.m[1][2]) * b.half.z;
            e.z = std::fabs(b.R.m[2][0]) * b.half.x + std::fabs(b.R.m[2][1]) * b.half.y + std::fabs(b.R.m[2][2]) * b.half.z;
            box_.push_back(pad({b.center - e, b.center + e}, contact_radius));
        }
        for (const Heightfield& f : t.fields) {
            // Solid below the surface; its distance is the vertical gap times the slope factor, so a
            // foot centre touches only below hmax + r / s_min.
            Aabb a{{f.ox, f.oy, -inf}, {f.ox + (f.nx - 1) * f.cell, f.oy + (f.ny - 1) * f.cell, f.hmax}};
            a = pad(a, contact_radius);
            a.hi.z = f.hmax + contact_radius / f.s_min;
            box_.push_back(a);
        }
        const int m = static_cast<int>(box_.size());
        if (m == 0) return;
        lo_x_ = lo_y_ = inf;
        double hi_x = -inf, hi_y = -inf;
        for (const Aabb& a : box_) {
            lo_x_ = std::min(lo_x_, a.lo.x); lo_y_ = std::min(lo_y_, a.lo.y);
            hi_x = std::max(hi_x, a.hi.x); hi_y = std::max(hi_y, a.hi.y);
        }
        // Cap the cell count (sparse terrain spread far apart) at a few per primitive.
        cell_ = cell;
        const double cap = std::max(4096.0, 4.0 * m);
        for (;;) {
            nx_ = static_cast<int>((hi_x - lo_x_) / cell_) + 1;
            ny_ = static_cast<int>((hi_y - lo_y_) / cell_) + 1;
            if (static_cast<double>(nx_) * ny_ <= cap) break;
            cell_ *= 2.0;
        }
        start_.assign(static_cast<size_t>(nx_) * ny_ + 1, 0);
        for (int pass = 0; pass < 2; ++pass) {  // count, then fill (CSR)
            std::vector<int> fill(start_.begin(), start_.end() - 1);
            for (int k = 0; k < m; ++k) {
                int i0, i1, j0, j1;
                if (!cells(box_[k], 0.0, i0, i1, j0, j1)) continue;
                for (int i = i0; i <= i1; ++i)
                    for (int j = j0; j <= j1; ++j) {
                        const size_t c = static_cast<size_t>(i) * ny_ + j;
                        if (pass == 0) ++start_[c + 1];
                        else items_[fill[c]++] = k + n_planes_;
                    }
            }
            if (pass == 0) {
                for (size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
                items_.assign(start_.back(), 0);
            }
        }
    }

    int bounded() const { return static_cast<int>(box_.size()); }
    // Padded AABB of terrain primitive k (k >= number of planes).
    const Aabb& bounds(int k) const { return box_[k - n_planes_]; }

    // Writes to `out` (room for bounded()), in increasing index, every bounded primitive whose padded
    // AABB is within r of p; returns their count. `mark` (one entry per bounded primitive) and
    // `stamp` are the caller's scratch. No allocation.
    template <class Marks>
    int query(Vec3 p, double r, int* out, Marks& mark, unsigned& stamp) const {
        int n = 0;
        if (box_.empty()) return 0;
        if (++stamp == 0) {  // wrapped: forget every old mark
            std::fill(mark.begin(), mark.end(), 0u);
            stamp = 1;
        }
        int i0, i1, j0, j1;
        if (!cells({p, p}, r, i0, i1, j0, j1)) return 0;
        const double r2 = r * r;
        for (int i = i0; i <= i1; ++i)
            for (int j = j0; j <= j1; ++j) {
                const size_t c = static_cast<size_t>(i) * ny_ + j;
                for (int q = start_[c]; q < start_[c + 1]; ++q) {
                    const int k = items_[q];
                    unsigned& mk = mark[k - n_planes_];
                    if (mk == stamp) continue;
                    mk = stamp;
                    if (distance2(p, box_[k - n_planes_]) <= r2) out[n++] = k;
                }
            }
        std::sort(out, out + n);  // index order: contacts sum as without the index
        return n;
    }

  private:
    static Aabb pad(Aabb a, double r) {
        r += 1e-9;  // rounding of the box rotation and of the queries: stay conservative
        const Vec3 e{r, r, r};
        return {a.lo - e, a.hi + e};
    }
    // Grid cells overlapped by a grown by r; false when none.
    bool cells(const Aabb& a, double r, int& i0, int& i1, int& j0, int& j1) const {
        const double u0 = (a.lo.x - r - lo_x_) / cell_, u1 = (a.hi.x + r - lo_x_) / cell_;
        const double v0 = (a.lo.y - r - lo_y_) / cell_, v1 = (a.hi.y + r - lo_y_) / cell_;
        if (!(u1 >= 0.0 && v1 >= 0.0 && u0 < nx_ && v0 < ny_)) return false;
        i0 = static_cast<int>(std::max(u0, 0.0)); i1 = static_cast<int>(std::min(u1, nx_ - 1.0));
        j0 = static_cast<int>(std::max(v0, 0.0)); j1 = static_cast<int>(std::min(v1, ny_ - 1.0));
        return true;
    }

    int n_planes_ = 0;
    std::vector<Aabb> box_;  // per bounded primitive, padded by the contact radius
    double lo_x_ = 0.0, lo_y_ = 0.0, cell_ = 1.0;
    int nx_ = 0, ny_ = 0;
    std::vector<int> start_, items_;
};

}  // namespace echinus

// Python twin: none (the World's per-(leg, primitive) contact history; echinus.sim.world reads it only through World).
// echinus/contact_history.hpp -- which touches of one foot act and whose tangential history each carries
// (Eq. 12-16's xi per touching (leg, primitive) pair; docs/model.md, "Contact history" and "Overlapping
// primitives as one surface"). Pure functions over a leg's slots; World::touches finds the touches.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include "echinus/math.hpp"

namespace echinus {
namespace contact_history {

// Two penetrations of one foot whose outward normals are within 30 deg of each other are one
// surface seen through overlapping primitives (coplanar board tops, a buried edge): only the deepest
// acts (docs/model.md, "Overlapping primitives"). At 30 deg, the buried edge of a coplanar neighbour is
// reached only once the foot is 13 % of r_s deep (1 - cos 30), far past the static overlap.
constexpr double kMergeCos = 0.86602540378443865;  // cos 30 deg

// Contact history per touching (leg, primitive) pair, kSlots per leg: a foot touches a handful.
struct Slot {
    int prim = -1;
    int active = 0;  // this touch exerted its surface's force (rep of its cluster)
    Vec3 hint;       // last normal: which face of a box the foot entered by (read for boxes only;
                     // the one-plane path leaves a plane slot's unset)
    Vec3 xi;         // tangential history, Eq. (12); zero unless active
};
constexpr int kSlots = 8;

// One penetration of a foot this step: primitive, its slot last step (or -1), overlap, normal.
// Plain doubles, not Vec3: an array of these is left uninitialised (it is on every leg's path).
struct Touch {
    int prim, prev;
    double delta;
    double nx, ny, nz;
    Vec3 n() const { return {nx, ny, nz}; }
};

inline Touch touch(int k, int prev, double delta, Vec3 n) { return {k, prev, delta, n.x, n.y, n.z}; }

// Keeps at most kSlots touches, the deepest, in index order.
inline void push(Touch* t, int& nt, const Touch& e) {
    if (nt < kSlots) { t[nt++] = e; return; }
    int s = 0;
    for (int j = 1; j < nt; ++j)
        if (t[j].delta < t[s].delta) s = j;
    if (!(e.delta > t[s].delta)) return;
    for (int j = s; j + 1 < nt; ++j) t[j] = t[j + 1];
    t[nt - 1] = e;
}

// Overlapping primitives as one surface: greedily, the deepest unassigned touch acts and absorbs
// every other whose normal is within 30 deg of its own (kMergeCos). rep[j] == j: touch j acts.
inline void cluster(const Touch* t, int nt, int* rep) {
    if (nt == 1) { rep[0] = 0; return; }
    for (int j = 0; j < nt; ++j) rep[j] = -1;
    for (;;) {
        int b = -1;
        for (int j = 0; j < nt; ++j)
            if (rep[j] < 0 && (b < 0 || t[j].delta > t[b].delta)) b = j;
        if (b < 0) return;
        rep[b] = b;
        for (int j = 0; j < nt; ++j)
            if (rep[j] < 0 && dot(t[j].n(), t[b].n()) >= kMergeCos) rep[j] = b;
    }
}

// Tangential history of acting touch j: its own if it acted last step, else that of a touch of
// its surface that did (the foot slid from one board onto the overlapping next), else none.
// ps: the leg's slots of last step (Touch::prev indexes them).
inline Vec3 history(const Slot* ps, const Touch* t, int nt, const int* rep, int j) {
    if (t[j].prev >= 0 && ps[t[j].prev].active) return ps[t[j].prev].xi;
    for (int m = 0; m < nt; ++m)
        if (m != j && rep[m] == j && t[m].prev >= 0 && ps[t[m].prev].active) return ps[t[m].prev].xi;
    return Vec3{};
}

}  // namespace contact_history
}  // namespace echinus

#include <gtest/gtest.h>

#include <cmath>

#include "echinus/contact_history.hpp"

using namespace echinus;
using namespace echinus::contact_history;

namespace {

// A unit normal tilted by `deg` from +z towards +x.
Vec3 tilted(double deg) {
    const double a = deg * M_PI / 180.0;
    return {std::sin(a), 0.0, std::cos(a)};
}

}  // namespace

TEST(ContactHistory, PushKeepsTheDeepestInIndexOrder) {
    Touch t[kSlots];
    int nt = 0;
    // Primitives 0..11 arrive in index order; depths 5, 1, 9, 3, 7, 2, 11, 4 | 6, 0.5, 10, 8.
    const double depth[] = {5, 1, 9, 3, 7, 2, 11, 4, 6, 0.5, 10, 8};
    for (int k = 0; k < 12; ++k) push(t, nt, touch(k, -1, depth[k], {0, 0, 1}));
    ASSERT_EQ(nt, kSlots);
    // The 8 deepest of the 12 are 11, 10, 9, 8, 7, 6, 5, 4 (primitives 6, 10, 2, 11, 4, 8, 0, 7).
    const int want[] = {0, 2, 4, 6, 7, 8, 10, 11};
    for (int j = 0; j < kSlots; ++j) {
        EXPECT_EQ(t[j].prim, want[j]) << "slot " << j;
        EXPECT_EQ(t[j].delta, depth[want[j]]);
    }
    // A touch no deeper than the shallowest kept is dropped (a tie keeps the earlier one).
    push(t, nt, touch(12, -1, 4.0, {0, 0, 1}));
    EXPECT_EQ(nt, kSlots);
    for (int j = 0; j < kSlots; ++j) EXPECT_EQ(t[j].prim, want[j]);
}

TEST(ContactHistory, TouchCarriesItsNormal) {
    const Touch e = touch(3, 1, 0.002, {0.6, 0.0, 0.8});
    EXPECT_EQ(e.prim, 3);
    EXPECT_EQ(e.prev, 1);
    EXPECT_EQ(e.delta, 0.002);
    EXPECT_EQ(e.n().x, 0.6);
    EXPECT_EQ(e.n().y, 0.0);
    EXPECT_EQ(e.n().z, 0.8);
}

TEST(ContactHistory, ClusterMergesNormalsWithin30Degrees) {
    // 0: floor; 1: a board top tilted 29 deg (same surface); 2: a step's side, 90 deg (another);
    // 3: tilted 31 deg, just outside the floor's cone (and 59 deg off the side).
    Touch t[kSlots];
    int nt = 0;
    push(t, nt, touch(0, -1, 0.003, tilted(0)));
    push(t, nt, touch(1, -1, 0.001, tilted(29)));
    push(t, nt, touch(2, -1, 0.002, tilted(90)));
    push(t, nt, touch(3, -1, 0.0005, tilted(31)));
    int rep[kSlots];
    cluster(t, nt, rep);
    EXPECT_EQ(rep[0], 0);  // deepest: acts
    EXPECT_EQ(rep[1], 0);  // 29 deg from it: absorbed
    EXPECT_EQ(rep[2], 2);  // 90 deg: a surface of its own
    EXPECT_EQ(rep[3], 3);  // 31 deg from the floor and 59 deg from the side: acts too
    // The cone's edge is cos 30 deg itself (>=); a depth tie goes to the lower index.
    Touch u[2] = {touch(0, -1, 0.001, {0, 0, 1}), touch(1, -1, 0.001, {0.5, 0, kMergeCos})};
    int ru[2];
    cluster(u, 2, ru);
    EXPECT_EQ(ru[0], 0);
    EXPECT_EQ(ru[1], 0);
    // One touch acts alone.
    int r1[1] = {-7};
    cluster(u + 1, 1, r1);
    EXPECT_EQ(r1[0], 0);
}

TEST(ContactHistory, HistoryCarriesAcrossACluster) {
    // Last step: slot 0 (board A) acted with xi_a; slot 1 (a box side) was touched but absorbed.
    Slot ps[kSlots];
    ps[0].prim = 4;
    ps[0].active = 1;
    ps[0].xi = {1e-4, -2e-4, 0.0};
    ps[1].prim = 7;
    ps[1].active = 0;
    ps[1].xi = {5.0, 5.0, 5.0};  // never read: an absorbed slot's history does not count
    {   // The foot slid onto board B (new, deeper): B acts and takes A's history.
        Touch t[2] = {touch(4, 0, 0.001, {0, 0, 1}), touch(5, -1, 0.002, {0, 0, 1})};
        int rep[2];
        cluster(t, 2, rep);
        ASSERT_EQ(rep[1], 1);
        ASSERT_EQ(rep[0], 1);
        const Vec3 h = history(ps, t, 2, rep, 1);
        EXPECT_EQ(h.x, 1e-4);
        EXPECT_EQ(h.y, -2e-4);
        EXPECT_EQ(h.z, 0.0);
    }
    {   // A acts again: its own history.
        Touch t[1] = {touch(4, 0, 0.001, {0, 0, 1})};
        int rep[1];
        cluster(t, 1, rep);
        EXPECT_EQ(history(ps, t, 1, rep, 0).x, 1e-4);
    }
    {   // Only the box side, which did not act last step, and a new board: no history to carry.
        Touch t[2] = {touch(7, 1, 0.001, {0, 0, 1}), touch(9, -1, 0.002, {0, 0, 1})};
        int rep[2];
        cluster(t, 2, rep);
        const Vec3 h = history(ps, t, 2, rep, 1);
        EXPECT_EQ(h.x, 0.0);
        EXPECT_EQ(h.y, 0.0);
        EXPECT_EQ(h.z, 0.0);
    }
    {   // A on a different surface (90 deg) from the acting new touch: A keeps its own, the new none.
        Touch t[2] = {touch(4, 0, 0.001, {1, 0, 0}), touch(5, -1, 0.002, {0, 0, 1})};
        int rep[2];
        cluster(t, 2, rep);
        ASSERT_EQ(rep[0], 0);
        ASSERT_EQ(rep[1], 1);
        EXPECT_EQ(history(ps, t, 2, rep, 0).y, -2e-4);
        EXPECT_EQ(history(ps, t, 2, rep, 1).x, 0.0);
    }
}

// Python twin: echinus.sim.world (World, BatchWorld: the validated, typed API over this core).
// The simulated robot: single rigid body (Eq. 1-5), soft-sphere contact at each leg end (Eq. 6-16),
// telescopic actuators, terrain. Semi-implicit (symplectic) Euler: velocities are updated from the
// forces at the start of the step, positions and attitude from the new velocities.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "echinus/actuator.hpp"
#include "echinus/contact.hpp"
#include "echinus/contact_history.hpp"
#include "echinus/line_alloc.hpp"
#include "echinus/math.hpp"
#include "echinus/robot.hpp"
#include "echinus/terrain.hpp"

namespace echinus {

// Eq. (1): q = [x, y, z, lambda_0..3, v_x, v_y, v_z, omega_x, omega_y, omega_z], plus time.
struct State {
    Vec3 position;          // centre of mass, world frame [m]
    Quat orientation;       // body -> world, (w, x, y, z)
    Vec3 velocity;          // world frame [m/s]
    Vec3 angular_velocity;  // body frame [rad/s]
    double time = 0.0;      // [s]
};

#if defined(__GNUC__) && defined(__x86_64__) && !defined(ECHINUS_NO_CLONES)
#define ECHINUS_STEP_CLONES 1
#else
#define ECHINUS_STEP_CLONES 0
#endif

class SimulationError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

class alignas(64) World {
  public:
    // broad_phase: test only the bounded primitives within reach of the robot (a neighbour list over
    // a static grid of the terrain, rebuilt when the centre has moved skin / 2); false tests them
    // all. Both give bit-identical results (the list always holds every primitive a foot can touch,
    // and is visited in index order).
    World(Robot robot, Terrain terrain, ContactParams contact, double dt, Vec3 gravity = {0, 0, -9.81},
          bool broad_phase = true, double skin = 0.1)
        : robot_(std::move(robot)), terrain_(std::move(terrain)), cp_(contact), dt_(dt), g_(gravity),
          broad_(broad_phase), skin_(skin) {
        const int n = robot_.n_legs();
        L_.assign(n, robot_.leg_min);
        rate_.assign(n, 0.0);
        load_.assign(n, 0.0);
        gain_.assign(n, 1.0);
        fault_gain_.assign(n, 1.0);
        flim_.assign(n, robot_.force_limit);
        force_.assign(n, Vec3{});
        slots_.assign(static_cast<size_t>(n) * kSlots, Slot{});
        near_.assign(n, 0);
        near_flag_.assign(n, 0);
        leg_flag_.assign(n, 0);
        for (const Vec3& d : robot_.dirs) {
            dx_.push_back(d.x);
            dy_.push_back(d.y);
            dz_.push_back(d.z);
        }
        nslot_.assign(n, 0);
        inv_j_ = {1.0 / robot_.inertia.x, 1.0 / robot_.inertia.y, 1.0 / robot_.inertia.z};
        inv_dt_ = 1.0 / dt_;
        // A foot centre is at most leg_max - r_s from the centre and touches only inside an AABB padded
        // by r_s, so every primitive it can touch is within leg_max + skin / 2 of the list's centre.
        list_r_ = robot_.leg_max + skin_;
        grid_ = std::make_shared<const TerrainGrid>(terrain_, list_r_, robot_.foot_radius);
        set_sum_direct();
        set_zero_load_acts();
        up_ = terrain_.planes.size() == 1 && terrain_.planes[0].n.x == 0.0 && terrain_.planes[0].n.y == 0.0 &&
              terrain_.planes[0].n.z == 1.0;
        const int nb = grid_->bounded();
        has_bounded_ = nb > 0;
        dt_m_ = dt_ / robot_.mass;
        skin2_ = 0.25 * skin_ * skin_;
        cand_.assign(nb, 0);
        mark_.assign(nb, 0u);
        foot_.assign(n, FootList{});
        foot_cand_.assign(static_cast<size_t>(n) * kFootCand, 0);
        if (!broad_) {
            for (int k = 0; k < nb; ++k) cand_[k] = static_cast<int>(terrain_.planes.size()) + k;
            set_candidates(nb);
        }
    }

    // Places the robot; leg_lengths may be null (all retracted). Clears contact history and loads.
    void reset(Vec3 position, Quat orientation, const double* leg_lengths, Vec3 velocity, Vec3 angular_velocity) {
        s_ = State{position, normalized(orientation), velocity, angular_velocity, 0.0};
        for (int i = 0; i < robot_.n_legs(); ++i) {
            L_[i] = leg_lengths ? leg_lengths[i] : robot_.leg_min;
            rate_[i] = 0.0;
            load_[i] = 0.0;
            force_[i] = Vec3{};
            nslot_[i] = 0;
        }
        n_near_ = 0;
        loaded_ = false;
        if (broad_) list_ok_ = false;
        ext_f_ = ext_t_ = Vec3{};
        set_sum_direct();
    }

    // n steps with the commanded leg speeds held [m/s]. No allocation. `flatten` inlines the whole
    // step into this loop whichever translation unit instantiates it (the binding's is large).
    // Two builds of the step loop on x86-64 with GCC/Clang: AVX2 (VEX three-operand code, pass 1
    // 4-wide; ~12 % faster on flat ground) and the baseline, chosen once by the CPU. No FMA in either
    // (avx2 does not enable it), so both round every operation alike: bit-identical results (the
    // ctest core.clones_bit_identical). Dispatched by hand: GCC 12's target_clones on a member
    // function drops exceptions (SimulationError) through the resolver.
    void step(const double* speeds, long n) {
#if ECHINUS_STEP_CLONES
        static const bool avx2 = (__builtin_cpu_init(), __builtin_cpu_supports("avx2"));
        if (avx2) {
            step_avx2(speeds, n);
            return;
        }
#endif
        step_base(speeds, n);
    }

    // Per-leg actuator gains: leg i moves at gain_i times its command (clamped to the leg speed), a
    // robot whose motors are not all alike. Kept across reset().
    void set_leg_gains(const double* g) {
        for (int i = 0; i < robot_.n_legs(); ++i) gain_[i] = g[i];
    }
    const LineVec<double>& leg_gains() const { return gain_; }
    // A leg fault (echinus.sim.faults): leg i moves at factor x its gain (0 = stuck where it is) and
    // stalls above force_limit [N]. Kept across reset(); (1, robot force limit) = healthy.
    void set_leg_fault(int i, double factor, double force_limit) {
        fault_gain_[i] = factor;
        flim_[i] = force_limit;
        set_zero_load_acts();
        loaded_ = true;  // the loads were checked against the old limit: pass 1 reads them all once
    }
    const LineVec<double>& leg_fault_gains() const { return fault_gain_; }
    const LineVec<double>& leg_force_limits() const { return flim_; }

    // Constant external force (world frame, at the centre) [N] and torque (world frame) [N m].
    void set_external_wrench(Vec3 force, Vec3 torque) {
        ext_f_ = force;
        ext_t_ = torque;
        set_sum_direct();
    }
    // Instantaneous change of momentum [N s] at the centre, and of angular momentum [N m s].
    void apply_impulse(Vec3 impulse, Vec3 angular_impulse) {
        s_.velocity += (1.0 / robot_.mass) * impulse;
        const Vec3 lb = mul_t(to_matrix(s_.orientation), angular_impulse);
        s_.angular_velocity += Vec3{lb.x * inv_j_.x, lb.y * inv_j_.y, lb.z * inv_j_.z};
    }

    // Total mechanical energy [J]: kinetic + gravity potential + stored contact springs (the acting
    // contacts only, as the force law).
    double energy() const {
        const Vec3& J = robot_.inertia;
        const Vec3& w = s_.angular_velocity;
        double e = 0.5 * robot_.mass * norm2(s_.velocity) +
                   0.5 * (J.x * w.x * w.x + J.y * w.y * w.y + J.z * w.z * w.z) - robot_.mass * dot(g_, s_.position);
        const Mat3 R = to_matrix(s_.orientation);
        const int nb = grid_->bounded(), n_planes = static_cast<int>(terrain_.planes.size());
        std::vector<int> all(nb);
        for (int k = 0; k < nb; ++k) all[k] = n_planes + k;
        for (int i = 0; i < robot_.n_legs(); ++i) {
            const Vec3 c = s_.position + R * ((L_[i] - robot_.foot_radius) * robot_.dirs[i]);
            Touch t[kSlots];
            int rep[kSlots];
            const int nt = touches(i, c, true, all.data(), nb, t);
            contact_history::cluster(t, nt, rep);
            for (int j = 0; j < nt; ++j)
                if (rep[j] == j) e += 0.5 * cp_.k_n * t[j].delta * t[j].delta;
            for (int j = 0; j < nslot_[i]; ++j) e += 0.5 * cp_.k_s * norm2(slots_[i * kSlots + j].xi);
        }
        return e;
    }

    const State& state() const { return s_; }
    const Robot& robot() const { return robot_; }
    const Terrain& terrain() const { return terrain_; }
    const ContactParams& contact() const { return cp_; }
    double dt() const { return dt_; }
    Vec3 gravity() const { return g_; }
    const LineVec<double>& leg_lengths() const { return L_; }
    const LineVec<double>& leg_rates() const { return rate_; }
    const LineVec<double>& leg_loads() const { return load_; }
    const LineVec<Vec3>& contact_forces() const { return force_; }
    bool broad_phase() const { return broad_; }
    // Bounded primitives (boxes, heightfields) the step currently tests; planes are always tested.
    int candidates() const { return n_cand_; }

  private:
    struct ContactSum {
        Vec3 force, torque;  // on the robot, world frame; torque about the centre
    };

    // One open contact of a foot centred at c with outward normal n and overlap delta (Eq. 6-16).
    void add_contact(ContactSum& acc, Vec3& xi, Vec3 c, Vec3 n, double delta, Vec3 x, Vec3 v, Vec3 w_world,
                     Vec3 v_expand) const {
        const double rs = robot_.foot_radius;
        const Vec3 p = contact_point(c, n, rs, delta);
        const Vec3 rp = p - x;
        const Vec3 vp = contact_velocity(v, w_world, rp, v_expand);
        const double vn = dot(vp, n);
        const double fn = normal_force(cp_, delta, vn);
        const Vec3 us = vp - vn * n;  // Eq. (13)
        xi = project_history(xi, n);
        const Vec3 ft = tangential_force(cp_, xi, us, fn, dt_);
        const Vec3 fc = fn * n + ft;
        acc.force += fc;
        acc.torque += cross(rp, fc);
    }

    // add_contact for flat ground, n = (+-0, +-0, 1), c.x and c.y finite and not -0, the same bits:
    // - p = c - k n (k = r_s - delta/2, finite): k n.x is +-0, and c.x - (+-0) = c.x for every c.x
    //   but -0 (c.x != 0: exact; +0 - (+-0) = +0; only -0 - (-0) = +0 differs), so p.x = c.x exactly
    //   (and p.y = c.y); p.z = c.z - k (k * 1 = k). So v_p . n no longer waits for the overlap.
    // - v_n = (v_p.x n.x + v_p.y n.y) + v_p.z: the first sum is +-0 when v_p.x, v_p.y are finite, so
    //   v_n = v_p.z exactly when v_p.z != 0 (else the general path, from the same inputs).
    // - u_s = v_p - v_n n and f_c = f_n n + f_t with n.z = 1: the z products by 1 are exact.
    //   The force and torque are returned as they are, not added to a zero sum (the caller does).
    void add_contact_up(Vec3& fc, Vec3& tq, Vec3& xi, Vec3 c, Vec3 n, double delta, Vec3 x, Vec3 v,
                        Vec3 w_world, Vec3 v_expand) const {
        const double k = robot_.foot_radius - 0.5 * delta;  // contact_point's r_s - delta / 2
        const Vec3 rp{c.x - x.x, c.y - x.y, (c.z - k) - x.z};
        const Vec3 vp = contact_velocity(v, w_world, rp, v_expand);
        if (!(vp.x * n.x + vp.y * n.y == 0.0 && vp.z != 0.0)) {
            ContactSum acc{};
            add_contact(acc, xi, c, n, delta, x, v, w_world, v_expand);
            fc = acc.force;
            tq = acc.torque;
            return;
        }
        const double vn = vp.z;
        const double fn = normal_force(cp_, delta, vn);
        const Vec3 us{vp.x - vn * n.x, vp.y - vn * n.y, vp.z - vn};  // Eq. (13)
        xi = project_history(xi, n);
        const Vec3 ft = tangential_force(cp_, xi, us, fn, dt_);
        fc = Vec3{fn * n.x + ft.x, fn * n.y + ft.y, fn + ft.z};
        tq = cross(rp, fc);
    }

    // The contact history's slots and touches (contact_history.hpp), by their short names here.
    using Slot = contact_history::Slot;
    using Touch = contact_history::Touch;
    static constexpr int kSlots = contact_history::kSlots;

    // Every primitive the foot centred at c penetrates: the planes (when `planes_on`) and the bounded
    // primitives cand[0..nc), in index order. Box queries take the face hint from the leg's slot.
    int touches(int i, Vec3 c, bool planes_on, const int* cand, int nc, Touch* t) const {
        const double rs = robot_.foot_radius;
        const Slot* ps = &slots_[static_cast<size_t>(i) * kSlots];
        const int pn = nslot_[i];
        auto prev_of = [&](int k) {
            for (int j = 0; j < pn; ++j)
                if (ps[j].prim == k) return j;
            return -1;
        };
        int nt = 0;
        const int n_planes = static_cast<int>(terrain_.planes.size());
        if (planes_on) {
            for (int k = 0; k < n_planes; ++k) {
                const Plane& p = terrain_.planes[k];
                const double delta = overlap(dot(p.n, c) - p.offset, rs);
                if (delta > 0.0) contact_history::push(t, nt, contact_history::touch(k, prev_of(k), delta, p.n));
            }
        }
        for (int q = 0; q < nc; ++q) {
            const int k = cand[q];
            const Aabb& a = grid_->bounds(k);  // padded by r_s: outside, no contact
            if (c.x < a.lo.x || c.x > a.hi.x || c.y < a.lo.y || c.y > a.hi.y || c.z < a.lo.z || c.z > a.hi.z)
                continue;
            const int pj = prev_of(k);
            const SurfacePoint sp = terrain_.query_bounded(k - n_planes, c, rs, pj >= 0 ? ps[pj].hint : Vec3{});
            const double delta = overlap(sp.distance, rs);
            if (delta > 0.0) contact_history::push(t, nt, contact_history::touch(k, pj, delta, sp.normal));
        }
        return nt;
    }

    // The step's force sum starts at f0_ = ext_f + m g; true when it and the torque sum (ext_t)
    // start without a -0 component (step_once).
    void set_sum_direct() {
        auto neg0 = [](double a) { return a == 0.0 && std::signbit(a); };
        auto any = [&](Vec3 a) { return neg0(a.x) || neg0(a.y) || neg0(a.z); };
        f0_ = ext_f_ + robot_.mass * g_;
        sum_direct_ = !any(f0_) && !any(ext_t_);
    }

    // Whether a zero axial load stalls a motor (0 > its force limit) or back-drives a leg (0 >
    // backdrive_force): never for a valid robot, but then pass 1 must read every leg's load.
    void set_zero_load_acts() {
        bool any = 0.0 > robot_.backdrive_force;
        for (int i = 0; i < robot_.n_legs(); ++i) any |= 0.0 > flim_[i];
        zero_load_acts_ = any;
    }

    void set_candidates(int nc) {
        n_cand_ = nc;
        ++cand_gen_;  // every foot's sublist is of the old list: rebuilt on its next use
        cand_top_ = -std::numeric_limits<double>::infinity();
        for (int q = 0; q < nc; ++q) cand_top_ = std::max(cand_top_, grid_->bounds(cand_[q]).hi.z);
    }

    // Per-foot sublist of the robot's candidates (temporal coherence): the candidates whose padded AABB
    // is within kFootSkin of where the foot centre was when it was built, in the list's (index) order.
    // While the foot centre stays within kFootSkin of there, every candidate whose padded AABB holds it
    // (the only ones touches() queries) is in the sublist, so touches() sees the same primitives in the
    // same order: bit-identical. A NaN centre fails the distance test and gets an empty sublist (the
    // full list's queries would all miss too). Over kFootCand candidates: the robot's whole list; a robot
    // list under kFootListFrom (the slope's landing and slab, a flight of steps) is scanned as it is.
    static constexpr int kFootCand = 16;
    static constexpr int kFootListFrom = 8;
    static constexpr double kFootSkin = 0.02;  // [m]: a foot moves < 1 mm a step
    struct FootList {
        double x = 0.0, y = 0.0, z = 0.0;  // foot centre at the build
        double top = -std::numeric_limits<double>::infinity();  // highest padded AABB top of the list used
        std::uint64_t gen = 0;  // cand_gen_ at the build (0: never built; 64 bits never wrap)
        int n = 0;  // entries in foot_cand_, or -1: too many, use the robot's list
    };
    // `top`: the highest padded AABB top of the list handed back (the sublist's, or the robot's).
    void foot_candidates(int i, Vec3 c, const int*& cand, int& nc, double& top) {
        FootList& fl = foot_[i];
        const double ex = c.x - fl.x, ey = c.y - fl.y, ez = c.z - fl.z;
        if (!(fl.gen == cand_gen_ && ex * ex + ey * ey + ez * ez <= kFootSkin * kFootSkin)) {
            // Conservative by far more than the rounding of either distance (relative 1e-15 of the
            // coordinates): a margin of 1e-6 of the skin plus 1e-12 of the largest coordinate.
            const double big = std::max(std::max(std::fabs(c.x), std::fabs(c.y)), std::max(std::fabs(c.z), 1.0));
            const double r = kFootSkin * (1.0 + 1e-6) + 1e-12 * big;
            const double r2 = r * r;
            int* out = &foot_cand_[static_cast<size_t>(i) * kFootCand];
            int m = 0;
            double t = -std::numeric_limits<double>::infinity();
            for (int q = 0; q < n_cand_; ++q) {
                const int k = cand_[q];
                const Aabb& a = grid_->bounds(k);
                if (!(distance2(c, a) <= r2)) continue;
                if (m == kFootCand) { m = -1; break; }
                out[m++] = k;
                t = std::max(t, a.hi.z);
            }
            fl.x = c.x; fl.y = c.y; fl.z = c.z;
            fl.gen = cand_gen_;
            fl.n = m;
            fl.top = m < 0 ? cand_top_ : t;
        }
        top = fl.top;
        if (fl.n < 0) return;
        cand = &foot_cand_[static_cast<size_t>(i) * kFootCand];
        nc = fl.n;
    }

    // GCC's straight-line (SLP) vectoriser packs Vec3 components into vector registers and back
    // (shuffles, stack round trips) on the step's dependency chain: off for the step loops (GCC only;
    // the loop vectoriser, which pass 1 uses, stays on). It changes no operation, only registers.
#if defined(__GNUC__) && !defined(__clang__)
#define ECHINUS_STEP_OPT optimize("no-tree-slp-vectorize"),
#else
#define ECHINUS_STEP_OPT
#endif
#if defined(__GNUC__)
    __attribute__((ECHINUS_STEP_OPT flatten, hot))
#endif
    void step_base(const double* speeds, long n) {
        for (long k = 0; k < n; ++k) step_once(speeds);
    }
#if ECHINUS_STEP_CLONES
    __attribute__((ECHINUS_STEP_OPT flatten, hot, target("avx2"))) void step_avx2(const double* speeds, long n) {
        for (long k = 0; k < n; ++k) step_once(speeds);
    }
#endif

    struct Pass1 {  // the constants of pass 1 of step_once
        double dt, inv_dt, vmax, lmin, lmax, bdf, bdd, rs, h0, m0x, m0y, m0z, xz, mzx, mzy, mzz, top;
    };
    // Pass 1 of step_once, branch-free over restrict parameters (GCC ignores restrict on locals) so
    // that it vectorises: actuator.hpp's leg_rate and advance_leg, the same operations in the same
    // order, then flag 1 = the foot may touch the one plane, 2 = it may reach a candidate's top
    // (Tops; without candidates the top is -inf and no foot is at or below it, so the test is left out).
    // !Loaded: no leg's load exceeds its force limit or the back-drive force (step_once checks), so
    // the stall and the back-drive leave every u as it is and are left out, with their division and
    // the read of the loads (a wide load of the previous step's scalar stores, which cannot forward).
    template <bool Tops, bool Loaded>
    static void advance_and_flag(int n, const Pass1& c, const double* __restrict cmd,
                                 const double* __restrict gain, const double* __restrict fgain,
                                 const double* __restrict flim, const double* __restrict dx,
                                 const double* __restrict dy, const double* __restrict dz,
                                 double* __restrict L, double* __restrict rate, const double* __restrict load,
                                 double* __restrict flag) {
        for (int i = 0; i < n; ++i) {
            double u = (gain[i] * fgain[i]) * cmd[i];
            u = std::min(std::max(u, -c.vmax), c.vmax);
            if (Loaded) {
                const double ld = load[i];
                u = ((u > 0.0) & (ld > flim[i])) ? 0.0 : u;  // the motor stalls
                const double back = -std::min((ld - c.bdf) / c.bdd, c.vmax);  // back-driven
                u = ld > c.bdf ? std::min(u, back) : u;
            }
            const double l0 = L[i];
            const double next = std::min(std::max(l0 + c.dt * u, c.lmin), c.lmax);
            rate[i] = (next - l0) * c.inv_dt;
            L[i] = next;
            const double reach = next - c.rs;
            // flags as doubles (1 + 2): a double compare selects a double without leaving SSE2
            const double near_plane = c.h0 + reach * (c.m0x * dx[i] + c.m0y * dy[i] + c.m0z * dz[i]) < c.rs ? 1.0 : 0.0;
            if (Tops) {
                const double near_top = c.xz + reach * (c.mzx * dx[i] + c.mzy * dy[i] + c.mzz * dz[i]) <= c.top ? 2.0 : 0.0;
                flag[i] = near_plane + near_top;
            } else {
                flag[i] = near_plane;
            }
        }
    }

    static constexpr std::uint64_t kNegZero = 0x8000000000000000ull;  // the bits of -0.0
    static std::uint64_t flag_bits(double f) {
        std::uint64_t b;
        std::memcpy(&b, &f, sizeof b);
        return b;
    }

    void step_once(const double* speeds) {
        const Robot& r = robot_;
        const int n = r.n_legs();
        const double rs = r.foot_radius;
        const Mat3 R = to_matrix(s_.orientation);
        const Vec3 w_world = R * s_.angular_velocity;

        Vec3 F = f0_;  // ext_f + m g (set_sum_direct)
        Vec3 T = ext_t_;
        const Vec3 x = s_.position, v = s_.velocity;
        // (no bounded primitive: the list stays empty, n_cand_ = 0, without asking the grid)
        if (broad_ && has_bounded_ && !(list_ok_ && norm2(x - list_x_) <= skin2_)) {
            set_candidates(grid_->query(x, list_r_, cand_.data(), mark_, stamp_));
            list_x_ = x;
            list_ok_ = true;
        }
        const Plane* planes = terrain_.planes.data();
        const int n_planes = static_cast<int>(terrain_.planes.size());
        // Each plane's normal in the body frame and the centre's height above it: a foot's distance
        // to plane k is then h_k + (L - r_s) (m_k . d_i), without rotating the leg (early out). The
        // same for world z against the top of the candidate primitives.
        for (int k = 0; k < n_planes && k < kMaxFastPlanes; ++k) {
            plane_m_[k] = mul_t(R, planes[k].n);
            plane_h_[k] = dot(planes[k].n, x) - planes[k].offset;
        }
        const bool fast_planes = n_planes <= kMaxFastPlanes;
        const Vec3 mz{R.m[2][0], R.m[2][1], R.m[2][2]};
        const int nc = n_cand_;
        // Structure of arrays. Pass 1 (advance_and_flag, vectorised) advances every actuator with the
        // axial load of the previous step and flags the feet that can touch a plane (1) or a
        // candidate primitive (2); pass 2 lists the flagged legs; contacts follow for those only.
        int nnear = 0;
        bool loaded_next = false;  // a load computed this step acts in the next one's pass 1
        {
            const double dt = dt_, inv_dt = inv_dt_;
            const double vmax = r.leg_speed, lmin = r.leg_min, lmax = r.leg_max;
            const double bdf = r.backdrive_force, bdd = r.backdrive_damping;
            double* L = L_.data();
            const double* dx = dx_.data();
            const double* dy = dy_.data();
            const double* dz = dz_.data();
            double* flag = leg_flag_.data();
            const bool one_plane = n_planes == 1;
            // no plane: h0 = +inf never flags; one plane: the early-out test of the body frame
            const Vec3 m0 = one_plane ? plane_m_[0] : Vec3{};
            const double h0 = one_plane ? plane_h_[0] : std::numeric_limits<double>::infinity();
            const double top = nc > 0 ? cand_top_ : -std::numeric_limits<double>::infinity();
            Pass1 c{dt, inv_dt, vmax, lmin, lmax, bdf, bdd, rs, h0, m0.x, m0.y, m0.z, x.z, mz.x, mz.y, mz.z, top};
            // Does a load act on an actuator this step? The last step tested each load it computed
            // (loaded_, with pass 1's comparisons); every other load is +0, which acts only when
            // zero_load_acts_. So !loaded is exact.
#ifdef ECHINUS_FULL_PASS1  // the reference build of the ctest core.pass1_shortcut_bit_identical
            const bool loaded = true;
#else
            const bool loaded = zero_load_acts_ || loaded_;
#endif
            const double *gain = gain_.data(), *fgain = fault_gain_.data(), *flim = flim_.data();
            double *rate = rate_.data(), *load = load_.data();
            if (nc > 0) {
                if (loaded) advance_and_flag<true, true>(n, c, speeds, gain, fgain, flim, dx, dy, dz, L, rate, load, flag);
                else advance_and_flag<true, false>(n, c, speeds, gain, fgain, flim, dx, dy, dz, L, rate, load, flag);
            } else {
                if (loaded) advance_and_flag<false, true>(n, c, speeds, gain, fgain, flim, dx, dy, dz, L, rate, load, flag);
                else advance_and_flag<false, false>(n, c, speeds, gain, fgain, flim, dx, dy, dz, L, rate, load, flag);
            }
            if (n_planes > 1) {  // several planes: each in the body frame, or all legs when too many
                for (int i = 0; i < n; ++i) {
                    const double reach = L[i] - rs;
                    bool near = !fast_planes;
                    for (int k = 0; k < n_planes && fast_planes; ++k) {
                        const Vec3& m = plane_m_[k];
                        near |= plane_h_[k] + reach * (m.x * dx[i] + m.y * dy[i] + m.z * dz[i]) < rs;
                    }
                    if (near && flag[i] < 1.0) flag[i] += 1.0;  // flag 1 or 3
                }
            }
            int* near_leg = near_.data();
            int* near_flag = near_flag_.data();
            // A leg out of reach is open: its history resets (Eq. 12, delta_S0 = 0), no force, no load.
            // Only a leg listed last step can hold any (every other was reset when it left the list,
            // or by reset()), so only those are cleared, not every open leg every step.
            for (int q = 0; q < n_near_; ++q) {
                const int i = near_leg[q];
                if (flag[i] == 0.0) {
                    nslot_[i] = 0;
                    force_[i] = Vec3{};
                    load_[i] = 0.0;
                }
            }
            // A flag is +0.0 or 1, 2, 3: nonzero bits <=> flagged (an integer test). Four legs at a
            // time first: most feet are in the air.
            auto list = [&](int i) {
                if (flag_bits(flag[i]) != 0) {
                    near_leg[nnear] = i;
                    near_flag[nnear++] = static_cast<int>(flag[i]);
                }
            };
            int i = 0;
            for (; i + 4 <= n; i += 4) {
                if ((flag_bits(flag[i]) | flag_bits(flag[i + 1]) | flag_bits(flag[i + 2]) | flag_bits(flag[i + 3])) == 0)
                    continue;
                list(i), list(i + 1), list(i + 2), list(i + 3);
            }
            for (; i < n; ++i) list(i);
            n_near_ = nnear;
        }
        const bool sublists = broad_ && nc >= kFootListFrom;  // each flagged foot scans its own sublist
        for (int q = 0; q < nnear; ++q) {
            const int i = near_[q];
            int flag = near_flag_[q];
            const double reach = L_[i] - rs;
            const Vec3 d = R * r.dirs[i];
            const Vec3 c = x + reach * d;
            Slot* ps = &slots_[static_cast<size_t>(i) * kSlots];
            const int* fcand = cand_.data();
            int fnc = nc;  // read only when flag & 2
            if (sublists && flag >= 2) {
                // The foot's own top: touches() skips every candidate whose padded AABB top is below
                // c.z, so with c.z above the top of the list it would be handed, it queries none: the
                // leg is as if flagged for the planes only (1: the one-plane path) or for nothing (0).
                // Pass 1's reach test against the robot's tallest top could not do this: it has no foot
                // centre, so no proof that the foot is still within its sublist's skin. (NaN: no cut.)
                double top;
                foot_candidates(i, c, fcand, fnc, top);
                if (c.z > top) {
                    fnc = 0;
                    flag &= 1;
                    if (flag == 0) {  // touches() would find nothing: the reset of nt == 0 below
                        nslot_[i] = 0;
                        force_[i] = Vec3{};
                        load_[i] = 0.0;
                        continue;
                    }
                }
            }
            if (flag == 1 && n_planes == 1) {
                // One plane and nothing else in reach: the general path below reduced to one touch
                // (same arithmetic, bit-identical), without its bookkeeping.
                // Flat ground (up_: n = (+-0, +-0, 1)) with c.x, c.y finite: n . c = (+-0) + c.z, and
                // the overlap is r_s - (c.z - offset) bit for bit (if c.z is +-0, both are r_s - (+-0)).
                // A branch, not a select: the dot product stays off the step's dependency chain.
                // add_contact_up also needs c.x, c.y other than -0 (an integer test of the bits; +0 is
                // common: a leg in the xz plane of a robot at y = 0); else the general path, which is
                // exact for every input.
                const Plane& pl = planes[0];
                const bool up = up_ && pl.n.x * c.x + pl.n.y * c.y == 0.0 &&
                                (flag_bits(c.x) != kNegZero) & (flag_bits(c.y) != kNegZero);
                double delta;
                if (up) delta = overlap(c.z - pl.offset, rs);
                else delta = overlap(dot(pl.n, c) - pl.offset, rs);
                if (!(delta > 0.0)) {
                    nslot_[i] = 0;
                    force_[i] = Vec3{};
                    load_[i] = 0.0;
                    continue;
                }
                // The general path's history: the plane's own slot (slot 0 when it was touched: slots
                // are in index order and the plane is primitive 0), never a box's the foot just left.
                Vec3 xi = (nslot_[i] > 0 && ps[0].prim == 0 && ps[0].active) ? ps[0].xi : Vec3{};
                Vec3 fc, tq;  // the contact's force and torque
                if (up) {
                    add_contact_up(fc, tq, xi, c, pl.n, delta, x, v, w_world, rate_[i] * d);
                } else {
                    ContactSum acc{};
                    add_contact(acc, xi, c, pl.n, delta, x, v, w_world, rate_[i] * d);
                    fc = acc.force;
                    tq = acc.torque;
                }
                ps[0].prim = 0;  // no hint: only box queries read one, for a box's slot
                ps[0].active = 1;
                ps[0].xi = xi;
                nslot_[i] = 1;
                // The sum over one touch is 0 + f_c (0 + x = x but for -0, which it makes +0). With no
                // -0 in F and T at the start (sum_direct_), F + f_c == F + (0 + f_c) bit for bit
                // (for F != -0 a +-0 term adds alike) and F never becomes -0 (a + b = -0 needs a = -0):
                // one addition off the chain. The leg's recorded force is 0 + f_c as before.
                const Vec3 f0 = Vec3{} + fc;
                Vec3& fr = force_[i];  // by component: a struct copy went through the stack
                fr.x = f0.x;
                fr.y = f0.y;
                fr.z = f0.z;
                load_[i] = -dot(f0, d);
                loaded_next |= (load_[i] > flim_[i]) | (load_[i] > r.backdrive_force);
                if (sum_direct_) {
                    F += fc;
                    T += tq;
                } else {
                    F += f0;
                    T += Vec3{} + tq;
                }
                continue;
            }
            Touch t[kSlots];
            const int nt = touches(i, c, flag & 1, fcand, (flag & 2) ? fnc : 0, t);
            if (nt == 0) {
                nslot_[i] = 0;
                force_[i] = Vec3{};
                load_[i] = 0.0;
                continue;
            }
            int rep[kSlots];
            contact_history::cluster(t, nt, rep);
            double xs[kSlots][3];  // every history is read before any slot is overwritten
            for (int j = 0; j < nt; ++j)
                if (rep[j] == j) {
                    const Vec3 h = contact_history::history(ps, t, nt, rep, j);
                    xs[j][0] = h.x; xs[j][1] = h.y; xs[j][2] = h.z;
                }
            const Vec3 v_expand = rate_[i] * d;
            ContactSum acc{};
            for (int j = 0; j < nt; ++j) {  // index order, as the sum over primitives always was
                Slot& sl = ps[j];
                sl.prim = t[j].prim;
                sl.active = rep[j] == j;
                sl.hint = t[j].n();
                if (rep[j] != j) {
                    sl.xi = Vec3{};
                    continue;
                }
                sl.xi = Vec3{xs[j][0], xs[j][1], xs[j][2]};
                add_contact(acc, sl.xi, c, sl.hint, t[j].delta, x, v, w_world, v_expand);
            }
            nslot_[i] = nt;
            force_[i] = acc.force;
            load_[i] = -dot(acc.force, d);  // compression along the leg
            loaded_next |= (load_[i] > flim_[i]) | (load_[i] > r.backdrive_force);
            F += acc.force;
            T += acc.torque;
        }

        loaded_ = loaded_next;
        // Eq. (2): translational, semi-implicit.
        s_.velocity += dt_m_ * F;  // dt / m
        s_.position += dt_ * s_.velocity;
        // Eq. (4): Euler's equations in the principal body frame (Eq. 5 when J is isotropic).
        const Vec3 M = mul_t(R, T);
        Vec3& w = s_.angular_velocity;
        const Vec3& J = r.inertia;
        const Vec3 wdot{(M.x - (J.z - J.y) * w.y * w.z) * inv_j_.x,
                        (M.y - (J.x - J.z) * w.z * w.x) * inv_j_.y,
                        (M.z - (J.y - J.x) * w.x * w.y) * inv_j_.z};
        w += dt_ * wdot;
        // Eq. (3), then renormalise so the quaternion stays a rotation.
        const Quat qd = quat_derivative(s_.orientation, w);
        Quat& q = s_.orientation;
        q = normalized({q.w + dt_ * qd.w, q.x + dt_ * qd.x, q.y + dt_ * qd.y, q.z + dt_ * qd.z});
        s_.time += dt_;

        // finite(position, velocity, w) and isfinite(q.w), as one test: x - x is +0 for a finite x and
        // NaN for an infinite or NaN one, and a sum of +0s is +0 while a NaN term makes it NaN.
        const Vec3 z = (s_.position - s_.position) + (s_.velocity - s_.velocity) + (w - w);
        if (!(((z.x + z.y) + z.z) + (q.w - q.w) == 0.0)) fail();
    }

    [[noreturn]] void fail() const {
        int worst = 0;
        double big = -1.0;
        for (int i = 0; i < robot_.n_legs(); ++i) {
            const double f = finite(force_[i]) ? norm(force_[i]) : std::numeric_limits<double>::infinity();
            if (f > big) { big = f; worst = i; }
        }
        char buf[256];
        std::snprintf(buf, sizeof buf,
                      "simulation went non-finite at t = %.6f s (leg %d, contact force %.3g N, length %.6g m); "
                      "reduce dt or the contact stiffness k_n", s_.time, worst, big, L_[worst]);
        throw SimulationError(buf);
    }

    Robot robot_;
    Terrain terrain_;
    ContactParams cp_;
    static constexpr int kMaxFastPlanes = 4;
    Vec3 f0_{};
    double dt_m_ = 0.0, skin2_ = 0.0;  // dt / m, (skin / 2)^2 as 0.25 skin skin
    bool has_bounded_ = false;  // the terrain has a box or a heightfield
    bool sum_direct_ = true;  // F and T start without a -0 component (set_sum_direct)
    bool zero_load_acts_ = false;  // set_zero_load_acts
    bool up_ = false;  // one plane, and it is flat ground: n = (+-0, +-0, 1) (add_contact_up)
    Vec3 plane_m_[kMaxFastPlanes];
    double plane_h_[kMaxFastPlanes] = {};
    double dt_, inv_dt_;
    Vec3 g_;
    Vec3 inv_j_;
    State s_;
    LineVec<double> L_, rate_, load_, gain_, fault_gain_, flim_;
    LineVec<Vec3> force_;
    LineVec<Slot> slots_;  // n_legs x kSlots
    LineVec<double> dx_, dy_, dz_;  // leg directions, body frame, by component
    LineVec<int> near_, near_flag_;  // the legs in reach this step (and their flags), n_near_ of them
    int n_near_ = 0;
    bool loaded_ = false;  // a load of the last step exceeds its leg's force limit or the back-drive force
    LineVec<double> leg_flag_;  // pass 1's flags per leg: 0 out of reach, 1 near a plane, 2 near the candidates, 3 both
    LineVec<int> nslot_;
    // Broad phase: static grid (shared by copies), neighbour list of bounded primitives in index order.
    bool broad_;
    double skin_, list_r_ = 0.0;
    std::shared_ptr<const TerrainGrid> grid_;
    LineVec<int> cand_;  // sized to all bounded primitives; the first n_cand_ are in the list
    int n_cand_ = 0;
    double cand_top_ = -std::numeric_limits<double>::infinity();  // highest padded AABB top in the list
    Vec3 list_x_{};
    bool list_ok_ = false;
    LineVec<unsigned> mark_;
    unsigned stamp_ = 0;
    std::uint64_t cand_gen_ = 0;  // bumped by set_candidates
    LineVec<FootList> foot_;
    LineVec<int> foot_cand_;  // n_legs x kFootCand
    Vec3 ext_f_{}, ext_t_{};
};

}  // namespace echinus

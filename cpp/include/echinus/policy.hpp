// echinus/policy.hpp -- a learned leg-speed field on top of the gait law (docs/learning.md).
//
// Freestanding C++11 like gait.hpp (math.h only, no allocation): the firmware could build it. One small
// function shared by every leg, fed that leg's direction r = (i, j, k) in the law's steered heading frame
// (Eq. 17), so the same parameters run on any leg count (the learned form of Sec. 3.2's symmetry argument):
//
//   p_n = clamp(w_law * law_n / v + gain * (L*_n - l_n) + B_n, -1, 1)
//   u_n = v * (M > 0 ? (1 - M) p_n + M law_n / v : p_n),   M = clamp(sum_g sigma_g mix_g, 0, 1)
//   L*_n = clamp(0.5 + A_n, 0, 1)            target length, as a fraction of the stroke
//   A_n = sum_g sigma_g (a_g . phi(r_n)),   B_n = sum_g sigma_g (b_g . phi(r_n))
//
// law_n = the omnidirectional law's command (gait::step: odometry, drift steering, stall kicks, escapes
// run unchanged underneath), l_n = the leg's length estimate (its own commands integrated, clipped to the
// stroke: the prototype cannot sense leg length), phi = the 16 real polynomials of degree <= 3 on the
// sphere, sigma_g the global signals: 1, the estimated ground slope along / across the heading (the plane
// through the three lowest estimated feet), the stall signal (still_time / stall_time, <= 1), the kick
// signal (1 while the law's stall kick or escape runs, then falling linearly to 0 over kick_hold seconds,
// else 0), the turn signal (max(0, |psi_1 - psi_2| - turn_dead) [rad]: the tracker's heading psi low-passed
// twice in cascade with time constant turn_tau, psi_1 from psi and psi_2 from psi_1; in a steady turn at w
// rad/s psi_2 lags psi_1 by w x turn_tau, a step of the heading (a detour) shows at most 1/e of itself and
// its wander less; turn_dead is the dead zone the wander on a straight stays within; with turn_route = 1 psi
// is instead the heading of the route's tangent at the tracker's progress (set_route(), in the camera's
// frame, so a new yaw estimate is no turn), which the robot's corrections, a stuck leg's veer or a pile do
// not move: a straight route reads 0), the start signal (max(0, |wrap(psi - psi_r)| - start_dead) [rad] while
// the time since reset is below start_time, then 0: the gap between the tracker's heading psi and the route
// tangent's psi_r (set_route, in psi's frame), which pure pursuit opens when the robot is off the line, by
// about atan(offset / lookahead); 0 before the first set_route). M hands the legs back
// to the law (its recovery, its slower tracking in turns) by signal: mix = 0 is the field alone; M = 1 is the
// law exactly.
// w_law = 1 with everything else 0 is the law, bit for bit; all zero commands every leg to stop.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#ifndef ECHINUS_POLICY_HPP
#define ECHINUS_POLICY_HPP

#include <math.h>

#include "echinus/gait.hpp"

namespace echinus {
namespace policy {

const int kBasis = 16;
const int kMaxSignals = 6;
const int kMaxLegs = 64;  // length-estimate slots (nozaki32, fibonacci(n <= 64))

enum Signal : unsigned char {
  sig_one = 0,
  sig_uphill = 1,
  sig_lateral = 2,
  sig_stall = 3,
  sig_kick = 4,
  sig_turn = 5,
  sig_start = 6
};

template <class T>
struct Params {
  gait::Params<T> law;                // the law underneath (its speed v is the policy's too)
  T w_law;                            // weight of the law's own command (+-1)
  T gain;                             // length feedback [per stroke]
  T leg_min, stroke;                  // [m] the length estimate's range
  int n_signals;                      // <= kMaxSignals
  unsigned char signals[kMaxSignals];  // Signal per field row
  T a[kMaxSignals * kBasis];          // target field, row g = signal signals[g]
  T b[kMaxSignals * kBasis];          // speed-bias field
  T mix[kMaxSignals];                 // the law's share M by signal row (0: the field alone)
  T kick_hold;                        // [s] the kick signal's fall after a kick (0: none)
  T turn_tau;                         // [s] the turn signal's low-pass of the heading (> 0 where it is used)
  T turn_dead;                        // [rad] the turn signal's dead zone (>= 0)
  unsigned char turn_route;           // the turn signal reads 0: the tracker's heading, 1: the route's (set_route)
  T start_time;                       // [s] the start signal's window from reset (> 0 where it is used)
  T start_dead;                       // [rad] the start signal's dead zone on the heading's gap to the route (>= 0)
};

template <class T>
struct State {
  gait::State<T> law;
  T length[kMaxLegs];  // [m] leg length estimate
  T slope[2];          // diagnostic: the last ground estimate (uphill along, across the heading) [sin]
  T since_kick;        // [s] since the law's last kick ended; < 0 before any
  T psi_f[2];          // [rad] the turn signal's heading low-passed once and twice, in [-pi, pi]
  bool have_psi;       // psi_f holds headings (false until the first step)
  T psi_route;         // [rad] the route tangent's heading at the tracker's progress (set_route)
  bool have_route;     // psi_route is set (false: the route turn signal reads 0)
  T psi_route_h;       // [rad] the same route heading in the frame of step()'s psi (the start signal's gap)
  T time;              // [s] since reset (the start signal's window)
};

template <class T>
inline void reset_state(State<T>& st, const Params<T>& p) {
  gait::reset_state(st.law);
  for (int a = 0; a < kMaxLegs; ++a) st.length[a] = p.leg_min;
  st.slope[0] = st.slope[1] = T(0);
  st.since_kick = T(-1);
  st.psi_f[0] = st.psi_f[1] = T(0);
  st.have_psi = false;
  st.psi_route = T(0);
  st.have_route = false;
  st.psi_route_h = T(0);
  st.time = T(0);
}

// The route's heading at the tracker's reference point for the turn signal with turn_route = 1 (the caller's
// loop: loop::PolicyDrive, echinus.control.controller, in the camera's frame) and, in the frame of the
// heading handed to step() (the camera's + the yaw alignment), for the start signal's gap; before the first
// call both signals read 0.
template <class T>
inline void set_route(State<T>& st, T psi_route, T psi_route_h) {
  st.psi_route = psi_route;
  st.psi_route_h = psi_route_h;
  st.have_route = true;
}
template <class T>
inline void set_route(State<T>& st, T psi_route) {
  set_route(st, psi_route, psi_route);
}

// x wrapped into [-pi, pi] (fmod is exact, the same in C's libm and Python's math.fmod).
template <class T>
inline T wrap_pi(T x) {
  const T pi = T(3.141592653589793), two = T(6.283185307179586);
  x = T(fmod(x, two));
  if (x > pi) x = x - two;
  else if (x < -pi) x = x + two;
  return x;
}

// The turn signal: psi_1 follows psi and psi_2 follows psi_1 by dt / turn_tau of the gap (at most all of
// it); then |wrap(psi_1 - psi_2)| less the dead zone (>= 0).
template <class T>
inline T turn_signal(State<T>& st, const Params<T>& p, T psi, T dt) {
  if (!st.have_psi) {
    st.psi_f[0] = st.psi_f[1] = wrap_pi(psi);
    st.have_psi = true;
  }
  T k = p.turn_tau > T(0) ? dt / p.turn_tau : T(1);
  k = k > T(1) ? T(1) : k;
  st.psi_f[0] = wrap_pi(st.psi_f[0] + k * wrap_pi(psi - st.psi_f[0]));
  st.psi_f[1] = wrap_pi(st.psi_f[1] + k * wrap_pi(st.psi_f[0] - st.psi_f[1]));
  const T d = wrap_pi(st.psi_f[0] - st.psi_f[1]);
  const T e = d < T(0) ? -d : d;
  return e > p.turn_dead ? e - p.turn_dead : T(0);
}

// The 16 basis polynomials (spherical harmonics l <= 3, unnormalised), the order of benchmarks/climb_limit.py.
template <class T>
inline void basis(const T r[3], T phi[kBasis]) {
  const T x = r[0], y = r[1], z = r[2];
  phi[0] = T(1);
  phi[1] = x;
  phi[2] = y;
  phi[3] = z;
  phi[4] = x * y;
  phi[5] = x * z;
  phi[6] = y * z;
  phi[7] = x * x - y * y;
  phi[8] = T(3) * z * z - T(1);
  phi[9] = x * (x * x - T(3) * y * y);
  phi[10] = y * (T(3) * x * x - y * y);
  phi[11] = z * (x * x - y * y);
  phi[12] = x * y * z;
  phi[13] = x * (T(5) * z * z - T(1));
  phi[14] = y * (T(5) * z * z - T(1));
  phi[15] = z * (T(5) * z * z - T(3));
}

// The heading the law steered to at this call (after its step): psi + the traverse's offset (gait.hpp step
// 0, when on) + drift correction + running kick. With the traverse on, the law's ground estimate is handed
// the policy's own length estimate here (the legs run the policy's commands, not the law's), for its next
// call: one control period old when the law uses it.
template <class T>
inline T steered(State<T>& st, const Params<T>& p, T psi, int n) {
  if (p.law.law != gait::Law::omni) return psi;
  if (p.law.traverse_grade > T(0)) {
    for (int a = 0; a < n && a < gait::kMaxLegs; ++a) st.law.ext[a] = st.length[a] - p.law.leg_min;
    psi = psi + st.law.trav;
  }
  const T c0 = T(cos(psi)), s0 = T(sin(psi));
  const T lat = -s0 * st.law.drift[0] + c0 * st.law.drift[1];
  T corr = -p.law.drift_gain * lat;
  corr = corr < -p.law.steer_max ? -p.law.steer_max : (corr > p.law.steer_max ? p.law.steer_max : corr);
  T h = psi + corr;
  if (st.law.kick_time > T(0)) h = h + T(st.law.sign) * (st.law.escape ? p.law.escape_angle : p.law.kick_angle);
  return h;
}

// One control call: attitude q (w, x, y, z), heading psi [rad], time step dt [s] -> v_out[n] [m/s];
// n <= kMaxLegs (the caller checks).
template <class T>
inline void step(State<T>& st, const Params<T>& p, const T* dirs, int n, const T q[4], T psi, T dt, T* v_out) {
  gait::step(st.law, p.law, dirs, n, q, psi, dt, v_out);
  const T h = steered(st, p, psi, n);
  const T c = T(cos(h)), s = T(sin(h));
  T m[9];
  gait::quat_matrix(q, m);
  // ground estimate: the plane through the three lowest estimated feet (gait.hpp lowest_plane)
  T up = T(0), side = T(0), nv[3];
  if (gait::lowest_plane<T, false>(m, dirs, n, st.length, T(0), nv)) {
    const T nx = nv[0], ny = nv[1], nz = nv[2];
    const T nn = T(sqrt(nx * nx + ny * ny + nz * nz));
    if (nn > T(1e-12)) {
      up = -(c * nx + s * ny) / nn;     // the ground rises along the heading: normal tilts backwards
      side = -(-s * nx + c * ny) / nn;  // ... to the left
    }
  }
  st.slope[0] = up;
  st.slope[1] = side;
  const T stall = st.law.still_time < p.law.stall_time ? st.law.still_time / p.law.stall_time : T(1);
  T kick = T(0);
  if (st.law.kick_time > T(0)) {
    kick = T(1);
    st.since_kick = T(0);
  } else if (st.since_kick >= T(0)) {
    st.since_kick = st.since_kick + dt;
    if (st.since_kick < p.kick_hold) kick = T(1) - st.since_kick / p.kick_hold;
  }
  T turn = T(0), start = T(0);
  st.time = st.time + dt;
  for (int g = 0; g < p.n_signals; ++g) {
    if (p.signals[g] == sig_turn && !(p.turn_route && !st.have_route))
      turn = turn_signal(st, p, p.turn_route ? st.psi_route : psi, dt);
    if (p.signals[g] == sig_start && st.have_route && st.time < p.start_time) {
      const T d = wrap_pi(psi - st.psi_route_h);
      const T e = d < T(0) ? -d : d;
      start = e > p.start_dead ? e - p.start_dead : T(0);
    }
  }
  T sig[kMaxSignals];
  T M = T(0);
  for (int g = 0; g < p.n_signals; ++g) {
    const unsigned char k = p.signals[g];
    T x = T(1);  // sig_one
    if (k == sig_uphill) x = up;
    else if (k == sig_lateral) x = side;
    else if (k == sig_stall) x = stall;
    else if (k == sig_kick) x = kick;
    else if (k == sig_turn) x = turn;
    else if (k == sig_start) x = start;
    sig[g] = x;
    M = M + sig[g] * p.mix[g];
  }
  // Rows that add exactly +-0 are skipped (the same bits, fewer multiply-adds: the AVR's cost): a signal of 0
  // (sig x a finite row sum = +-0) or an all-zero row (+-0 x phi sums to +0, times a finite signal). A and B
  // start at +0 and a sum is -0 only if both terms are, so adding +-0 leaves them as they were. (Finite rows:
  // the fields are finite and below ~1e37 in size, so 16 terms of |phi| <= 4 cannot overflow, also in float.)
  bool use_a[kMaxSignals], use_b[kMaxSignals];
  int last = -1;
  for (int g = 0; g < p.n_signals; ++g) {
    bool za = true, zb = true;
    for (int k = 0; k < kBasis; ++k) {
      za = za && p.a[kBasis * g + k] == T(0);
      zb = zb && p.b[kBasis * g + k] == T(0);
    }
    const bool quiet = sig[g] == T(0), finite = sig[g] - sig[g] == T(0);
    use_a[g] = !(quiet || (za && finite));
    use_b[g] = !(quiet || (zb && finite));
    if (use_a[g] || use_b[g]) last = g;
  }
  M = M < T(0) ? T(0) : (M > T(1) ? T(1) : M);
  const T v = p.law.speed, hi = p.leg_min + p.stroke;
  for (int a = 0; a < n; ++a) {
    const T* d = dirs + 3 * a;
    T r[3], phi[kBasis];
    gait::forward_direction_m(m, c, s, d, r);
    basis(r, phi);
    T A = T(0), B = T(0);
    for (int g = 0; g <= last; ++g) {
      const T* ag = p.a + kBasis * g;
      const T* bg = p.b + kBasis * g;
      if (use_a[g] && use_b[g]) {
        T fa = T(0), fb = T(0);
        for (int k = 0; k < kBasis; ++k) {
          fa = fa + ag[k] * phi[k];
          fb = fb + bg[k] * phi[k];
        }
        A = A + sig[g] * fa;
        B = B + sig[g] * fb;
      } else if (use_a[g]) {
        T fa = T(0);
        for (int k = 0; k < kBasis; ++k) fa = fa + ag[k] * phi[k];
        A = A + sig[g] * fa;
      } else if (use_b[g]) {
        T fb = T(0);
        for (int k = 0; k < kBasis; ++k) fb = fb + bg[k] * phi[k];
        B = B + sig[g] * fb;
      }
    }
    T target = T(0.5) + A;
    target = target < T(0) ? T(0) : (target > T(1) ? T(1) : target);
    const T ell = (st.length[a] - p.leg_min) / p.stroke;
    const T law = v_out[a] / v;
    T u = p.w_law * law + p.gain * (target - ell) + B;
    u = u < T(-1) ? T(-1) : (u > T(1) ? T(1) : u);
    if (M > T(0)) u = (T(1) - M) * u + M * law;  // the law's share (its command is within +-1 already)
    v_out[a] = v * u;
    const T L = st.length[a] + v_out[a] * dt;
    st.length[a] = L < p.leg_min ? p.leg_min : (L > hi ? hi : L);
  }
}

}  // namespace policy
}  // namespace echinus

#endif  // ECHINUS_POLICY_HPP

// Python twin: echinus.control.gait (the NumPy reference, bit-equal, with the same names).
// echinus/gait.hpp -- the gait law of the radial-skeleton robot (paper Sec. 3.2, Eq. 17-19) and its
// omnidirectional remedy (rolling-odometry drift steering + a stall watchdog whose heading kick picks
// its side from the drift; docs/gait.md).
//
// Freestanding: no STL, no heap, no exceptions, C++11 (builds with avr-g++ 5.4 -std=gnu++11 for the
// atmega2560 and with any C++17 compiler); the only library calls are sqrt-free sin/cos from <math.h>.
// Templated on the scalar T: float on the MCU, double in the simulator. The NumPy reference
// src/echinus/control/gait.py is the specification; the tests compare both exactly.
//
// Conventions
//   q = (w, x, y, z)    unit quaternion, body -> world, world z up
//   psi [rad]           heading: commanded horizontal travel direction, from world x towards y
//   d_n                 body-frame unit direction of leg n (n = 0..N-1, N <= 255)
//   v [m/s]             leg speed; the law commands +v (extend) or -v (retract), legs saturate at stops
//
// Eq. (17), forward-direction frame (x along the heading, z up):
//   r_n = (i, j, k) = H(psi)^T R(q) d_n,   i = c*wx + s*wy,  j = -s*wx + c*wy,  k = wz,
//   with (wx, wy, wz) = R(q) d_n, c = cos(psi), s = sin(psi).
// Eq. (19), the four regions (alpha < beta in (0, pi/2)):
//   region 1  k < 0, i^2 + j^2 <  cos^2(alpha), i >  -cos(beta)  -> -v   steep landing legs shrink
//   region 2  k < 0, i^2 + j^2 <  cos^2(alpha), i <= -cos(beta)  -> +v   steep rear legs push
//   region 3  otherwise, i <= 0                                  -> -v   rear legs shrink
//   region 4  otherwise, i >  0                                  -> +v   front legs extend
//   (the paper leaves i = 0 and k = 0 open: i = 0 goes to region 3, k = 0 to regions 3/4)
// Omni remedy (Law::omni), in this order on every call (c0, s0 = cos, sin of the commanded psi, after step 0;
// distances in centre heights h: a body rolling on flat ground by the angle a about a horizontal axis
// moves its centre by h * a, perpendicular to the axis):
//   0. traverse (traverse_grade > 0, n <= kMaxLegs; off by default): psi = psi + trav, trav turned off the
//      fall line where the ground estimate (the plane of the three lowest estimated feet, low-passed) says
//      psi + trav climbs steeper than traverse_grade, back towards 0 where it does not (traverse()).
//   1. rolling odometry: dq = q (x) conj(q_prev) (w and the world x, y of the vector part);
//      t = dq_w < 0 ? -2 : 2; ax = t dq_x, ay = t dq_y (rotation angles about world x, y);
//      lat = (-s0 drift[0] + c0 drift[1]) + -(c0 ax + s0 ay); drift = (-s0 lat, c0 lat);
//      moved += (ay, -ax); progress += -s0 ax + c0 ay; q_prev = q.
//      (q_prev = 0 after reset: the first call adds nothing; progress = 1 after reset.)
//   2. steering: corr = clamp(-drift_gain * lat, -steer_max, steer_max); h = psi + corr;
//      if kick_time > 0: h = h + sign * kick_angle. Eq. 19 is evaluated at heading h.
//   3. watchdog: pattern = the extend bits of legs 0-31 (diagnostic only); if |moved| >
//      still_distance: moved = 0, still_time = 0, else still_time += dt; kick_time = max(kick_time
//      - dt, 0). When still_time >= stall_time and kick_time <= 0 (stall()): sign = progress <
//      still_distance ? -sign (the last kick did not get the robot rolling: try the other side) :
//      lat > 0 ? -1 : lat < 0 ? +1 : -sign; kick_time = kick_length(); progress = 0; still_time = 0.
//   5. escape (escape_kicks > 0; kick_length): at a stall, fails = progress >= escape_gain ? 0 :
//      fails + 1 (the robot got less than escape_gain further along the heading since the last stall),
//      and escape = fails >= escape_kicks: the kick is then an escape, escape_duration long at
//      sign * escape_angle (in step 2 in place of kick_angle), its first escape_retract seconds with
//      every leg retracting (the row e of Eq. 17 set to 0 makes i = 0 for every leg: no extend test
//      passes). A camera kick (engine.hpp GaitDrive::kick) goes through kick_length too.
//   Law::paper never touches the state (Eq. 19 exactly at psi).
// API (namespace echinus::gait)
//   enum class Law : unsigned char { paper = 0, omni = 1 };
//   template <class T> struct Params { T alpha, beta, speed, stall_time, kick_duration, kick_angle; Law law;
//                                      T drift_gain, steer_max, still_distance; unsigned char dead_stalls,
//                                      escape_kicks; T escape_gain, escape_angle, escape_duration,
//                                      escape_retract, traverse_grade, traverse_rate, traverse_switch,
//                                      traverse_filter, leg_min, leg_max; };
//       angles [rad], speed [m/s], times [s], drift_gain [rad per centre height], still_distance
//       [centre heights]; make_params<T>(alpha, beta, speed) fills the rest from echinus/defaults.hpp
//       (generated from src/echinus/data/defaults.toml), default_params<T>(speed) all of them. (An aggregate
//       initialiser that stops after `law` leaves the three new fields 0: params_valid() is false.)
//   template <class T> struct State { unsigned long pattern; T still_time, kick_time; signed char sign;
//                                     T q_prev[4], drift[2], moved[2], progress; ... dead-leg watch ...;
//                                     unsigned char fails; bool escape; };
//       reset_state(State<T>&) -> everything 0 but sign = +1, progress = 1 (the Python GaitState.zeros()).
//   template <class T> void forward_direction(const T q[4], T psi, const T d[3], T r[3]);     // Eq. 17
//   template <class T> int  region(const T r[3], T cos_alpha, T cos_beta);                  // 1..4
//   template <class T> T    region_speed(const T r[3], T cos_alpha, T cos_beta, T speed);   // Eq. 19
//   inline unsigned long    pattern_hash(const T* v, int n)   // FNV-1a 32-bit of (v[n] > 0)
//   template <class T> void step(State<T>& st, const Params<T>& p, const T* dirs /*n x 3*/, int n,
//                                const T q[4], T psi, T dt, T* v_out /*n*/);  // full law, one call
//   template <class T> bool params_valid(const Params<T>& p);   // 0 < alpha < beta < pi/2, etc.
// Cost: one 3x3 matrix from q, then per leg 9 mul for R d, 4 for the heading, 2 compares; omni adds
// ~40 flops and one more cos/sin pair per call. State: 49 bytes in float on the atmega2560 (before the
// dead-leg watch and the escape).
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

#ifndef ECHINUS_GAIT_HPP
#define ECHINUS_GAIT_HPP

#include <math.h>

#include "echinus/defaults.hpp"

#if defined(__GNUC__)
#define ECHINUS_GAIT_COLD __attribute__((noinline, cold))
#else
#define ECHINUS_GAIT_COLD
#endif

namespace echinus {
namespace gait {

enum class Law : unsigned char { paper = 0, omni = 1 };

template <class T>
struct Params {
  T alpha;          // [rad] critical angle alpha (Fig. 5-d)
  T beta;           // [rad] critical angle beta (Fig. 5-e)
  T speed;          // [m/s] commanded leg speed v
  T stall_time;     // [s] omni: unchanged command pattern this long = stall
  T kick_duration;  // [s] omni: length of a heading kick
  T kick_angle;     // [rad] omni: heading offset during a kick
  Law law;
  T drift_gain;     // [rad / centre height] omni: heading correction per unit of estimated drift, >= 0
  T steer_max;      // [rad] omni: limit of that correction, in [0, pi/2)
  T still_distance;  // [centre heights] omni: rolled less than this = still; a kick that rolled the
                     // robot less than this along the heading did not work, > 0
  unsigned char dead_stalls;  // omni: a leg that pushed through this many stalls and no roll is dead
                              // (the push is re-planned onto a healthy leg); 0 = no detection
  unsigned char escape_kicks;  // omni: after this many kicks in a row that each left the robot less
                               // than escape_gain further along the heading, a stall starts an escape
                               // instead of a kick; 0 = no escape (the law before it)
  T escape_gain;      // [centre heights] rolled this far along the heading between two stalls = not stuck
  T escape_angle;     // [rad] heading offset of an escape, in (0, pi]
  T escape_duration;  // [s] length of an escape, > 0
  T escape_retract;   // [s] its first part, in [0, escape_duration]: every leg retracts (the body settles)
  T traverse_grade;   // [rad] omni: steepest grade the law climbs along its heading; steeper = turn off the
                      // fall line (step 0, a traverse); 0 = off (the law without it, bit for bit), in [0, pi/4)
  T traverse_rate;    // [rad/s] how fast the traverse turns the heading, > 0
  T traverse_switch;  // [rad] a traverse this far off the commanded heading switches sides, in (0, pi)
  T traverse_filter;  // [s] time constant of the ground estimate's low-pass, > 0
  T leg_min, leg_max;  // [m] the robot's foot distance at the stroke ends (the traverse's length estimate)
};

// Legs watched by the dead-leg detection (legs beyond it are never flagged).
const int kMaxLegs = 16;  // a 16-bit mask on the AVR

// alpha, beta, speed and law as given, the omni parameters from echinus/defaults.hpp (generated from
// src/echinus/data/defaults.toml, as GaitParams() is: stall 3 s, kick 2 s at 45 deg, drift gain 1,
// steering limit 20 deg, still distance 0.2 centre heights).
template <class T>
inline Params<T> make_params(T alpha, T beta, T speed, Law law = static_cast<Law>(defaults::gait_law)) {
  Params<T> p;
  p.alpha = alpha;
  p.beta = beta;
  p.speed = speed;
  p.stall_time = T(defaults::gait_stall_time);
  p.kick_duration = T(defaults::gait_kick_duration);
  p.kick_angle = T(defaults::gait_kick_angle);
  p.law = law;
  p.drift_gain = T(defaults::gait_drift_gain);
  p.steer_max = T(defaults::gait_steer_max);
  p.still_distance = T(defaults::gait_still_distance);
  p.dead_stalls = static_cast<unsigned char>(defaults::gait_dead_stalls);
  p.escape_kicks = static_cast<unsigned char>(defaults::gait_escape_kicks);
  p.escape_gain = T(defaults::gait_escape_gain);
  p.escape_angle = T(defaults::gait_escape_angle);
  p.escape_duration = T(defaults::gait_escape_duration);
  p.escape_retract = T(defaults::gait_escape_retract);
  p.traverse_grade = T(defaults::gait_traverse_grade);
  p.traverse_rate = T(defaults::gait_traverse_rate);
  p.traverse_switch = T(defaults::gait_traverse_switch);
  p.traverse_filter = T(defaults::gait_traverse_filter);
  p.leg_min = T(defaults::robot_leg_length_min);
  p.leg_max = T(defaults::robot_leg_length_max);
  return p;
}

// Every parameter from echinus/defaults.hpp (alpha 15 deg, beta 75 deg, omni), at leg speed v [m/s].
template <class T>
inline Params<T> default_params(T speed) {
  return make_params<T>(T(defaults::gait_alpha), T(defaults::gait_beta), speed);
}

template <class T>
inline bool params_valid(const Params<T>& p) {
  const T half_pi = T(1.57079632679489661923);
  return p.alpha > T(0) && p.alpha < p.beta && p.beta < half_pi && p.speed > T(0) &&
         p.stall_time > T(0) && p.kick_duration > T(0) && p.kick_angle > T(0) && p.drift_gain >= T(0) &&
         p.steer_max >= T(0) && p.steer_max < half_pi && p.still_distance > T(0) &&
         (p.escape_kicks == 0 || (p.escape_gain > T(0) && p.escape_angle > T(0) &&
                                  p.escape_angle <= half_pi + half_pi && p.escape_duration > T(0) &&
                                  p.escape_retract >= T(0) && p.escape_retract <= p.escape_duration)) &&
         (p.traverse_grade == T(0) || (p.traverse_grade > T(0) && p.traverse_grade < half_pi / T(2) &&
                                       p.traverse_rate > T(0) && p.traverse_switch > T(0) &&
                                       p.traverse_switch < half_pi + half_pi && p.traverse_filter > T(0) &&
                                       p.leg_min > T(0) && p.leg_max > p.leg_min));
}

template <class T>
struct State {
  unsigned long pattern;  // extend bits of legs 0-31 at the last call (bit a = leg a; diagnostic)
  T still_time;           // [s] time since the robot last rolled still_distance
  T kick_time;            // [s] time left in the running kick
  signed char sign;       // side of the last kick; +1 before any
  T q_prev[4];            // attitude of the previous call (zeros after reset)
  T drift[2];             // sideways displacement from the heading line, world-horizontal vector [h]
  T moved[2];             // rolling displacement since still_time was last reset, world [h]
  T progress;             // rolled distance along the heading since the last kick [h]; 1 before any
  unsigned char blame[kMaxLegs];  // stalls leg n pushed through since it last pushed in a roll
  unsigned int push;              // bit n: leg n was in the push role (region 2) at the last call
  T turn[2];                      // re-planned frame: its x axis (world-horizontal) times rho
  T turn_rho2;                    // rho^2 (rho = horizontal length of the pivot leg, <= 1)
  T turn_time;                    // [s] time left in the re-planned frame
  T next_turn[3];                 // the frame a stall now would start (x' times rho, rho^2) ...
  bool turn_ok;                   // ... if only dead legs were pushing at the last call
  unsigned char fails;            // kicks in a row after which the robot rolled < escape_gain
  bool escape;                    // the running kick is an escape
  T ground[3];                    // traverse: low-passed ground normal, world frame (not normalised)
  T ext[kMaxLegs];                // [m] traverse: leg n's length estimate above leg_min (its commands integrated)
  T trav;                         // [rad] traverse: the heading's offset from the commanded psi
  signed char tside;              // traverse: its side, +1 left of the fall line, -1 right
};

// A stall seen by any watchdog (the law's or the camera's, GaitDrive::kick): every leg that was
// pushing at the last call is suspect; if only legs held dead were pushing, the re-planned frame
// starts for kick_duration (step 4).
template <class T>
inline void on_stall(State<T>& st, T kick_duration) {
  unsigned int b = st.push;
  for (int a = 0; b; ++a, b >>= 1)
    if ((b & 1u) && st.blame[a] < 255) ++st.blame[a];
  if (st.turn_ok) {
    st.turn[0] = st.next_turn[0];
    st.turn[1] = st.next_turn[1];
    st.turn_rho2 = st.next_turn[2];
    st.turn_time = kick_duration;
  }
}

// Whether the detection holds leg a for dead.
template <class T>
inline bool leg_dead(const State<T>& st, const Params<T>& p, int a) {
  return p.dead_stalls > 0 && a < kMaxLegs && st.blame[a] >= p.dead_stalls;
}

template <class T>
inline void reset_state(State<T>& st) {
  st.pattern = 0ul;
  st.still_time = T(0);
  st.kick_time = T(0);
  st.sign = 1;
  for (int a = 0; a < 4; ++a) st.q_prev[a] = T(0);
  for (int a = 0; a < 2; ++a) st.drift[a] = st.moved[a] = T(0);
  st.progress = T(1);  // "rolled enough" before any kick: the first kick's side comes from the drift
  for (int a = 0; a < kMaxLegs; ++a) st.blame[a] = 0;
  st.push = 0u;
  st.turn[0] = st.turn[1] = st.turn_rho2 = st.turn_time = T(0);
  st.next_turn[0] = st.next_turn[1] = st.next_turn[2] = T(0);
  st.turn_ok = false;
  st.fails = 0;
  st.escape = false;
  st.ground[0] = st.ground[1] = st.ground[2] = T(0);
  for (int a = 0; a < kMaxLegs; ++a) st.ext[a] = T(0);
  st.trav = T(0);
  st.tside = 1;
}

// The length of the kick a stall starts now (the law's watchdog or the camera's, GaitDrive::kick), called
// before progress restarts: with the escape on (escape_kicks > 0) a stall after which the robot rolled
// less than escape_gain along the heading since the previous one is one more failure, and the
// escape_kicks-th failure in a row (and every one after it) starts an escape (step 5).
template <class T>
inline T kick_length(State<T>& st, const Params<T>& p, T kick_duration) {
  if (p.escape_kicks == 0) return kick_duration;
  st.fails = st.progress >= p.escape_gain ? 0 : (st.fails < 255 ? st.fails + 1 : 255);
  st.escape = st.fails >= p.escape_kicks;
  return st.escape ? p.escape_duration : kick_duration;
}

// Rotation matrix of q = (w, x, y, z), body -> world, row-major.
template <class T>
inline void quat_matrix(const T q[4], T m[9]) {
  // 2 a as a + a: exact (and equal) in floating point, and one add instead of a multiply in fixed point
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  T a = y * y + z * z;
  m[0] = T(1) - (a + a);
  a = x * y - w * z;
  m[1] = a + a;
  a = x * z + w * y;
  m[2] = a + a;
  a = x * y + w * z;
  m[3] = a + a;
  a = x * x + z * z;
  m[4] = T(1) - (a + a);
  a = y * z - w * x;
  m[5] = a + a;
  a = x * z - w * y;
  m[6] = a + a;
  a = y * z + w * x;
  m[7] = a + a;
  a = x * x + y * y;
  m[8] = T(1) - (a + a);
}

// Eq. (17) with a precomputed matrix and heading cos/sin.
template <class T>
inline void forward_direction_m(const T m[9], T c, T s, const T d[3], T r[3]) {
  const T wx = m[0] * d[0] + m[1] * d[1] + m[2] * d[2];
  const T wy = m[3] * d[0] + m[4] * d[1] + m[5] * d[2];
  const T wz = m[6] * d[0] + m[7] * d[1] + m[8] * d[2];
  r[0] = c * wx + s * wy;
  r[1] = -s * wx + c * wy;
  r[2] = wz;
}

// Eq. (17): leg direction d (body frame) -> r = (i, j, k) in the forward-direction frame.
template <class T>
inline void forward_direction(const T q[4], T psi, const T d[3], T r[3]) {
  T m[9];
  quat_matrix(q, m);
  forward_direction_m(m, T(cos(psi)), T(sin(psi)), d, r);
}

// Eq. (19): region 1..4 of a direction r (see the header comment).
template <class T>
inline int region(const T r[3], T cos_alpha, T cos_beta) {
  const T i = r[0], j = r[1], k = r[2];
  if (k < T(0) && i * i + j * j < cos_alpha * cos_alpha) return i <= -cos_beta ? 2 : 1;
  return i > T(0) ? 4 : 3;
}

// Eq. (19): the commanded speed, +speed in regions 2 and 4, -speed in regions 1 and 3.
template <class T>
inline T region_speed(const T r[3], T cos_alpha, T cos_beta, T speed) {
  const int g = region(r, cos_alpha, cos_beta);
  return (g == 2 || g == 4) ? speed : -speed;
}

// 32-bit FNV-1a over the extend bits (v[n] > 0) of n commands.
template <class T>
inline unsigned long pattern_hash(const T* v, int n) {
  unsigned long h = 2166136261ul;
  for (int a = 0; a < n; ++a) {
    h ^= (v[a] > T(0)) ? 1ul : 0ul;
    // h * 16777619 (= 2^24 + 403) mod 2^32 in shifts and adds: no 32-bit multiply call on the AVR
    h = (h + (h << 1) + (h << 4) + (h << 7) + (h << 8) + (h << 24)) & 0xFFFFFFFFul;
  }
  return h;
}

// The plane through the three lowest estimated feet f_a = L_a R(q) d_a, L_a = base + len[a] (len[a] alone
// without kBase: chosen at compile time, no branch per leg), strictly lower winning, lowest index first: its
// upward normal, unnormalised (n_z >= 0), in nv; false with fewer than three legs. The traverse below and
// policy.hpp's slope signals both use it.
template <class T, bool kBase>
inline bool lowest_plane(const T m[9], const T* dirs, int n, const T* len, T base, T nv[3]) {
  int lo[3] = {-1, -1, -1};
  T zl[3] = {T(0), T(0), T(0)};
  for (int a = 0; a < n; ++a) {
    const T* d = dirs + 3 * a;
    const T z = (kBase ? base + len[a] : len[a]) * (m[6] * d[0] + m[7] * d[1] + m[8] * d[2]);
    if (lo[0] < 0 || z < zl[0]) {
      lo[2] = lo[1]; zl[2] = zl[1]; lo[1] = lo[0]; zl[1] = zl[0]; lo[0] = a; zl[0] = z;
    } else if (lo[1] < 0 || z < zl[1]) {
      lo[2] = lo[1]; zl[2] = zl[1]; lo[1] = a; zl[1] = z;
    } else if (lo[2] < 0 || z < zl[2]) {
      lo[2] = a; zl[2] = z;
    }
  }
  if (lo[2] < 0) return false;
  T f[3][3];
  for (int e = 0; e < 3; ++e) {
    const T* d = dirs + 3 * lo[e];
    const T L = kBase ? base + len[lo[e]] : len[lo[e]];
    f[e][0] = L * (m[0] * d[0] + m[1] * d[1] + m[2] * d[2]);
    f[e][1] = L * (m[3] * d[0] + m[4] * d[1] + m[5] * d[2]);
    f[e][2] = zl[e];
  }
  const T u0 = f[1][0] - f[0][0], u1 = f[1][1] - f[0][1], u2 = f[1][2] - f[0][2];
  const T w0 = f[2][0] - f[0][0], w1 = f[2][1] - f[0][1], w2 = f[2][2] - f[0][2];
  nv[0] = u1 * w2 - u2 * w1;
  nv[1] = u2 * w0 - u0 * w2;
  nv[2] = u0 * w1 - u1 * w0;
  if (nv[2] < T(0)) {
    nv[0] = -nv[0]; nv[1] = -nv[1]; nv[2] = -nv[2];
  }
  return true;
}

// Step 0, the traverse (traverse_grade > 0, n <= kMaxLegs): the heading the law steers from, psi + trav.
// The ground: the plane through the three lowest estimated feet f_n = (leg_min + ext_n) R(q) d_n (ext_n: the
// law's own commands integrated, clipped to the stroke, as policy.hpp's estimate; the prototype cannot sense
// leg length), normal n = (f1 - f0) x (f2 - f0) with n_z > 0, low-passed as g += k (n - g), k = min(dt / traverse_filter, 1). At the heading h = psi + trav
// (c, s = cos, sin h) the ground rises along h by tan(grade) = -(c g_x + s g_y) / g_z: steeper than
// traverse_grade, trav turns by traverse_rate dt towards the traverse's side tside (+1 left, -1 right; a new
// traverse, trav = 0, takes the nearer side: right when uphill is to the left of h, s g_x - c g_y > 0);
// not steeper, trav returns by as much towards 0 (the route on flatter ground). tside trav > traverse_switch:
// tside = -tside (switchback: the tracker's heading has swung that far back towards the route, so the robot
// is well off it; the heading then turns through the fall line, uphill, not downhill, to the other side).
// Only sin, cos and the four operations: the Q3.12 AVR law builds. Out of line and cold like stall(): off
// (the default, and always on the robot: the GAIT frame does not carry it) it must not cost the AVR's
// register allocation of step() anything.
template <class T>
ECHINUS_GAIT_COLD T traverse(State<T>& st, const Params<T>& p, const T* dirs, int n, const T q[4], T psi, T dt) {
  T m[9];
  quat_matrix(q, m);
  T nv[3];
  if (lowest_plane<T, true>(m, dirs, n, st.ext, p.leg_min, nv)) {
    T k = dt / p.traverse_filter;
    k = k > T(1) ? T(1) : k;
    for (int e = 0; e < 3; ++e) st.ground[e] = st.ground[e] + k * (nv[e] - st.ground[e]);
  }
  const T gx = st.ground[0], gy = st.ground[1], gz = st.ground[2];
  const T h = psi + st.trav;
  const T c = T(cos(h)), s = T(sin(h));
  const T lim = T(sin(p.traverse_grade)) / T(cos(p.traverse_grade)) * gz;
  const T turn = p.traverse_rate * dt;
  if (-(c * gx + s * gy) > lim) {
    if (st.trav == T(0)) st.tside = s * gx - c * gy > T(0) ? -1 : 1;  // a new traverse: the nearer side
    st.trav = st.tside > 0 ? st.trav + turn : st.trav - turn;
  } else if (st.trav > T(0)) {
    st.trav = st.trav - turn > T(0) ? st.trav - turn : T(0);
  } else if (st.trav < T(0)) {
    st.trav = st.trav + turn < T(0) ? st.trav + turn : T(0);
  }
  if (st.tside > 0 ? st.trav > p.traverse_switch : st.trav < -p.traverse_switch) st.tside = -st.tside;
  return psi + st.trav;
}

// The traverse's length estimate: this call's commands integrated, clipped to the stroke (cold, as traverse).
template <class T>
ECHINUS_GAIT_COLD void traverse_lengths(State<T>& st, const Params<T>& p, int n, const T* v_out, T dt) {
  const T top = p.leg_max - p.leg_min;
  for (int a = 0; a < n; ++a) {
    const T e = st.ext[a] + v_out[a] * dt;
    st.ext[a] = e < T(0) ? T(0) : (e > top ? top : e);
  }
}

// The law's own watchdog saw a stall (step 3): the kick's side (the other side if the last kick did not
// get the robot rolling along the heading, else towards the heading line, else alternate), its length
// (or an escape, kick_length), and what any stall does (on_stall). Out of line and cold: it runs once a
// stall, and inlined into step() it costs the AVR ~190 cycles on every update (register allocation).
template <class T>
ECHINUS_GAIT_COLD void stall(State<T>& st, const Params<T>& p, T lat, bool watch) {
  signed char side = lat > T(0) ? -1 : (lat < T(0) ? 1 : static_cast<signed char>(-st.sign));
  if (st.progress < p.still_distance) side = static_cast<signed char>(-st.sign);  // the last kick did not work
  st.sign = side;
  st.kick_time = kick_length(st, p, p.kick_duration);
  st.progress = T(0);
  st.still_time = T(0);
  if (watch) on_stall(st, p.kick_duration);
}

// The full law for one control period: dirs is n x 3 (row-major body-frame unit vectors),
// q = (w, x, y, z), psi [rad], dt [s] since the previous call; writes n speeds [m/s] to v_out.
template <class T>
inline void step(State<T>& st, const Params<T>& p, const T* dirs, int n, const T q[4], T psi, T dt,
                 T* v_out) {
  const bool omni = p.law == Law::omni;
  T h = psi;
  T lat = T(0);
  if (omni) {
    // 0. the traverse: the law steers from psi + trav from here on (odometry, drift, kicks)
    if (p.traverse_grade > T(0) && n <= kMaxLegs) psi = traverse(st, p, dirs, n, q, psi, dt);
    // 1. rolling odometry (every sum in the order of src/echinus/control/gait.py: bit-identical in double)
    const T c0 = T(cos(psi)), s0 = T(sin(psi));
    const T* o = st.q_prev;
    const T dw = q[0] * o[0] + q[1] * o[1] + q[2] * o[2] + q[3] * o[3];
    const T dx = -q[0] * o[1] + q[1] * o[0] - q[2] * o[3] + q[3] * o[2];
    const T dy = -q[0] * o[2] + q[1] * o[3] + q[2] * o[0] - q[3] * o[1];
    const T ax = dw < T(0) ? -(dx + dx) : dx + dx;  // 2 sgn(dw) dx: rotation about world x [rad]
    const T ay = dw < T(0) ? -(dy + dy) : dy + dy;  // ... about world y
    lat = (-s0 * st.drift[0] + c0 * st.drift[1]) + -(c0 * ax + s0 * ay);
    st.drift[0] = -s0 * lat;
    st.drift[1] = c0 * lat;
    st.moved[0] = st.moved[0] + ay;
    st.moved[1] = st.moved[1] - ax;
    st.progress = st.progress + (-s0 * ax + c0 * ay);
    for (int a = 0; a < 4; ++a) st.q_prev[a] = q[a];
    // 2. steering towards the heading line, plus the kick while one runs
    T corr = -p.drift_gain * lat;
    corr = corr < -p.steer_max ? -p.steer_max : (corr > p.steer_max ? p.steer_max : corr);
    h = psi + corr;
    if (st.kick_time > T(0)) h = h + T(st.sign) * (st.escape ? p.escape_angle : p.kick_angle);
  }
  T m[9];
  quat_matrix(q, m);
  const T c = T(cos(h)), s = T(sin(h));
  const T sa = T(sin(p.alpha)), cb = T(cos(p.beta));
  const bool watch = omni && p.dead_stalls > 0;
  const bool turning = watch && st.turn_time > T(0);
  // Eq. 19 needs only i and k of Eq. 17: for a unit r, i^2 + j^2 < cos^2(alpha) is k < -sin(alpha)
  // (i^2 + j^2 = 1 - k^2). So one row of H(h)^T R(q) (e) and the last row of R(q): 6 multiplies a leg.
  // While a re-plan runs (step 4) the row is that of its frame, x' times rho, and the rear test
  // i <= -cos(beta) becomes i' <= 0 and i'^2 >= cos^2(beta) rho^2 (no division, no sqrt).
  // 5. the first escape_retract seconds of an escape retract every leg: with the row e = 0 every leg has
  // i = 0, which fails both extend tests (i <= -cos(beta) < 0 and i > 0; i'^2 >= cb2 > 0 while turning).
  const bool retract = st.escape && st.kick_time > p.escape_duration - p.escape_retract;
  const T fx = retract ? T(0) : (turning ? st.turn[0] : c), fy = retract ? T(0) : (turning ? st.turn[1] : s);
  const T e0 = fx * m[0] + fy * m[3], e1 = fx * m[1] + fy * m[4], e2 = fx * m[2] + fy * m[5];
  const T cb2 = turning ? cb * cb * st.turn_rho2 : T(0);
  unsigned int push = 0u, bit = 1u;  // push bit a: leg a in the push role (steep and extending)
  int pivot = -1;                       // the most rear healthy steep leg (heading frame only)
  bool dead_push = false, live_push = false;
  T pi = T(0);
  if (!watch) {
    for (int a = 0; a < n; ++a) {
      const T* d = dirs + 3 * a;
      const T i = e0 * d[0] + e1 * d[1] + e2 * d[2];
      const T k = m[6] * d[0] + m[7] * d[1] + m[8] * d[2];
      v_out[a] = (k < -sa ? i <= -cb : i > T(0)) ? p.speed : -p.speed;  // regions 2 and 4 extend
    }
  } else {
    for (int a = 0; a < n; ++a, bit <<= 1) {
      const T* d = dirs + 3 * a;
      const T i = e0 * d[0] + e1 * d[1] + e2 * d[2];
      const T k = m[6] * d[0] + m[7] * d[1] + m[8] * d[2];
      const bool steep = k < -sa;
      const bool extend = steep ? (turning ? i <= T(0) && i * i >= cb2 : i <= -cb) : i > T(0);
      v_out[a] = extend ? p.speed : -p.speed;
      if (a >= kMaxLegs) continue;
      const bool dead = st.blame[a] >= p.dead_stalls;
      if (steep && extend) {
        push |= bit;
        if (dead) dead_push = true;
        else live_push = true;
      }
      if (!dead && steep && (pivot < 0 || i < pi)) {
        pivot = a;
        pi = i;
      }
    }
  }
  // 5. escape: for its first escape_retract seconds every leg retracts (and none pushes)

  if (watch) {
    // 4. re-plan, armed here (not while one runs) and started by a stall (on_stall): only dead legs
    // push, so Eq. 19 is evaluated in the frame whose rear is the pivot leg: x' = -(pi, pj) / rho in
    // the heading frame, kept as a world-horizontal vector times rho.
    st.turn_ok = !turning && dead_push && !live_push && pivot >= 0;
    if (st.turn_ok) {
      const T* d = dirs + 3 * pivot;
      const T pj = (-s * m[0] + c * m[3]) * d[0] + (-s * m[1] + c * m[4]) * d[1] + (-s * m[2] + c * m[5]) * d[2];
      st.next_turn[0] = c * -pi + -s * -pj;
      st.next_turn[1] = s * -pi + c * -pj;
      st.next_turn[2] = pi * pi + pj * pj;
    }
  }
  if (!omni) return;
  if (p.traverse_grade > T(0) && n <= kMaxLegs) traverse_lengths(st, p, n, v_out, dt);
  // 3. stall watchdog on the rolling odometry
  // the extend bits of legs 0-31 (bit a = leg a extends), a diagnostic: the FNV-1a hash of them that this
  // was before cost the AVR ~1 000 cycles an update (the 32-bit multiply by shifts and adds, 12 times)
  unsigned long bits = 0ul, b = 1ul;
  for (int a = 0; a < n && a < 32; ++a, b <<= 1)
    if (v_out[a] > T(0)) bits |= b;
  st.pattern = bits;
  const T d = p.still_distance;
  if (st.moved[0] * st.moved[0] + st.moved[1] * st.moved[1] > d * d) {
    st.moved[0] = st.moved[1] = T(0);
    st.still_time = T(0);
    if (watch) {  // a roll: every leg that was pushing works (a leg held dead stays so); re-plan done
      unsigned int b = push;
      for (int a = 0; b; ++a, b >>= 1)
        if ((b & 1u) && st.blame[a] < p.dead_stalls) st.blame[a] = 0;
      st.turn_time = T(0);
    }
  } else {
    st.still_time = st.still_time + dt;
  }
  st.kick_time = st.kick_time - dt > T(0) ? st.kick_time - dt : T(0);
  st.turn_time = st.turn_time - dt > T(0) ? st.turn_time - dt : T(0);
  st.push = push;
  if (st.still_time >= p.stall_time && st.kick_time <= T(0)) stall(st, p, lat, watch);
}

}  // namespace gait
}  // namespace echinus

#endif  // ECHINUS_GAIT_HPP

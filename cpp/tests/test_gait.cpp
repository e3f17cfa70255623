// Unit tests of echinus/gait.hpp (Eq. 17-19, the omni drift steering and watchdog); the NumPy reference
// src/echinus/control/gait.py is the specification (gait_golden.hpp is generated from it).
#include "echinus/gait.hpp"
#include "gait_golden.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace eg = echinus::gait;

namespace {

const double kPi = 3.14159265358979323846;
double deg(double d) { return d * kPi / 180.0; }

// The golden tables (kDirs, kQ, kPsi, kR, kSign, kHash, kOmni*: see the header) are generated from the
// NumPy reference law by tools/gen_defaults.py; tests/test_defaults.py checks they are up to date.
using namespace golden;

}  // namespace

// Eq. (17): identity attitude, heading 0 -> r = d; heading 90 deg -> i = d_y, j = -d_x.
TEST(GaitFrame, IdentityAndHeading) {
  const double q[4] = {1, 0, 0, 0};
  const double d[3] = {0.6, -0.8, 0.0};
  double r[3];
  eg::forward_direction(q, 0.0, d, r);
  EXPECT_DOUBLE_EQ(r[0], 0.6);
  EXPECT_DOUBLE_EQ(r[1], -0.8);
  EXPECT_DOUBLE_EQ(r[2], 0.0);
  eg::forward_direction(q, kPi / 2, d, r);
  EXPECT_NEAR(r[0], -0.8, 1e-15);  // 1e-15: cos(pi/2) = 6e-17 in double
  EXPECT_NEAR(r[1], -0.6, 1e-15);
  EXPECT_NEAR(r[2], 0.0, 1e-15);
}

// Eq. (17): body rolled +90 deg about world x (q = (cos45, sin45, 0, 0)): body y -> world z.
TEST(GaitFrame, RollNinety) {
  const double c = std::sqrt(0.5);
  const double q[4] = {c, c, 0, 0};
  const double d[3] = {0, 1, 0};
  double r[3];
  eg::forward_direction(q, 0.0, d, r);
  EXPECT_NEAR(r[0], 0.0, 1e-15);
  EXPECT_NEAR(r[1], 0.0, 1e-15);
  EXPECT_NEAR(r[2], 1.0, 1e-15);
}

// Eq. (19) regions on hand-picked directions (alpha 20, beta 75 deg: cos^2 alpha = 0.883,
// -cos beta = -0.2588).
TEST(GaitRegions, HandPicked) {
  const double ca = std::cos(deg(kPaperAlphaDeg)), cb = std::cos(deg(kPaperBetaDeg));
  struct Case { double r[3]; int region; };
  const double s = std::sqrt(0.5);
  const Case cases[] = {
      {{0.0, 0.0, -1.0}, 1},        // straight down: steep, i = 0 > -cos beta -> shrink
      {{-0.5, 0.0, -0.866}, 2},     // steep rear (60 deg below horizontal, i = -0.5) -> push
      {{-0.2, 0.0, -0.980}, 1},     // steep but i = -0.2 > -0.2588 -> shrink
      {{0.95, 0.0, -0.312}, 4},     // shallow front (18 deg below) -> extend
      {{-0.95, 0.0, -0.312}, 3},    // shallow rear -> shrink
      {{s, 0.0, s}, 4},             // upper front -> extend
      {{-s, 0.0, s}, 3},            // upper rear -> shrink
      {{0.0, 0.0, 1.0}, 3},         // straight up: i = 0 -> region 3 (shrink)
      {{0.0, 1.0, 0.0}, 3},         // horizontal sideways, k = 0, i = 0
      {{0.3, 0.0, -0.1}, 4},        // normalised: 18.4 deg below horizontal < alpha -> shallow front
  };
  for (const Case& c : cases) {
    double n = std::sqrt(c.r[0] * c.r[0] + c.r[1] * c.r[1] + c.r[2] * c.r[2]);
    double r[3] = {c.r[0] / n, c.r[1] / n, c.r[2] / n};
    EXPECT_EQ(eg::region(r, ca, cb), c.region) << r[0] << " " << r[1] << " " << r[2];
    const double v = eg::region_speed(r, ca, cb, 0.056);
    EXPECT_EQ(v, (c.region == 2 || c.region == 4) ? 0.056 : -0.056);
  }
}

// The boundaries: i = -cos(beta) is region 2 (<=); i^2 + j^2 = cos^2(alpha) exactly is not steep.
TEST(GaitRegions, Boundaries) {
  const double ca = 0.8, cb = 0.25;  // chosen so that the boundary values are exact in binary
  const double on_beta[3] = {-0.25, 0.0, -0.5};
  EXPECT_EQ(eg::region(on_beta, ca, cb), 2);
  const double on_alpha[3] = {0.8, 0.0, -0.6};  // i^2 + j^2 == ca^2 (same product): not steep
  EXPECT_EQ(eg::region(on_alpha, ca, cb), 4);
}

// Golden values from the NumPy reference: Eq. 17 to 4 ulp, Eq. 19 signs and the hash exactly.
TEST(GaitGolden, MatchesNumpyReference) {
  const double ca = std::cos(deg(kPaperAlphaDeg)), cb = std::cos(deg(kPaperBetaDeg));
  for (int b = 0; b < 2; ++b) {
    double v[12];
    for (int n = 0; n < 12; ++n) {
      double r[3];
      eg::forward_direction(kQ[b], kPsi[b], kDirs[n], r);
      for (int a = 0; a < 3; ++a) EXPECT_DOUBLE_EQ(r[a], kR[b][n][a]) << b << " " << n << " " << a;
      v[n] = eg::region_speed(r, ca, cb, 0.056);
      EXPECT_EQ(v[n] > 0 ? 1 : -1, kSign[b][n]) << b << " " << n;
    }
    EXPECT_EQ(eg::pattern_hash(v, 12), kHash[b]);
  }
}

// step() with law = paper equals the per-leg functions, never touches the state timers.
TEST(GaitStep, PaperLawIsEq19) {
  eg::Params<double> p = eg::make_params(deg(kPaperAlphaDeg), deg(kPaperBetaDeg), 0.056, eg::Law::paper);
  ASSERT_TRUE(eg::params_valid(p));
  eg::State<double> st;
  eg::reset_state(st);
  for (int b = 0; b < 2; ++b) {
    double v[12];
    for (int rep = 0; rep < 500; ++rep) eg::step(st, p, &kDirs[0][0], 12, kQ[b], kPsi[b], 0.02, v);
    for (int n = 0; n < 12; ++n) EXPECT_EQ(v[n] > 0 ? 1 : -1, kSign[b][n]);
    EXPECT_EQ(st.kick_time, 0.0);
    EXPECT_EQ(st.sign, 1);
  }
}

// The watchdog: a frozen attitude is a stall; after stall_time a kick of kick_duration runs at
// psi - kick_angle (no drift: the side alternates from +1), then, as the robot made no progress, the
// next kick at psi + kick_angle, and so on.
TEST(GaitStep, WatchdogKicksAlternate) {
  eg::Params<double> p = eg::make_params(deg(20), deg(75), 0.056);
  p.stall_time = 1.0;
  p.kick_duration = 0.5;
  p.kick_angle = deg(90);
  eg::State<double> st;
  eg::reset_state(st);
  const double q[4] = {1, 0, 0, 0};
  double v[12], ref_minus[12], ref_plus[12], ref0[12];
  eg::Params<double> pp = p;
  pp.law = eg::Law::paper;
  eg::State<double> dummy;
  eg::reset_state(dummy);
  eg::step(dummy, pp, &kDirs[0][0], 12, q, 0.0, 0.0, ref0);
  eg::step(dummy, pp, &kDirs[0][0], 12, q, -deg(90), 0.0, ref_minus);
  eg::step(dummy, pp, &kDirs[0][0], 12, q, deg(90), 0.0, ref_plus);
  const double dt = 0.125;  // exact in binary: the timers hit their thresholds exactly
  int first_kick = -1;
  for (int t = 0; t < 64; ++t) {
    eg::step(st, p, &kDirs[0][0], 12, q, 0.0, dt, v);
    if (first_kick < 0 && st.kick_time > 0) first_kick = t;
  }
  // nothing moves: calls 0..7 accumulate 8 * 0.125 = 1.0 s -> the kick fires on call 7.
  EXPECT_EQ(first_kick, 7);
  // Re-run and check the heading used on each call.
  eg::reset_state(st);
  int kicks = 0;
  double prev_kick = 0;
  for (int t = 0; t < 40; ++t) {
    const bool kicking = st.kick_time > 0;
    const int sign = st.sign;
    eg::step(st, p, &kDirs[0][0], 12, q, 0.0, dt, v);
    const double* ref = !kicking ? ref0 : (sign < 0 ? ref_minus : ref_plus);
    for (int n = 0; n < 12; ++n) EXPECT_EQ(v[n], ref[n]) << "call " << t << " leg " << n;
    if (st.kick_time > 0 && prev_kick <= 0) {
      ++kicks;
      EXPECT_EQ(st.sign, (kicks % 2 == 1) ? -1 : 1);
    }
    prev_kick = st.kick_time;
  }
  EXPECT_GE(kicks, 2);
}

// A rolling body is not still: 0.02 rad per call about world y (a roll along +x, the heading) moves
// the odometry by still_distance = 0.2 every 10 calls, so the 3 s stall timer never fires, however
// the command pattern flickers (alternating headings 0 and 0.1 rad here).
TEST(GaitStep, NoKickWhileRolling) {
  eg::Params<double> p = eg::make_params(deg(20), deg(75), 0.056);
  eg::State<double> st;
  eg::reset_state(st);
  double v[12];
  for (int t = 0; t < 1000; ++t) {
    const double q[4] = {std::cos(0.01 * t), 0.0, std::sin(0.01 * t), 0.0};
    eg::step(st, p, &kDirs[0][0], 12, q, (t % 2) ? 0.0 : 0.1, 0.02, v);
    EXPECT_EQ(st.kick_time, 0.0);
    EXPECT_LT(st.still_time, 0.25);
  }
  EXPECT_GT(st.progress, 19.0);  // 999 x 0.02 rad rolled along the heading (cos 0.1 ~ 1)
  // and a frozen one is: with the same pattern flicker, a kick fires after 3 s
  const double q[4] = {1, 0, 0, 0};
  eg::reset_state(st);
  int t = 0;
  for (; t < 1000 && st.kick_time <= 0; ++t) eg::step(st, p, &kDirs[0][0], 12, q, (t % 2) ? 0.0 : 0.1, 0.02, v);
  EXPECT_NEAR(t * 0.02, 3.0, 0.021);
}

// float (the MCU) agrees with double on the golden cases (none is within 1e-4 of a boundary).
TEST(GaitStep, FloatMatchesDouble) {
  eg::Params<float> p =
      eg::make_params<float>(float(deg(kPaperAlphaDeg)), float(deg(kPaperBetaDeg)), 0.056f, eg::Law::paper);
  eg::State<float> st;
  eg::reset_state(st);
  float dirs[12][3];
  for (int n = 0; n < 12; ++n)
    for (int a = 0; a < 3; ++a) dirs[n][a] = float(kDirs[n][a]);
  for (int b = 0; b < 2; ++b) {
    float q[4] = {float(kQ[b][0]), float(kQ[b][1]), float(kQ[b][2]), float(kQ[b][3])};
    float v[12];
    eg::step(st, p, &dirs[0][0], 12, q, float(kPsi[b]), 0.02f, v);
    for (int n = 0; n < 12; ++n) EXPECT_EQ(v[n] > 0 ? 1 : -1, kSign[b][n]) << b << " " << n;
    EXPECT_EQ(eg::pattern_hash(v, 12), kHash[b]);
  }
}

// The rolling odometry on hand-computed rotations: a roll by theta about the heading axis (world x at
// psi = 0) is a sideways move of -2 sin(theta / 2) ~ -theta centre heights; a roll about the left axis
// (forward) adds nothing sideways; a heading reversal keeps the world vector and flips the sideways sign.
TEST(GaitStep, RollingOdometryByHand) {
  eg::Params<double> p = eg::make_params(deg(15), deg(75), 0.056);
  eg::State<double> st;
  eg::reset_state(st);
  EXPECT_EQ(st.progress, 1.0);
  double v[12];
  const double id[4] = {1, 0, 0, 0};
  eg::step(st, p, &kDirs[0][0], 12, id, 0.0, 0.02, v);  // q_prev = 0 before: nothing moves
  EXPECT_EQ(st.drift[0], 0.0);
  EXPECT_EQ(st.drift[1], 0.0);
  EXPECT_EQ(st.moved[0], 0.0);
  EXPECT_EQ(st.moved[1], 0.0);
  EXPECT_EQ(st.progress, 1.0);
  for (int a = 0; a < 4; ++a) EXPECT_EQ(st.q_prev[a], id[a]);
  const double qx[4] = {std::cos(0.05), std::sin(0.05), 0, 0};  // 0.1 rad about world x
  eg::step(st, p, &kDirs[0][0], 12, qx, 0.0, 0.02, v);
  const double lat = -2.0 * std::sin(0.05);  // exact: dq_x = sin(0.05), c0 = 1, s0 = 0
  EXPECT_EQ(st.drift[1], lat);
  EXPECT_EQ(st.drift[0], 0.0);
  EXPECT_EQ(st.moved[1], lat);  // world move (a_y, -a_x) = (0, -0.09998): below still_distance 0.2
  EXPECT_EQ(st.moved[0], 0.0);
  EXPECT_EQ(st.still_time, 0.04);  // 0.02 + 0.02: not moved far enough to count as moving
  EXPECT_EQ(st.progress, 1.0);     // nothing along the heading
  // the law now steers by -drift_gain * lat = +0.09998 rad (< steer_max = 0.349): Eq. 19 at psi + that
  eg::State<double> st2 = st;
  eg::step(st, p, &kDirs[0][0], 12, qx, 0.0, 0.02, v);  // no rotation: odometry unchanged
  EXPECT_EQ(st.drift[1], lat);
  eg::Params<double> pp = p;
  pp.law = eg::Law::paper;
  double ref[12];
  eg::step(st2, pp, &kDirs[0][0], 12, qx, 0.0 + -1.0 * lat, 0.02, ref);
  for (int n = 0; n < 12; ++n) EXPECT_EQ(v[n], ref[n]) << n;
  // reversing the heading (psi = pi) keeps the world vector: now left of the (reversed) line
  eg::step(st, p, &kDirs[0][0], 12, qx, kPi, 0.02, v);
  EXPECT_NEAR(st.drift[1], lat, 1e-15);
  EXPECT_NEAR(st.drift[0], 0.0, 1e-15);
  // a roll about world x with the heading along world y is a forward roll (backwards here: the centre
  // moves to -y): no sideways drift, progress -0.09998
  eg::reset_state(st);
  eg::step(st, p, &kDirs[0][0], 12, id, kPi / 2, 0.02, v);
  eg::step(st, p, &kDirs[0][0], 12, qx, kPi / 2, 0.02, v);
  EXPECT_NEAR(st.drift[0], 0.0, 1e-16);
  EXPECT_NEAR(st.drift[1], 0.0, 1e-16);
  EXPECT_NEAR(st.progress, 1.0 + lat, 1e-15);
  // a larger roll (0.3 rad > still_distance) counts as moving: the still timer restarts
  eg::reset_state(st);
  const double q3[4] = {std::cos(0.15), std::sin(0.15), 0, 0};
  eg::step(st, p, &kDirs[0][0], 12, id, 0.0, 0.02, v);
  eg::step(st, p, &kDirs[0][0], 12, q3, 0.0, 0.02, v);
  EXPECT_EQ(st.still_time, 0.0);
  EXPECT_EQ(st.moved[0], 0.0);
  EXPECT_EQ(st.moved[1], 0.0);
  // the paper law never touches the state
  eg::reset_state(st);
  eg::step(st, pp, &kDirs[0][0], 12, qx, 0.0, 0.02, v);
  EXPECT_EQ(st.q_prev[0], 0.0);
  EXPECT_EQ(st.drift[1], 0.0);
  EXPECT_EQ(st.still_time, 0.0);
}

// The omni law bit for bit against the NumPy reference (golden sequence above).
TEST(GaitStep, OmniMatchesNumpyReference) {
  // the generated defaults (= GaitParams(), which the golden sequence was computed with)
  namespace ed = echinus::defaults;
  eg::Params<double> p = eg::make_params(ed::gait_alpha, ed::gait_beta, ed::robot_leg_speed);
  eg::State<double> st;
  eg::reset_state(st);
  double v[12];
  for (int k = 0; k < kOmniCalls; ++k) {
    const int j = k < 9 ? k : 9;
    double q[4] = {1.0, 0.03 * j, 0.01 * j, 0.005 * j};
    const double nq = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int a = 0; a < 4; ++a) q[a] = q[a] / nq;
    eg::step(st, p, &kDirs[0][0], 12, q, kOmniPsi, kOmniDt, v);
    unsigned bits = 0;
    for (int n = 0; n < 12; ++n) bits |= (v[n] > 0 ? 1u : 0u) << n;
    EXPECT_EQ(bits, kOmniBits[k]) << "call " << k;
    EXPECT_EQ(st.sign, kOmniSign[k]) << "call " << k;
    EXPECT_EQ(st.kick_time, kOmniKick[k]) << "call " << k;
    EXPECT_EQ(st.still_time, kOmniStill[k]) << "call " << k;
    if (k < 10) {
      const double got[5] = {st.drift[0], st.drift[1], st.moved[0], st.moved[1], st.progress};
      for (int a = 0; a < 5; ++a) EXPECT_EQ(got[a], kOmniOdo[k][a]) << "call " << k << " value " << a;
    }
  }
  const double got[5] = {st.drift[0], st.drift[1], st.moved[0], st.moved[1], st.progress};
  for (int a = 0; a < 5; ++a) EXPECT_EQ(got[a], kOmniFinal[a]) << "value " << a;
}

// The MCU's float law takes the same decisions on the golden sequence.
TEST(GaitStep, OmniFloatMatchesDouble) {
  namespace ed = echinus::defaults;
  eg::Params<float> p = eg::make_params<float>(float(ed::gait_alpha), float(ed::gait_beta), 0.056f);
  eg::State<float> st;
  eg::reset_state(st);
  float dirs[12][3];
  for (int n = 0; n < 12; ++n)
    for (int a = 0; a < 3; ++a) dirs[n][a] = float(kDirs[n][a]);
  float v[12];
  for (int k = 0; k < kOmniCalls; ++k) {
    const int j = k < 9 ? k : 9;
    float q[4] = {1.0f, 0.03f * j, 0.01f * j, 0.005f * j};
    const float nq = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int a = 0; a < 4; ++a) q[a] = q[a] / nq;
    eg::step(st, p, &dirs[0][0], 12, q, float(kOmniPsi), float(kOmniDt), v);
    unsigned bits = 0;
    for (int n = 0; n < 12; ++n) bits |= (v[n] > 0 ? 1u : 0u) << n;
    EXPECT_EQ(bits, kOmniBits[k]) << "call " << k;
    EXPECT_EQ(st.sign, kOmniSign[k]) << "call " << k;
    EXPECT_EQ(st.kick_time, float(kOmniKick[k])) << "call " << k;
  }
  EXPECT_NEAR(st.drift[1], kOmniFinal[1], 1e-5);
}

TEST(GaitParams, Validity) {
  EXPECT_TRUE(eg::params_valid(eg::make_params(deg(20), deg(75), 0.056)));
  EXPECT_FALSE(eg::params_valid(eg::make_params(deg(75), deg(20), 0.056)));   // alpha >= beta
  EXPECT_FALSE(eg::params_valid(eg::make_params(deg(20), deg(90), 0.056)));   // beta = 90
  EXPECT_FALSE(eg::params_valid(eg::make_params(0.0, deg(75), 0.056)));       // alpha = 0
  EXPECT_FALSE(eg::params_valid(eg::make_params(deg(20), deg(75), 0.0)));     // no speed
  eg::Params<double> p = eg::make_params(deg(20), deg(75), 0.056);
  EXPECT_EQ(p.drift_gain, 1.0);
  EXPECT_EQ(p.steer_max, 20.0 * (kPi / 180.0));
  EXPECT_EQ(p.still_distance, 0.2);
  p.drift_gain = 0.0;  // no steering: allowed
  p.steer_max = 0.0;
  EXPECT_TRUE(eg::params_valid(p));
  p.drift_gain = -0.1;
  EXPECT_FALSE(eg::params_valid(p));
  p.drift_gain = 1.0;
  p.steer_max = kPi / 2;
  EXPECT_FALSE(eg::params_valid(p));
  p.steer_max = 0.3;
  p.still_distance = 0.0;
  EXPECT_FALSE(eg::params_valid(p));
  // Params filled only up to `law` (the 7-value initialiser of older callers) leave the new fields 0:
  // not valid, so a caller that forgot them finds out.
  eg::Params<double> old = {};
  old.alpha = deg(20);
  old.beta = deg(75);
  old.speed = 0.056;
  old.stall_time = 3;
  old.kick_duration = 2;
  old.kick_angle = deg(45);
  old.law = eg::Law::omni;
  EXPECT_FALSE(eg::params_valid(old));
}

// The generated defaults (echinus/defaults.hpp, from defaults.toml) fill make_params and default_params.
TEST(GaitParams, DefaultsFromTheGeneratedHeader) {
  namespace ed = echinus::defaults;
  const eg::Params<double> p = eg::default_params(ed::robot_leg_speed);
  EXPECT_TRUE(eg::params_valid(p));
  EXPECT_EQ(p.alpha, ed::gait_alpha);
  EXPECT_EQ(p.beta, ed::gait_beta);
  EXPECT_EQ(p.alpha, 15.0 * (kPi / 180.0));  // = Python's math.radians(15)
  EXPECT_EQ(p.law, eg::Law::omni);
  EXPECT_EQ(p.stall_time, ed::gait_stall_time);
  EXPECT_EQ(p.kick_duration, ed::gait_kick_duration);
  EXPECT_EQ(p.kick_angle, 45.0 * (kPi / 180.0));
  EXPECT_EQ(p.still_distance, ed::gait_still_distance);
  EXPECT_EQ(ed::robot_legs, 12);
  EXPECT_LT(ed::gait_alpha, ed::gait_beta);
}

// Dead-leg detection: held still, every stall blames the legs that were pushing (steep and extending);
// dead_stalls of them make a leg dead; a roll clears the pushers' blame; off (0) touches nothing.
TEST(GaitStep, DeadLegBlameAndReplan) {
  eg::Params<double> p = eg::make_params(deg(15), deg(75), 0.056);
  p.stall_time = 1.0;
  p.kick_duration = 0.5;
  p.dead_stalls = 2;
  const double q[4] = {0.9, 0.3, -0.2, 0.25};
  const double s = std::sqrt(0.81 + 0.09 + 0.04 + 0.0625);
  const double qn[4] = {q[0] / s, q[1] / s, q[2] / s, q[3] / s};
  eg::State<double> st;
  eg::reset_state(st);
  double v[12];
  int stalls = 0;
  unsigned pushed = 0;
  for (int t = 0; t < 200 && stalls < 4; ++t) {
    const double before = st.kick_time + st.turn_time;
    eg::step(st, p, &kDirs[0][0], 12, qn, 0.0, 0.125, v);
    pushed |= st.push;
    if ((st.kick_time > 0.0 || st.turn_time > 0.0) && before <= 0.0) ++stalls;
  }
  EXPECT_GE(stalls, 2);
  int dead = 0, blamed = 0;
  for (int a = 0; a < 12; ++a) {
    if (st.blame[a] > 0) {
      ++blamed;
      EXPECT_TRUE((pushed >> a) & 1u) << a;  // only legs that pushed are ever blamed
    }
    dead += eg::leg_dead(st, p, a);
  }
  EXPECT_GT(blamed, 0);
  EXPECT_GT(dead, 0);
  // a roll (0.3 rad about world y in one call) clears the blame of every pushing leg not yet dead
  eg::State<double> r = st;
  for (int a = 0; a < 12; ++a) r.blame[a] = r.blame[a] >= 2 ? r.blame[a] : 1;
  const double c = std::cos(0.15), sn = std::sin(0.15);
  const double rolled[4] = {c * qn[0] - sn * qn[2], c * qn[1] + sn * qn[3], c * qn[2] + sn * qn[0],
                            c * qn[3] - sn * qn[1]};
  eg::step(r, p, &kDirs[0][0], 12, rolled, 0.0, 0.125, v);
  for (int a = 0; a < 12; ++a)
    if ((r.push >> a) & 1u) {
      EXPECT_TRUE(r.blame[a] == 0 || r.blame[a] >= 2) << a;
    }
  // detection off: the state's detection fields never change, the commands are those of the law
  eg::Params<double> off = p;
  off.dead_stalls = 0;
  eg::State<double> a0, b0;
  eg::reset_state(a0);
  eg::reset_state(b0);
  double va[12], vb[12];
  for (int t = 0; t < 100; ++t) {
    eg::step(a0, off, &kDirs[0][0], 12, qn, 0.0, 0.125, va);
    eg::step(b0, p, &kDirs[0][0], 12, qn, 0.0, 0.125, vb);
    if (t < 7) {  // before any stall: the same commands
      for (int n = 0; n < 12; ++n) EXPECT_EQ(va[n], vb[n]);
    }
  }
  for (int a = 0; a < eg::kMaxLegs; ++a) EXPECT_EQ(a0.blame[a], 0);
  EXPECT_EQ(a0.push, 0u);
  EXPECT_EQ(a0.turn_time, 0.0);
}

// The traverse (step 0, docs/gait.md "Traverse"): three feet on a plane rising along +x by 10 deg (leg_min 1,
// no extension, so the feet are the directions), one leg up. Held there, the heading settles where the grade
// along it is traverse_grade (cos theta = tan(3 deg) / tan(10 deg) off the fall line), on the nearer side,
// within one turn step; off (traverse_grade = 0), step() leaves the traverse's state untouched.
TEST(GaitTraverse, SettlesAtTheGradeAndOffDoesNothing) {
  const double a = deg(10.0), z = -0.8;
  const double dirs[12] = {0.3, 0.0, z + 0.3 * std::tan(a), -0.15, 0.26, z - 0.15 * std::tan(a),
                           -0.15, -0.26, z - 0.15 * std::tan(a), 0.0, 0.0, 1.0};
  const double q[4] = {1, 0, 0, 0};
  eg::Params<double> p = eg::default_params<double>(0.056);
  p.traverse_grade = deg(3.0);
  p.traverse_rate = deg(20.0);
  p.traverse_filter = 1.0;
  p.leg_min = 1.0;
  p.leg_max = 1.2;
  ASSERT_TRUE(eg::params_valid(p));
  eg::State<double> st;
  eg::reset_state(st);
  double h = 0.0;
  for (int k = 0; k < 3000; ++k) h = eg::traverse(st, p, dirs, 4, q, 0.1, 0.01);
  const double theta = std::acos(std::tan(deg(3.0)) / std::tan(a));
  EXPECT_NEAR(h, theta, deg(20.0) * 0.01 + 1e-9);  // left: psi = 0.1 leans left of the fall line
  EXPECT_EQ(st.tside, 1);
  const double grade = std::atan(-(std::cos(h) * st.ground[0] + std::sin(h) * st.ground[1]) / st.ground[2]);
  EXPECT_NEAR(grade, deg(3.0), deg(0.1));
  // off: the law runs as before and the traverse's state stays at its reset values
  eg::Params<double> off = p;
  off.traverse_grade = 0.0;
  off.traverse_filter = 0.0;  // not read when off: still valid
  EXPECT_TRUE(eg::params_valid(off));
  eg::State<double> s0, s1;
  eg::reset_state(s0);
  eg::reset_state(s1);
  double v0[4], v1[4];
  eg::Params<double> plain = eg::default_params<double>(0.056);
  for (int k = 0; k < 200; ++k) {
    eg::step(s0, off, dirs, 4, q, 0.1, 0.01, v0);
    eg::step(s1, plain, dirs, 4, q, 0.1, 0.01, v1);
    for (int n = 0; n < 4; ++n) EXPECT_EQ(v0[n], v1[n]);
  }
  EXPECT_EQ(s0.trav, 0.0);
  EXPECT_EQ(s0.ground[2], 0.0);
  // bad values are refused
  eg::Params<double> bad = p;
  bad.traverse_grade = deg(45.0);
  EXPECT_FALSE(eg::params_valid(bad));
  bad = p;
  bad.traverse_switch = kPi;
  EXPECT_FALSE(eg::params_valid(bad));
}

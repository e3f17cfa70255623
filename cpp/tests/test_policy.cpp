// Unit tests of echinus/policy.hpp (the learned policy on top of the law; docs/learning.md). The Python
// reference src/echinus/control/policy.py is compared bit for bit in tests/test_policy.py.
#include "echinus/policy.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace ep = echinus::policy;
namespace eg = echinus::gait;

namespace {

std::vector<double> fib_dirs(int n) {  // Fibonacci sphere, unit vectors
  std::vector<double> d(3 * n);
  const double ga = 3.14159265358979323846 * (3.0 - std::sqrt(5.0));
  for (int a = 0; a < n; ++a) {
    const double z = 1.0 - 2.0 * (a + 0.5) / n, r = std::sqrt(1.0 - z * z);
    d[3 * a] = r * std::cos(ga * a);
    d[3 * a + 1] = r * std::sin(ga * a);
    d[3 * a + 2] = z;
  }
  return d;
}

ep::Params<double> params(double w_law, double gain, double scale, unsigned seed) {
  ep::Params<double> p;
  p.law = eg::default_params<double>(0.056);
  p.w_law = w_law;
  p.gain = gain;
  p.leg_min = 0.206;
  p.stroke = 0.2;
  p.kick_hold = 0.0;
  p.turn_tau = 0.0;
  p.turn_dead = 0.0;
  p.turn_route = 0;
  p.n_signals = 3;
  p.signals[0] = ep::sig_one;
  p.signals[1] = ep::sig_uphill;
  p.signals[2] = ep::sig_stall;
  std::mt19937 g(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  for (int i = 0; i < ep::kMaxSignals * ep::kBasis; ++i) {
    p.a[i] = scale * nd(g);
    p.b[i] = scale * nd(g);
  }
  for (int i = 0; i < ep::kMaxSignals; ++i) p.mix[i] = 0.0;
  return p;
}

// A random walk of attitudes with a still spell (the law's watchdog kicks), with headings.
void walk(unsigned seed, int k, std::vector<double>& q, std::vector<double>& h) {
  std::mt19937 g(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  double c[4] = {nd(g), nd(g), nd(g), nd(g)}, psi = 0.3;
  q.resize(4 * k);
  h.resize(k);
  for (int i = 0; i < k; ++i) {
    const double s = (i > 100 && i < 500) ? 0.0 : 0.02;
    double n = 0.0;
    for (double& x : c) { x += s * nd(g); n += x * x; }
    for (int j = 0; j < 4; ++j) q[4 * i + j] = c[j] / std::sqrt(n);
    psi += 0.01 * nd(g);
    h[i] = psi;
  }
}

}  // namespace

// w_law = 1, gain = 0, fields 0: the law's commands exactly.
TEST(Policy, LawImitatingIsTheLaw) {
  const int n = 12;
  const std::vector<double> d = fib_dirs(n);
  ep::Params<double> p = params(1.0, 0.0, 0.0, 1);
  ep::State<double> st;
  ep::reset_state(st, p);
  eg::State<double> gs;
  eg::reset_state(gs);
  std::vector<double> q, h;
  walk(2, 800, q, h);
  double u[n], v[n];
  for (int k = 0; k < 800; ++k) {
    ep::step(st, p, d.data(), n, &q[4 * k], h[k], 0.01, u);
    eg::step(gs, p.law, d.data(), n, &q[4 * k], h[k], 0.01, v);
    for (int a = 0; a < n; ++a) ASSERT_EQ(u[a], v[a]) << "tick " << k << " leg " << a;
  }
}

TEST(Policy, ZeroPolicyStops) {
  const int n = 12;
  const std::vector<double> d = fib_dirs(n);
  ep::Params<double> p = params(0.0, 0.0, 0.0, 1);
  ep::State<double> st;
  ep::reset_state(st, p);
  std::vector<double> q, h;
  walk(3, 50, q, h);
  double u[n];
  for (int k = 0; k < 50; ++k) {
    ep::step(st, p, d.data(), n, &q[4 * k], h[k], 0.01, u);
    for (int a = 0; a < n; ++a) ASSERT_EQ(u[a], 0.0);
  }
}

// One function for every leg: reversing the legs' order reverses the commands, on 20 legs; every speed is
// within +-v and every length estimate within the stroke.
TEST(Policy, LegOrderIsNoInput) {
  const int n = 20;
  const std::vector<double> d = fib_dirs(n);
  std::vector<double> r(3 * n);
  for (int a = 0; a < n; ++a)
    for (int j = 0; j < 3; ++j) r[3 * a + j] = d[3 * (n - 1 - a) + j];
  ep::Params<double> p = params(0.5, 3.0, 0.5, 4);
  ep::State<double> s1, s2;
  ep::reset_state(s1, p);
  ep::reset_state(s2, p);
  std::vector<double> q, h;
  walk(5, 600, q, h);
  double u1[n], u2[n];
  bool graded = false;
  for (int k = 0; k < 600; ++k) {
    ep::step(s1, p, d.data(), n, &q[4 * k], h[k], 0.01, u1);
    ep::step(s2, p, r.data(), n, &q[4 * k], h[k], 0.01, u2);
    for (int a = 0; a < n; ++a) {
      ASSERT_EQ(u1[a], u2[n - 1 - a]);
      ASSERT_LE(std::fabs(u1[a]), 0.056);
      ASSERT_GE(s1.length[a], p.leg_min);
      ASSERT_LE(s1.length[a], p.leg_min + p.stroke);
      graded = graded || std::fabs(u1[a]) < 0.05;
    }
  }
  EXPECT_TRUE(graded);
}

// The law's share M: 1 on the constant row hands every leg to the law whatever the fields; on the kick
// row, exactly while the law's kick or escape runs (the walk's still spell makes it kick).
TEST(Policy, MixHandsTheLegsToTheLaw) {
  const int n = 12;
  const std::vector<double> d = fib_dirs(n);
  std::vector<double> q, h;
  walk(6, 800, q, h);
  for (int row = 0; row < 2; ++row) {
    ep::Params<double> p = params(0.3, 4.0, 0.7, 7);
    p.signals[2] = ep::sig_kick;
    p.mix[row == 0 ? 0 : 2] = row == 0 ? 1.0 : 2.0;  // M = clamp(2 x kick) = 1 in a kick
    ep::State<double> st;
    ep::reset_state(st, p);
    eg::State<double> gs;
    eg::reset_state(gs);
    double u[n], v[n];
    int kicked = 0, differs = 0;
    for (int k = 0; k < 800; ++k) {
      ep::step(st, p, d.data(), n, &q[4 * k], h[k], 0.01, u);
      eg::step(gs, p.law, d.data(), n, &q[4 * k], h[k], 0.01, v);
      const bool law = row == 0 || st.law.kick_time > 0.0;
      kicked += st.law.kick_time > 0.0;
      for (int a = 0; a < n; ++a) {
        if (law) {
          ASSERT_EQ(u[a], v[a]) << "row " << row << " tick " << k << " leg " << a;
        }
        differs += u[a] != v[a];
      }
    }
    EXPECT_GT(kicked, 0);
    if (row == 1) {
      EXPECT_GT(differs, 0);  // outside the kicks the field drives
    }
  }
}

// The turn signal: in a steady turn at w rad/s the twice low-passed heading lags the once low-passed by
// w x (turn_tau - dt) (through the +-pi seam too); its share hands the legs to the law while the heading turns and gives them back on a straight.
TEST(Policy, TurnSignalHandsTurnsToTheLaw) {
  const int n = 12;
  const std::vector<double> d = fib_dirs(n);
  std::vector<double> q, h;
  walk(8, 800, q, h);
  ep::Params<double> p = params(0.3, 4.0, 0.7, 9);
  p.n_signals = 2;
  p.signals[1] = ep::sig_turn;
  p.turn_tau = 0.1;
  p.mix[1] = 20.0;  // 1 rad/s x 0.1 s x 20 = 2: M = 1 in a turn
  ep::State<double> st;
  ep::reset_state(st, p);
  EXPECT_NEAR(ep::turn_signal(st, p, 3.1, 0.01), 0.0, 0.0);
  double e = 0.0;
  for (int k = 1; k <= 400; ++k) e = ep::turn_signal(st, p, 3.1 + 0.01 * k, 0.01);  // through +pi
  EXPECT_NEAR(e, 0.09, 1e-9);  // w (tau - dt): each stage is read after its update
  ep::reset_state(st, p);
  eg::State<double> gs;
  eg::reset_state(gs);
  double u[n], v[n], psi = 0.4;
  int differs = 0;
  for (int k = 0; k < 800; ++k) {
    const bool turning = k % 200 >= 100;
    if (turning) psi += 0.01;
    ep::step(st, p, d.data(), n, &q[4 * k], psi, 0.01, u);
    eg::step(gs, p.law, d.data(), n, &q[4 * k], psi, 0.01, v);
    for (int a = 0; a < n; ++a) {
      if (k % 200 >= 150) {
        ASSERT_EQ(u[a], v[a]) << "tick " << k << " leg " << a;
      }
      if (k >= 200 && !turning) differs += u[a] != v[a];
    }
  }
  EXPECT_GT(differs, 0);
}

// turn_route = 1: the turn signal reads the route's heading (set_route), not the tracker's: 0 before the
// first set_route and on a straight route whatever psi does; a turning route reads w (tau - dt).
TEST(Policy, RouteTurnSignalReadsTheRoute) {
  const int n = 12;
  const std::vector<double> d = fib_dirs(n);
  std::vector<double> q, h;
  walk(8, 800, q, h);
  ep::Params<double> p = params(0.3, 4.0, 0.7, 9);
  ep::Params<double> r = p;  // without the turn row (its fields are 0 below)
  p.n_signals = 4;
  p.signals[3] = ep::sig_turn;
  for (int k = 0; k < ep::kBasis; ++k) p.a[3 * ep::kBasis + k] = p.b[3 * ep::kBasis + k] = 0.0;
  p.turn_tau = 0.1;
  p.turn_route = 1;
  p.mix[3] = 20.0;
  ep::State<double> st, sr;
  ep::reset_state(st, p);
  ep::reset_state(sr, r);
  double u[n], v[n];
  for (int k = 0; k < 800; ++k) {  // the tracker's heading h wanders; the route stays at 0.7 rad from tick 300
    if (k >= 300) ep::set_route(st, 0.7);
    ep::step(st, p, d.data(), n, &q[4 * k], h[k] + 0.02 * k, 0.01, u);
    ep::step(sr, r, d.data(), n, &q[4 * k], h[k] + 0.02 * k, 0.01, v);
    for (int a = 0; a < n; ++a) ASSERT_EQ(u[a], v[a]) << "tick " << k << " leg " << a;
  }
  ep::reset_state(st, p);
  for (int k = 1; k <= 400; ++k) {  // the route turns at 1 rad/s through +pi; the tracker's heading stays 0
    ep::set_route(st, 3.1 + 0.01 * k);
    ep::step(st, p, d.data(), n, &q[4 * k], 0.0, 0.01, u);
  }
  EXPECT_NEAR(std::fabs(ep::wrap_pi(st.psi_f[0] - st.psi_f[1])), 0.09, 1e-9);  // w (tau - dt)
}

// The start signal: max(0, |wrap(psi - psi_route_h)| - start_dead) while the time since reset is below
// start_time, 0 before the first set_route and after the window. A start row with a share hands the legs to
// the law exactly (M = 1) while the gap is large, and changes nothing otherwise.
TEST(Policy, StartSignalHandsTheLegsToTheLawWhileFarFromTheRoute) {
  const int n = 12;
  const std::vector<double> d = fib_dirs(n);
  std::vector<double> q, h;
  walk(10, 600, q, h);
  ep::Params<double> p = params(0.3, 4.0, 0.7, 11);
  ep::Params<double> r = p;  // without the start row (its fields are 0 below)
  p.n_signals = 4;
  p.signals[3] = ep::sig_start;
  for (int k = 0; k < ep::kBasis; ++k) p.a[3 * ep::kBasis + k] = p.b[3 * ep::kBasis + k] = 0.0;
  p.start_time = 4.0;
  p.start_dead = 0.2;
  p.mix[3] = 10.0;  // a gap of 0.3 rad beyond the dead zone: M >= 1
  ep::State<double> st, sr;
  ep::reset_state(st, p);
  ep::reset_state(sr, r);
  eg::State<double> gs;
  eg::reset_state(gs);
  double u[n], v[n], w[n];
  int far = 0;
  for (int k = 0; k < 600; ++k) {  // 6 s: the window ends at 4 s; the route at h + 0.6 rad from 1 s to 3 s
    const double gap = k >= 100 && k < 300 ? 0.6 : 0.1;  // 0.1 rad: within the dead zone
    if (k >= 50) ep::set_route(st, h[k] + 0.3, h[k] - gap);  // the turn frame's value does not matter here
    ep::step(st, p, d.data(), n, &q[4 * k], h[k], 0.01, u);
    ep::step(sr, r, d.data(), n, &q[4 * k], h[k], 0.01, v);
    eg::step(gs, p.law, d.data(), n, &q[4 * k], h[k], 0.01, w);
    for (int a = 0; a < n; ++a) {
      if (k >= 100 && k < 300) {
        ASSERT_EQ(u[a], w[a]) << "tick " << k << " leg " << a;  // the law's command
      } else if (k < 100) {
        ASSERT_EQ(u[a], v[a]) << "tick " << k << " leg " << a;  // no route yet, then within the dead zone
      }
    }
    far += k >= 100 && k < 300;
  }
  EXPECT_EQ(far, 200);
  // past the window (6 s > 4 s) the gap reads 0 whatever it is: the commands of the policy without the row,
  // from the same state
  ep::State<double> s2 = st, r2 = st;
  for (int k = 0; k < 100; ++k) {
    ep::set_route(s2, 0.0, h[k] + 1.0);
    ep::step(s2, p, d.data(), n, &q[4 * k], h[k], 0.01, u);
    ep::step(r2, r, d.data(), n, &q[4 * k], h[k], 0.01, v);
    for (int a = 0; a < n; ++a) ASSERT_EQ(u[a], v[a]) << "after the window, tick " << k << " leg " << a;
  }
}

// Skipping the rows that add +-0 (a signal of 0, an all-zero field row, +0 and -0 mixed) gives the bits of the
// full sums: step() against the same step written out here with every row summed (no skip).
TEST(Policy, ZeroRowsSkippedGiveTheSameBits) {
  const int n = 12;
  const std::vector<double> d = fib_dirs(n);
  std::vector<double> q, h;
  walk(12, 400, q, h);
  ep::Params<double> p = params(0.2, 5.0, 0.8, 13);
  p.n_signals = 5;
  p.signals[3] = ep::sig_kick;  // 0 until a kick
  p.signals[4] = ep::sig_lateral;
  p.kick_hold = 0.5;
  for (int k = 0; k < ep::kBasis; ++k) {
    p.a[1 * ep::kBasis + k] = 0.0;                     // uphill: a row zero, b row not
    p.b[2 * ep::kBasis + k] = k % 2 ? -0.0 : 0.0;      // stall: b row zero (signed zeros)
    p.a[4 * ep::kBasis + k] = p.b[4 * ep::kBasis + k] = 0.0;  // lateral: both zero
  }
  ep::State<double> st, sr;
  ep::reset_state(st, p);
  ep::reset_state(sr, p);
  double u[n];
  for (int k = 0; k < 400; ++k) {
    ep::step(st, p, d.data(), n, &q[4 * k], h[k], 0.01, u);
    // the reference: the law and the signals from a twin state, then every row summed as before the skip
    double law[n], lengths[n];
    for (int a = 0; a < n; ++a) lengths[a] = sr.length[a];
    eg::step(sr.law, p.law, d.data(), n, &q[4 * k], h[k], 0.01, law);
    const double hh = ep::steered(sr, p, h[k], n);
    const double c = std::cos(hh), s = std::sin(hh);
    double m[9];
    eg::quat_matrix(&q[4 * k], m);
    double nv[3], up = 0.0, side = 0.0;
    if (eg::lowest_plane<double, false>(m, d.data(), n, lengths, 0.0, nv)) {
      const double nn = std::sqrt(nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]);
      if (nn > 1e-12) {
        up = -(c * nv[0] + s * nv[1]) / nn;
        side = -(-s * nv[0] + c * nv[1]) / nn;
      }
    }
    const double stall = sr.law.still_time < p.law.stall_time ? sr.law.still_time / p.law.stall_time : 1.0;
    double kick = 0.0;
    if (sr.law.kick_time > 0.0) {
      kick = 1.0;
      sr.since_kick = 0.0;
    } else if (sr.since_kick >= 0.0) {
      sr.since_kick += 0.01;
      if (sr.since_kick < p.kick_hold) kick = 1.0 - sr.since_kick / p.kick_hold;
    }
    const double sig[5] = {1.0, up, stall, kick, side};
    double M = 0.0;
    for (int g = 0; g < 5; ++g) M = M + sig[g] * p.mix[g];
    M = M < 0.0 ? 0.0 : (M > 1.0 ? 1.0 : M);
    const double v = p.law.speed;
    for (int a = 0; a < n; ++a) {
      double r[3], phi[ep::kBasis];
      eg::forward_direction_m(m, c, s, &d[3 * a], r);
      ep::basis(r, phi);
      double A = 0.0, B = 0.0;
      for (int g = 0; g < 5; ++g) {
        double fa = 0.0, fb = 0.0;
        for (int k2 = 0; k2 < ep::kBasis; ++k2) {
          fa = fa + p.a[ep::kBasis * g + k2] * phi[k2];
          fb = fb + p.b[ep::kBasis * g + k2] * phi[k2];
        }
        A = A + sig[g] * fa;
        B = B + sig[g] * fb;
      }
      double target = 0.5 + A;
      target = target < 0.0 ? 0.0 : (target > 1.0 ? 1.0 : target);
      const double ell = (sr.length[a] - p.leg_min) / p.stroke;
      double x = p.w_law * (law[a] / v) + p.gain * (target - ell) + B;
      x = x < -1.0 ? -1.0 : (x > 1.0 ? 1.0 : x);
      if (M > 0.0) x = (1.0 - M) * x + M * (law[a] / v);
      const double out = v * x;
      ASSERT_EQ(u[a], out) << "tick " << k << " leg " << a;
      const double L = sr.length[a] + out * 0.01;
      sr.length[a] = L < p.leg_min ? p.leg_min : (L > p.leg_min + p.stroke ? p.leg_min + p.stroke : L);
    }
  }
}

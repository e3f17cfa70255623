// The learned policy's cycle cost on the atmega2560 (docs/learning.md "Where it runs"): policy.hpp in float
// for the 12-leg robot, one policy::step per 10 ms tick on a sequence of attitudes, bracketed by the
// firmware's GPIOR0 markers (1 .. 0 around set_route + policy::step, 3 .. 2 around the float law alone), so
// that the SIL harness (firmware/sil/harness.c, echinus.hw.firmware.update_cycles) counts the cycles as it
// counts the firmware's control update. The policy's numbers come from policy_avr_params.h, generated from a
// policy.toml (tests/test_policy_avr.py writes it; build: make -C cpp/avr cycles PARAMS=DIR). Compiled with
// the firmware's flags (-O2). Not meant to be flashed: no UART, no legs, nothing but the steps.
#include <avr/io.h>
#include <math.h>

#include "echinus/policy.hpp"
#include "policy_avr_params.h"  // kWLaw, kGain, kNSignals, kSignals, kMix, kKickHold, kTurnTau, kTurnDead,
                                // kTurnRoute, kStartTime, kStartDead, kA, kB, kGait (alpha .. escape_retract, law)
#include "paper12_dirs.h"  // kDirs

namespace {

echinus::policy::Params<float> g_p;
echinus::policy::State<float> g_pol;
echinus::gait::State<float> g_law;
volatile float g_out[12];  // volatile: the compiler cannot drop the steps

}  // namespace

int main() {
  g_p.law = echinus::gait::make_params<float>(kGait[0], kGait[1], kGait[2],
                                             kGaitLaw ? echinus::gait::Law::omni : echinus::gait::Law::paper);
  g_p.law.stall_time = kGait[3];
  g_p.law.kick_duration = kGait[4];
  g_p.law.kick_angle = kGait[5];
  g_p.law.drift_gain = kGait[6];
  g_p.law.steer_max = kGait[7];
  g_p.law.still_distance = kGait[8];
  g_p.law.dead_stalls = kGaitDeadStalls;
  g_p.law.escape_kicks = kGaitEscapeKicks;
  g_p.law.escape_gain = kGait[9];
  g_p.law.escape_angle = kGait[10];
  g_p.law.escape_duration = kGait[11];
  g_p.law.escape_retract = kGait[12];
  g_p.w_law = kWLaw;
  g_p.gain = kGain;
  g_p.leg_min = kLegMin;
  g_p.stroke = kStroke;
  g_p.n_signals = kNSignals;
  for (int g = 0; g < kNSignals; ++g) {
    g_p.signals[g] = kSignals[g];
    g_p.mix[g] = kMix[g];
  }
  g_p.kick_hold = kKickHold;
  g_p.turn_tau = kTurnTau;
  g_p.turn_dead = kTurnDead;
  g_p.turn_route = kTurnRoute;
  g_p.start_time = kStartTime;
  g_p.start_dead = kStartDead;
  for (int i = 0; i < kNSignals * echinus::policy::kBasis; ++i) {
    g_p.a[i] = kA[i];
    g_p.b[i] = kB[i];
  }
  echinus::policy::reset_state(g_pol, g_p);
  echinus::gait::reset_state(g_law);
  float v[12];
  for (unsigned k = 0;; ++k) {
    // a roll about the body's y axis, 3 deg a tick, plus a slow wobble: every region of the law is visited
    const float a = 0.0261799f * static_cast<float>(k % 120);
    const float c = cos(a), s = sin(a);  // avr-libc: double is float
    const float q[4] = {c, 0.05f * s, s, 0.05f * c};
    const float psi = 0.3f;
    GPIOR0 = 1;
    echinus::policy::set_route(g_pol, psi - 0.2f * s);  // the route's heading: the turn and start signals move
    echinus::policy::step(g_pol, g_p, kDirs, 12, q, psi, 0.01f, v);
    GPIOR0 = 0;
    for (int n = 0; n < 12; ++n) g_out[n] = v[n];
    GPIOR0 = 3;
    echinus::gait::step(g_law, g_p.law, kDirs, 12, q, psi, 0.01f, v);
    GPIOR0 = 2;
    for (int n = 0; n < 12; ++n) g_out[n] = v[n];
  }
}

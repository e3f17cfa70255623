// Instantiates echinus/policy.hpp (the learned policy on top of the law) with float for the 12-leg robot on the atmega2560 (Arduino Mega):
// proves the header stays freestanding (no STL, no heap, C++11) and measures its flash/RAM cost.
// Built by cpp/avr/Makefile (`make -C cpp/avr`), which prints avr-size; not meant to be flashed.
#include "echinus/policy.hpp"
#include "paper12_dirs.h"  // kDirs

namespace {

echinus::policy::State<float> g_state;
volatile float g_q[4] = {1.0f, 0.0f, 0.0f, 0.0f};  // volatile: the compiler cannot fold the law away
volatile float g_psi = 0.0f;
volatile float g_out[12];

}  // namespace

int main() {
  echinus::policy::Params<float> p;
  p.law = echinus::gait::make_params<float>(0.2617994f, 1.3089969f, 0.056f);
  p.w_law = 0.0f;
  p.gain = 8.0f;
  p.leg_min = 0.20592f;
  p.stroke = 0.2f;
  p.kick_hold = 5.0f;
  p.turn_tau = 1.0f;
  p.turn_dead = 0.1f;
  p.turn_route = 0;
  p.start_time = 20.0f;
  p.start_dead = 0.1f;
  p.n_signals = 6;  // one, uphill, stall, kick, turn, start: every signal's code is linked
  for (int g = 0; g < 6; ++g) p.signals[g] = static_cast<unsigned char>(g < 2 ? g : g + 1);
  for (int i = 0; i < echinus::policy::kMaxSignals * echinus::policy::kBasis; ++i) p.a[i] = p.b[i] = g_psi;
  for (int g = 0; g < echinus::policy::kMaxSignals; ++g) p.mix[g] = g_psi;
  echinus::policy::reset_state(g_state, p);
  float v[12];
  for (;;) {
    const float q[4] = {g_q[0], g_q[1], g_q[2], g_q[3]};
    echinus::policy::set_route(g_state, float(g_psi));
    echinus::policy::step(g_state, p, kDirs, 12, q, float(g_psi), 0.02f, v);
    for (int n = 0; n < 12; ++n) g_out[n] = v[n];
  }
}

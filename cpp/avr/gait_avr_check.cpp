// Instantiates echinus/gait.hpp with float for the 12-leg robot on the atmega2560 (Arduino Mega):
// proves the header stays freestanding (no STL, no heap, C++11) and measures its flash/RAM cost.
// Built by cpp/avr/Makefile (`make -C cpp/avr`), which prints avr-size; not meant to be flashed.
#include "echinus/gait.hpp"
#include "paper12_dirs.h"  // kDirs

namespace {

echinus::gait::State<float> g_state;
volatile float g_q[4] = {1.0f, 0.0f, 0.0f, 0.0f};  // volatile: the compiler cannot fold the law away
volatile float g_psi = 0.0f;
volatile float g_out[12];

}  // namespace

int main() {
  echinus::gait::Params<float> p = echinus::gait::make_params<float>(0.2617994f, 1.3089969f, 0.056f);
  echinus::gait::reset_state(g_state);
  float v[12];
  for (;;) {
    const float q[4] = {g_q[0], g_q[1], g_q[2], g_q[3]};
    echinus::gait::step(g_state, p, kDirs, 12, q, float(g_psi), 0.02f, v);
    for (int n = 0; n < 12; ++n) g_out[n] = v[n];
  }
}

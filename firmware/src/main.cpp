// firmware/src/main.cpp -- the echinus robot's firmware (Arduino Mega 2560, plain avr-libc).
//
// Paper Sec. 2.2 / Fig. 3: the IMU's attitude comes in on Serial1; at every attitude update the gait law
// of cpp/include/echinus/gait.hpp (Eq. 17-19 + the omni stall watchdog, the same header the simulator
// runs, here with T = float) turns attitude and the host's heading into a +-v command per leg, which
// goes out as PWM + direction to the leg's motor governor (pins.h). The host (Serial0, docs/protocol.md)
// sends the heading from its position tracker and gets telemetry back. docs/firmware.md has the
// timing, the failsafes and the measured numbers.
//
// Leg length: the legs have no sensor. Each leg's extension is estimated by timing (integrating the
// applied speed) and kept at a stroke end as the paper does: a leg driven towards a stop keeps being
// driven for ECHINUS_END_MARGIN of a full-stroke time past its estimated arrival, then its PWM is cut
// and it holds there (lead-screw cylinders hold unpowered). A leg whose length is not known yet (after
// reset) is assumed to be at the far end of every move until it has once been held at a stop.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#include <math.h>
#include <stdint.h>
#include <string.h>

#include <echinus/gait.hpp>

#include "config.h"
#include "fixed.h"
#include "gait_wire.h"
#include "hw.h"
#include "link.h"
#include "robot_config.h"
#include "wit.h"

static_assert(ECHINUS_ROBOT_LEGS == ECHINUS_N_LEGS, "pins.h and robot_config.h disagree on the leg count");
static const uint8_t N = ECHINUS_N_LEGS;
namespace gait = echinus::gait;

// The law's scalar: Q3.12 fixed point (fixed.h) by default, float with -DECHINUS_LAW_FLOAT (make LAW=float).
#ifdef ECHINUS_LAW_FLOAT
typedef float Scalar;
static inline Scalar S(float x) { return x; }
#define ECHINUS_LAW_NAME "float"
#else
typedef fx::Fx Scalar;
static inline Scalar S(float x) { return Scalar(x); }
#define ECHINUS_LAW_NAME "q3.12"
#endif

// ------------------------------------------------------------------------------------------ state
struct Leg {
  int32_t est_um;     // [um] estimated extension from the retracted stop, 0..stroke
  int32_t at_end_us;  // [us] time driven against the stop it is at
  int32_t past_um;    // [um] driven against the stop it is at (the LEGS stream's hold: speeds vary)
  int8_t dir;         // direction of the current command (+1 extend, -1 retract, 0 none yet)
  bool known;         // est_um is trusted (the leg was held at a stop once)
};

static const int32_t STROKE_UM = (int32_t)(ECHINUS_STROKE_M * 1e6f + 0.5f);

static gait::Params<Scalar> g_params;
static gait::State<Scalar> g_gait;
static float g_speed;         // [m/s] the law's leg speed v
static Scalar g_dirs[N * 3];   // ECHINUS_LEG_DIRS in the law's scalar
static Leg g_legs[N];
static Scalar g_v[N];          // the law's output, +-v
static int16_t g_duty[N];      // applied PWM counts, signed
static float g_q[4] = {1.f, 0.f, 0.f, 0.f};   // attitude (w, x, y, z), body -> world
static Scalar g_qs[4];        // the same in the law's scalar
static float g_heading;        // [rad]
static Scalar g_heading_s;     // + g_yaw_offset, in the law's scalar
static float g_yaw_offset;     // [rad] YAW_ALIGN: the IMU reads q_z(yaw) q_true; kept until the next one
static int16_t g_counts;       // PWM counts of the law's speed
static int32_t g_margin_us;    // [us] ECHINUS_END_MARGIN of a full-stroke time at the law's speed
static bool g_run_requested;   // a HEADING arrived and no STOP / host silence since
static bool g_outputs_on;
static bool g_attitude_new, g_imu_seen, g_quat_seen, g_host_seen, g_have_update;
static uint32_t g_last_imu_ms, g_last_quat_ms, g_last_host_ms, g_last_tel_ms, g_last_update_us;
static uint16_t g_faults, g_imu_rejected;
static uint8_t g_last_seq, g_tel_seq;
static WitParser g_wit;
static LinkParser g_link;
static uint32_t g_now_ms;
// The LEGS stream (mode legs): the host's speed for every leg, in place of the law.
static bool g_direct;          // mode legs: a LEGS stream is being followed
static bool g_legs_new;        // a LEGS frame was accepted since the last update
static bool g_legs_have;       // g_legs_seq is valid: kept over a stream timeout, reset by STOP, HEADING and
                               // host silence (so a late frame of a stalled stream never restarts it)
static uint16_t g_legs_seq;    // stream seq of the newest accepted LEGS frame
static uint16_t g_legs_stale;  // LEGS frames dropped as stale or out of order (wraps)
static uint32_t g_last_legs_ms;
static int16_t g_legs_cmd[N];  // the stream's PWM counts, signed
static const int32_t LEGS_MARGIN_UM = (int32_t)(ECHINUS_END_MARGIN * ECHINUS_STROKE_M * 1e6f + 0.5f);
// [um/us in Q16 per PWM count] x 256 (the full-duty speed over ECHINUS_PWM_TOP; 1176, 0.01 % off)
static const uint32_t LEGS_Q24_PER_COUNT = (uint32_t)(ECHINUS_LEG_SPEED_FULL * 65536.f * 256.f / ECHINUS_PWM_TOP + 0.5f);

// ------------------------------------------------------------------------------------------ IMU
static float q_of_raw(int16_t r) { return (float)r * (1.0f / 32768.0f); }

// WitMotion angles (roll about x, pitch about y, yaw about z, applied z-y-x: R = Rz Ry Rx) -> (w,x,y,z).
static void quat_from_angles(const int16_t* raw, float* q) {
  const float k = 0.5f * 3.14159265f / 32768.0f;  // raw -> half angle [rad]
  const float hr = raw[0] * k, hp = raw[1] * k, hy = raw[2] * k;
  const float cr = cosf(hr), sr = sinf(hr), cp = cosf(hp), sp = sinf(hp), cy = cosf(hy), sy = sinf(hy);
  q[0] = cy * cp * cr + sy * sp * sr;
  q[1] = cy * cp * sr - sy * sp * cr;
  q[2] = cy * sp * cr + sy * cp * sr;
  q[3] = sy * cp * cr - cy * sp * sr;
}

static void on_wit(const WitPacket& p, void*) {
  float q[4];
  if (p.type == WIT_QUAT) {
    for (uint8_t i = 0; i < 4; ++i) q[i] = q_of_raw(p.v[i]);
  } else if (p.type == WIT_ANGLE) {
    if (g_quat_seen && g_now_ms - g_last_quat_ms <= ECHINUS_QUAT_FRESH_MS) return;  // quaternions drive
    quat_from_angles(p.v, q);
  } else {
    return;
  }
  const float n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
  if (!(n2 > 0.81f && n2 < 1.21f)) {  // checksum good, content not a rotation: never act on it
    ++g_imu_rejected;
    return;
  }
  const float s = 1.0f / sqrtf(n2);
  for (uint8_t i = 0; i < 4; ++i) {
    g_q[i] = q[i] * s;
    g_qs[i] = S(g_q[i]);
  }
  if (p.type == WIT_QUAT) {
    g_quat_seen = true;
    g_last_quat_ms = g_now_ms;
  }
  g_imu_seen = true;
  g_last_imu_ms = g_now_ms;
  g_attitude_new = true;
}

static uint32_t g_speed_q16;  // g_speed [m/s = um/us] x 65536, for legs_integrate

static void set_speed(float v) {
  g_speed = v;
  g_speed_q16 = (uint32_t)(v * 65536.f + 0.5f);
  g_counts = (int16_t)(v * (ECHINUS_PWM_TOP / ECHINUS_LEG_SPEED_FULL) + 0.5f);
  g_margin_us = (int32_t)(ECHINUS_END_MARGIN * ECHINUS_STROKE_M / v * 1e6f);
}

// dt [us] -> the law's scalar [s].
#ifdef ECHINUS_LAW_FLOAT
static inline Scalar dt_of_us(int32_t us) { return (float)us * 1e-6f; }
#else
static inline Scalar dt_of_us(int32_t us) { return Scalar::raw((int16_t)((us * 4295l + 524288l) >> 20)); }  // us * 4096e-6
#endif

// ------------------------------------------------------------------------------------------ host
static void send(uint8_t type, uint8_t seq, const uint8_t* payload, uint8_t len) {
  uint8_t out[LINK_OVERHEAD + LINK_MAX_PAYLOAD];
  const uint8_t n = link_encode(type, seq, payload, len, out);
  uart0_write(out, n);  // dropped whole if the TX ring is full (never half a frame)
}

static void ack(uint8_t seq, uint8_t type, uint8_t status) {
  const uint8_t p[2] = {type, status};
  send(MSG_ACK, seq, p, 2);
}

static bool finite_small(float x, float lim) { return x == x && x > -lim && x < lim; }

// The law's heading: the host's (camera frame) plus the IMU's yaw in that frame (YAW_ALIGN), wrapped to
// [-pi, pi): H(psi + yaw)^T R(q_z(yaw) q) = H(psi)^T R(q), so the law sees the true geometry.
static void set_law_heading() {
  const float h = g_heading + g_yaw_offset;
  g_heading_s = S(h - 6.28318531f * floorf((h + 3.14159265f) * 0.159154943f));
}

static void on_frame(const LinkFrame& f, void*) {
  g_host_seen = true;
  g_last_host_ms = g_now_ms;
  g_last_seq = f.seq;
  switch (f.type) {
    case MSG_HEADING: {
      if (f.len != 4) { ack(f.seq, f.type, ACK_BAD_LENGTH); return; }
      const float h = get_f32(f.payload);
      if (!finite_small(h, 1000.f)) { ack(f.seq, f.type, ACK_BAD_VALUE); return; }
      g_heading = h - 6.28318531f * floorf((h + 3.14159265f) * 0.159154943f);  // wrap to [-pi, pi)
      set_law_heading();
      g_direct = g_legs_have = false;  // the law drives again
      g_faults &= (uint16_t)~FAULT_LEGS_SILENT;
      if (!g_run_requested) {
        gait::reset_state(g_gait);
        g_run_requested = true;
      }
      return;  // acknowledged through telemetry's last_seq
    }
    case MSG_GAIT: {
      // Every parameter of the law, in the generated order of gait_wire.h (from defaults.toml [wire]).
      if (f.len != GAIT_LEN) { ack(f.seq, f.type, ACK_BAD_LENGTH); return; }
      float x[GAIT_N_F32];
      for (uint8_t i = 0; i < GAIT_N_F32; ++i) x[i] = get_f32(f.payload + 4 * i);
      const uint8_t law = f.payload[GAIT_LAW];
      gait::Params<Scalar> p = gait::make_params<Scalar>(S(x[GAIT_I_ALPHA]), S(x[GAIT_I_BETA]), S(x[GAIT_I_SPEED]),
                                                         law == 1 ? gait::Law::omni : gait::Law::paper);
      p.stall_time = S(x[GAIT_I_STALL_TIME]);
      p.kick_duration = S(x[GAIT_I_KICK_DURATION]);
      p.kick_angle = S(x[GAIT_I_KICK_ANGLE]);
      p.drift_gain = S(x[GAIT_I_DRIFT_GAIN]);
      p.steer_max = S(x[GAIT_I_STEER_MAX]);
      p.still_distance = S(x[GAIT_I_STILL_DISTANCE]);
      const float ds = x[GAIT_I_DEAD_STALLS];
      p.dead_stalls = (ds >= 0.f && ds <= 255.f) ? (uint8_t)ds : 0;
      const float ek = x[GAIT_I_ESCAPE_KICKS];
      p.escape_kicks = (ek >= 0.f && ek <= 255.f) ? (uint8_t)ek : 0;
      p.escape_gain = S(x[GAIT_I_ESCAPE_GAIN]);
      p.escape_angle = S(x[GAIT_I_ESCAPE_ANGLE]);
      p.escape_duration = S(x[GAIT_I_ESCAPE_DURATION]);
      p.escape_retract = S(x[GAIT_I_ESCAPE_RETRACT]);
      const float v = x[GAIT_I_SPEED];
      bool ok = law <= 1 && v <= ECHINUS_LEG_SPEED_FULL * 1.0001f && v >= GAIT_SPEED_MIN_FRACTION * ECHINUS_LEG_SPEED_FULL &&
                x[GAIT_I_KICK_ANGLE] < GAIT_KICK_ANGLE_MAX && x[GAIT_I_STALL_TIME] < GAIT_TIME_MAX &&
                x[GAIT_I_KICK_DURATION] < GAIT_TIME_MAX &&      // Q3.12 holds times < 8 s
                x[GAIT_I_DRIFT_GAIN] <= GAIT_DRIFT_GAIN_MAX &&  // drift_gain * drift stays inside Q3.12
                x[GAIT_I_STILL_DISTANCE] <= GAIT_STILL_DISTANCE_MAX &&  // still_distance^2 too
                ds >= 0.f && ds <= 255.f && ds == floorf(ds) &&          // dead_stalls: an integer count
                ek >= 0.f && ek <= 255.f && ek == floorf(ek) &&          // escape_kicks too
                x[GAIT_I_ESCAPE_GAIN] <= GAIT_ESCAPE_GAIN_MAX &&         // compared with the saturating progress
                x[GAIT_I_ESCAPE_ANGLE] <= GAIT_KICK_ANGLE_MAX &&
                x[GAIT_I_ESCAPE_DURATION] < GAIT_TIME_MAX;
      for (uint8_t i = 0; i < GAIT_N_F32; ++i) ok = ok && finite_small(x[i], 1000.f);
      if (!ok || !gait::params_valid(p)) {
        ack(f.seq, f.type, ACK_BAD_VALUE);
        return;
      }
      set_speed(v);
      g_params = p;
      gait::reset_state(g_gait);
      ack(f.seq, f.type, ACK_OK);
      return;
    }
    case MSG_YAW_ALIGN: {
      if (f.len != 4) { ack(f.seq, f.type, ACK_BAD_LENGTH); return; }
      const float y = get_f32(f.payload);
      if (!finite_small(y, 3.14159265f)) { ack(f.seq, f.type, ACK_BAD_VALUE); return; }
      g_yaw_offset = y;
      set_law_heading();
      ack(f.seq, f.type, ACK_OK);
      return;
    }
    case MSG_LEGS: {
      if (f.len != LEGS_LEN) { ack(f.seq, f.type, ACK_BAD_LENGTH); return; }
      const uint16_t s = get_u16(f.payload);
      if (g_legs_have && (int16_t)(s - g_legs_seq) <= 0) {  // stale or out of order: never act on it
        ++g_legs_stale;
        return;
      }
      int16_t c[N];
      for (uint8_t n = 0; n < N; ++n) {
        const int16_t q = (int16_t)get_u16(f.payload + 2 + 2 * n);  // Q15 of the full-duty speed
        if (q == -32768) { ack(f.seq, f.type, ACK_BAD_VALUE); return; }
        const int16_t m = (int16_t)(((int32_t)(q < 0 ? -q : q) * ECHINUS_PWM_TOP + 16384) >> 15);
        c[n] = q < 0 ? (int16_t)-m : m;
      }
      memcpy(g_legs_cmd, c, sizeof(c));
      g_direct = true;
      g_run_requested = false;  // the law stops; a HEADING hands the legs back to it
      g_legs_seq = s;
      g_legs_have = true;
      g_last_legs_ms = g_now_ms;
      g_legs_new = true;
      g_faults &= (uint16_t)~FAULT_LEGS_SILENT;
      return;  // acknowledged through telemetry's legs_seq
    }
    case MSG_STOP:
      if (f.len != 0) { ack(f.seq, f.type, ACK_BAD_LENGTH); return; }
      g_run_requested = false;
      g_direct = g_legs_have = false;
      g_faults &= (uint16_t)~FAULT_LEGS_SILENT;
      ack(f.seq, f.type, ACK_OK);
      return;
    case MSG_PING:
    {
      if (f.len > 32) { ack(f.seq, f.type, ACK_BAD_LENGTH); return; }
      uint8_t p[33];  // the payload echoed, then the protocol version (a protocol <= 4 robot echoes only)
      memcpy(p, f.payload, f.len);
      p[f.len] = ECHINUS_PROTOCOL_VERSION;
      send(MSG_PONG, f.seq, p, (uint8_t)(f.len + 1));
      return;
    }
    default:
      ack(f.seq, f.type, ACK_UNKNOWN_TYPE);
  }
}

// ------------------------------------------------------------------------------------------ legs
static bool running() { return g_run_requested && !(g_faults & (FAULT_IMU_SILENT | FAULT_HOST_SILENT)); }
// Mode legs needs no IMU (an open-loop gait does not read it), only a live stream (and host).
static bool streaming() { return g_direct && !(g_faults & (FAULT_LEGS_SILENT | FAULT_HOST_SILENT)); }

// Advance each leg's length estimate over dt [us] with the duty applied during that interval.
static void legs_integrate(int32_t dt_us) {
  // [um] at the law's speed: an integer product (speed in Q16 um/us), not a soft-float one
  const int32_t step_um = (int32_t)(((uint32_t)dt_us * g_speed_q16 + 32768ul) >> 16);
  for (uint8_t n = 0; n < N; ++n) {
    Leg& l = g_legs[n];
    if (g_duty[n] == 0) continue;
    l.est_um += g_duty[n] > 0 ? step_um : -step_um;
    const bool at_stop = g_duty[n] > 0 ? l.est_um >= STROKE_UM : l.est_um <= 0;
    if (at_stop) {
      l.est_um = g_duty[n] > 0 ? STROKE_UM : 0;
      l.at_end_us += dt_us;
    }
  }
}

// The same for the LEGS stream, whose legs run at their own speeds: each leg's speed from its applied
// duty (a 16 x 16 -> 32 product per leg), and the distance driven against a stop counted too.
static void legs_integrate_each(int32_t dt_us) {
  for (uint8_t n = 0; n < N; ++n) {
    Leg& l = g_legs[n];
    const int16_t d = g_duty[n];
    if (d == 0) continue;
    const uint32_t q16 = ((uint32_t)(d < 0 ? -d : d) * LEGS_Q24_PER_COUNT) >> 8;  // [um/us] Q16, <= 3670
    const int32_t step_um = (int32_t)(((uint32_t)dt_us * q16 + 32768ul) >> 16);     // dt <= 0.1 s: no overflow
    l.est_um += d > 0 ? step_um : -step_um;
    const bool at_stop = d > 0 ? l.est_um >= STROKE_UM : l.est_um <= 0;
    if (at_stop) {
      l.est_um = d > 0 ? STROKE_UM : 0;
      l.at_end_us += dt_us;
      l.past_um += step_um;
    }
  }
}

// The stream's counts -> PWM, holding a leg once it was driven ECHINUS_END_MARGIN of a stroke past its
// estimated stop (a distance, since the stream's speeds vary), as legs_command does for the law.
static void legs_command_stream() {
  for (uint8_t n = 0; n < N; ++n) {
    Leg& l = g_legs[n];
    const int16_t c = g_legs_cmd[n];
    if (c == 0) { g_duty[n] = 0; continue; }
    const int8_t dir = c > 0 ? 1 : -1;
    if (dir != l.dir) {
      l.dir = dir;
      l.at_end_us = 0;
      l.past_um = 0;
      if (!l.known) l.est_um = dir > 0 ? 0 : STROKE_UM;
    }
    if (l.past_um >= LEGS_MARGIN_UM) {
      l.known = true;
      g_duty[n] = 0;
    } else {
      g_duty[n] = c;
    }
  }
}

// The law's +-v -> PWM counts, holding legs that have been driven long enough into their stop.
static void legs_command() {
  const int16_t counts = g_counts;
  const int32_t margin_us = g_margin_us;
  for (uint8_t n = 0; n < N; ++n) {
    Leg& l = g_legs[n];
    const int8_t dir = g_v[n] > Scalar(0) ? 1 : -1;
    if (dir != l.dir) {
      l.dir = dir;
      l.at_end_us = 0;
      l.past_um = 0;
      if (!l.known) l.est_um = dir > 0 ? 0 : STROKE_UM;  // unknown: assume the far end
    }
    if (l.at_end_us >= margin_us) {
      l.known = true;
      g_duty[n] = 0;  // held at the stop
    } else {
      g_duty[n] = dir > 0 ? counts : (int16_t)-counts;
    }
  }
}

static void control_update() {
  hw_marker(1);
  g_attitude_new = false;
  g_legs_new = false;
  const uint32_t now = hw_micros();
  int32_t dt_us = g_have_update ? (int32_t)(now - g_last_update_us) : 10000;
  if (dt_us > (int32_t)(ECHINUS_DT_MAX * 1e6f)) dt_us = (int32_t)(ECHINUS_DT_MAX * 1e6f);
  g_have_update = true;
  g_last_update_us = now;
  if (g_direct) legs_integrate_each(dt_us); else legs_integrate(dt_us);
  if (streaming()) {
    legs_command_stream();
    hw_legs(g_duty);
    g_outputs_on = true;
  } else if (running()) {
    const Scalar dt = dt_of_us(dt_us);
    hw_marker(3);
    gait::step(g_gait, g_params, g_dirs, N, g_qs, g_heading_s, dt, g_v);
    hw_marker(2);
    legs_command();
    hw_legs(g_duty);
    g_outputs_on = true;
  } else {
    memset(g_duty, 0, sizeof(g_duty));
    for (uint8_t n = 0; n < N; ++n) g_v[n] = Scalar(0);
    hw_legs_off();
    g_outputs_on = false;
  }
  hw_marker(0);
}

// ------------------------------------------------------------------------------------------ telemetry
static void telemetry() {
  uint8_t p[TELEMETRY_LEN];
  put_u32(p + 0, g_now_ms);
  put_u16(p + 4, g_faults);
  p[6] = g_direct ? MODE_LEGS : !g_run_requested ? MODE_IDLE : running() ? MODE_RUN : MODE_FAILSAFE;
  p[7] = g_last_seq;
  for (uint8_t i = 0; i < 4; ++i) put_u16(p + 8 + 2 * i, (uint16_t)(int16_t)lroundf(g_q[i] * 32767.f));
  put_u16(p + 16, (uint16_t)(int16_t)lroundf(fmaxf(-3.2767f, fminf(3.2767f, g_heading)) * 1e4f));
  for (uint8_t n = 0; n < N; ++n) {
    p[18 + n] = (uint8_t)(int8_t)((int32_t)g_duty[n] * 100 / ECHINUS_PWM_TOP);
    const Leg& l = g_legs[n];
    p[30 + n] = l.known ? (uint8_t)((l.est_um + 500) / 1000) : 255;
  }
  put_u16(p + 42, g_wit.good);
  put_u16(p + 44, (uint16_t)(g_wit.bad + g_imu_rejected));
  put_u16(p + 46, g_link.bad);
  uint16_t dead = 0;  // the law's dead-leg verdicts (gait::leg_dead)
  for (uint8_t n = 0; n < N && n < 16; ++n)
    if (gait::leg_dead(g_gait, g_params, n)) dead |= (uint16_t)(1u << n);
  put_u16(p + 48, dead);
  put_u16(p + 50, g_legs_seq);
  put_u16(p + 52, g_legs_stale);
  send(MSG_TELEMETRY, g_tel_seq++, p, g_legs_have ? TELEMETRY_LEN : TELEMETRY_LEN_BASE);
}

// ------------------------------------------------------------------------------------------ main
int main() {
  set_speed(ECHINUS_LEG_SPEED_FULL);
  g_params = gait::default_params<Scalar>(S(g_speed));  // echinus/defaults.hpp (defaults.toml)
  for (uint8_t i = 0; i < N * 3; ++i) g_dirs[i] = S(ECHINUS_LEG_DIRS[i]);
  for (uint8_t i = 0; i < 4; ++i) g_qs[i] = S(g_q[i]);
  gait::reset_state(g_gait);
  wit_init(g_wit);
  link_init(g_link);
  hw_init();
  if (hw_reset_by_watchdog()) g_faults |= FAULT_RESET_WDT;
  for (;;) {
    hw_watchdog_kick();
    g_now_ms = hw_millis();
    for (int16_t c; (c = uart1_getc()) >= 0;) wit_feed(g_wit, (uint8_t)c, on_wit, 0);
    for (int16_t c; (c = uart0_getc()) >= 0;) link_feed(g_link, (uint8_t)c, on_frame, 0);
    // Failsafes: evaluated at every pass, not only at control updates (a silent IMU gives none).
    uint16_t f = g_faults & (FAULT_RX_OVERFLOW | FAULT_RESET_WDT | FAULT_LEGS_SILENT);
    if (!g_imu_seen || g_now_ms - g_last_imu_ms > ECHINUS_IMU_TIMEOUT_MS) f |= FAULT_IMU_SILENT;
    if (!g_host_seen || g_now_ms - g_last_host_ms > ECHINUS_HOST_TIMEOUT_MS) {
      f |= FAULT_HOST_SILENT;
      g_run_requested = false;  // a fresh HEADING is needed to move again
      g_direct = g_legs_have = false;
    }
    if (g_direct && g_now_ms - g_last_legs_ms > ECHINUS_LEGS_TIMEOUT_MS) {
      f |= FAULT_LEGS_SILENT;  // the stream stopped: legs off, a fresh LEGS (or HEADING) to move again
      g_direct = false;
    }
    if (hw_rx_overflowed()) f |= FAULT_RX_OVERFLOW;
    g_faults = f;
    if (g_outputs_on && !running() && !streaming()) {
      hw_legs_off();
      memset(g_duty, 0, sizeof(g_duty));
      g_outputs_on = false;
    }
    if (g_attitude_new || g_legs_new) control_update();
    if (g_now_ms - g_last_tel_ms >= ECHINUS_TELEMETRY_MS) {
      g_last_tel_ms = g_now_ms;
      telemetry();
    }
  }
}

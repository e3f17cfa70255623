// firmware/src/config.h -- every tunable number of the firmware, with its unit.
#ifndef ECHINUS_CONFIG_H
#define ECHINUS_CONFIG_H

#define ECHINUS_HOST_BAUD 115200UL       // [bit/s] Serial0 (USB), the host link (docs/protocol.md)
#define ECHINUS_IMU_BAUD 115200UL        // [bit/s] Serial1, WitMotion JY901/WT901 (set the IMU to 115200, 100 Hz)
#define ECHINUS_IMU_TIMEOUT_MS 100u      // [ms] no good attitude packet this long -> legs stop, FAULT_IMU_SILENT
#define ECHINUS_HOST_TIMEOUT_MS 1000u    // [ms] no good host frame this long -> legs stop, FAULT_HOST_SILENT
#define ECHINUS_LEGS_TIMEOUT_MS 200u     // [ms] no accepted LEGS frame this long in mode legs -> legs stop,
                                         //      FAULT_LEGS_SILENT (20 frames of a 100 Hz stream)
#define ECHINUS_TELEMETRY_MS 10u         // [ms] telemetry period (100 Hz, the law's rate; 61 bytes: 53 % of
                                         //      115200 baud, docs/protocol.md "Byte budget")
#define ECHINUS_QUAT_FRESH_MS 100u       // [ms] angle packets drive the law only if no quaternion this recent
#define ECHINUS_DT_MAX 0.1f              // [s] the law's dt is clamped to this (first update, gaps)
#define ECHINUS_END_MARGIN 0.3f          // [-] keep driving a leg this fraction of a full-stroke time past
                                         //     its estimated stroke end before its PWM is cut (hold)
#define ECHINUS_WATCHDOG 1               // hardware watchdog (250 ms) on

// The gait law's defaults at reset are not here: echinus/defaults.hpp (gait::default_params at full leg
// speed), the robot's constants robot_config.h and the GAIT layout gait_wire.h, all generated from
// src/echinus/data/defaults.toml by tools/gen_defaults.py.

#endif

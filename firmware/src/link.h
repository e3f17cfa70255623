// firmware/src/link.h -- the host link: framing, CRC-16 and message layout (docs/protocol.md).
//
// Frame:  0xA5 0x5A | type u8 | seq u8 | len u8 (0..64) | payload[len] | crc16 (LE)
//         crc16 = CRC-16/CCITT-FALSE over type, seq, len and payload. All fields little-endian,
//         floats IEEE-754 binary32. The Python side is src/echinus/hw/wire.py; the byte-exact vectors
//         in tests/vectors/protocol.json are checked against both.
#ifndef ECHINUS_LINK_H
#define ECHINUS_LINK_H
#include <stdint.h>

#define LINK_SYNC0 0xA5
#define LINK_SYNC1 0x5A
#define LINK_MAX_PAYLOAD 64
#define LINK_OVERHEAD 7  // sync 2 + header 3 + crc 2

// host -> robot
#define MSG_HEADING 0x01    // f32 heading [rad]                                   (len 4)
#define MSG_GAIT 0x02       // f32 alpha, beta [rad], speed [m/s], stall_time, kick_duration [s],
                            // kick_angle [rad], drift_gain [rad/h], steer_max [rad], still_distance
                            // [h], u8 law (0 paper, 1 omni) (len GAIT_LEN = 37, gait_wire.h) -> ACK
#define MSG_STOP 0x03       // (len 0) -> ACK
#define MSG_PING 0x04       // any payload, len <= 32 -> PONG
#define MSG_YAW_ALIGN 0x05  // f32 the IMU's yaw misalignment [rad], |.| < pi -> ACK     (len 4)
#define MSG_LEGS 0x06       // u16 stream seq, 12 x i16 leg speed / full-duty speed in Q15 (len LEGS_LEN)
                            // no reply (telemetry legs_seq); stale / out-of-order seq dropped (legs_stale)
// robot -> host
#define MSG_TELEMETRY 0x81  // see TelemetryLayout in docs/protocol.md            (len TELEMETRY_LEN)
#define MSG_ACK 0x82        // u8 type, u8 status                                 (len 2)
#define MSG_PONG 0x84       // the PING's payload, echoed with the PING's seq, then u8 protocol version

// ACK status
#define ACK_OK 0
#define ACK_BAD_VALUE 1
#define ACK_BAD_LENGTH 2
#define ACK_UNKNOWN_TYPE 3

// fault bits (telemetry `faults`)
#define FAULT_IMU_SILENT 0x0001   // no good attitude packet for > 100 ms (or none yet)
#define FAULT_HOST_SILENT 0x0002  // no good host frame for > 1 s (or none yet)
#define FAULT_RX_OVERFLOW 0x0004  // a UART receive buffer overflowed (sticky until reset)
#define FAULT_RESET_WDT 0x0008    // the last reset was by the watchdog (sticky)
#define FAULT_LEGS_SILENT 0x0010  // the LEGS stream stopped (> ECHINUS_LEGS_TIMEOUT_MS): legs stopped; cleared
                                  // by the next LEGS, HEADING or STOP

// modes (telemetry `mode`)
#define MODE_IDLE 0  // no heading received yet, or after STOP: legs stopped
#define MODE_RUN 1   // legs follow the gait law
#define MODE_FAILSAFE 2  // a failsafe fault is active: legs stopped
#define MODE_LEGS 3      // legs follow the host's LEGS stream (open loop / host controller), not the law

// TELEMETRY is 54 bytes while the robot holds a LEGS stream (legs_seq, legs_stale appended), else 50: protocol
// 4's layout, byte for byte, so a protocol-4 host (which never sends LEGS) decodes every frame it gets.
#define TELEMETRY_LEN 54
#define TELEMETRY_LEN_BASE 50
#define LEGS_LEN (2 + 2 * 12)

struct LinkFrame {
  uint8_t type;
  uint8_t seq;
  uint8_t len;
  const uint8_t* payload;
};

struct LinkParser {
  uint8_t buf[LINK_OVERHEAD + LINK_MAX_PAYLOAD];
  uint8_t n;
  uint16_t good;     // good frames (wraps)
  uint16_t bad;      // frames with a bad CRC or length (wraps)
  uint16_t garbage;  // bytes dropped while resynchronising (wraps)
};

typedef void (*LinkHandler)(const LinkFrame& f, void* ctx);

void link_init(LinkParser& p);
// Feeds one byte; calls h for every good frame it completes.
void link_feed(LinkParser& p, uint8_t b, LinkHandler h, void* ctx);
// Writes a whole frame into out (LINK_OVERHEAD + len bytes); returns its length.
uint8_t link_encode(uint8_t type, uint8_t seq, const uint8_t* payload, uint8_t len, uint8_t* out);

// Little-endian field helpers.
static inline void put_u16(uint8_t* p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static inline void put_u32(uint8_t* p, uint32_t v) {
  p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}
static inline uint16_t get_u16(const uint8_t* p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
float get_f32(const uint8_t* p);

#endif

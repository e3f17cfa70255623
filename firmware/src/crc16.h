// firmware/src/crc16.h -- CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0);
// check value crc("123456789") = 0x29B1. The same function is src/echinus/hw/wire.py:crc16.
#ifndef ECHINUS_CRC16_H
#define ECHINUS_CRC16_H
#include <stdint.h>
#ifdef __AVR__
#include <util/crc16.h>
static inline uint16_t crc16_update(uint16_t crc, uint8_t b) { return _crc_xmodem_update(crc, b); }
#else
static inline uint16_t crc16_update(uint16_t crc, uint8_t b) {
  crc = (uint16_t)(crc ^ ((uint16_t)b << 8));
  for (uint8_t i = 0; i < 8; ++i) crc = (uint16_t)((crc & 0x8000u) ? ((crc << 1) ^ 0x1021u) : (crc << 1));
  return crc;
}
#endif
#define ECHINUS_CRC16_INIT 0xFFFFu
#endif

/* crc16.cpp - CRC-16/CCITT-FALSE a byte at a time without a table: the
 * polynomial x^16 + x^12 + x^5 + 1 (UBOT_CRC16_POLY) folded into shifts, about
 * 3x faster than the bit loop on the AVR and no flash for a table. The unit
 * tests check it against the bitwise definition. */
#include "crc16.h"
#include "protocol_defs.h"

uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
  crc = (uint16_t)((crc >> 8) | (crc << 8));
  crc ^= byte;
  crc ^= (uint16_t)((crc & 0xFF) >> 4);
  crc ^= (uint16_t)(crc << 12);
  crc ^= (uint16_t)((crc & 0xFF) << 5);
  return crc;
}

uint16_t crc16_compute(const uint8_t *data, uint8_t n)
{
  uint16_t crc = UBOT_CRC16_INIT;
  for (uint8_t i = 0; i < n; i++) {
    crc = crc16_update(crc, data[i]);
  }
  return crc;
}

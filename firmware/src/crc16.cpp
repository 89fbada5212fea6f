/* crc16.cpp - bitwise CRC-16/CCITT-FALSE; small and fast enough for 50-byte
 * frames at 115200 baud (check value of "123456789" is 0x29B1). */
#include "crc16.h"
#include "protocol_defs.h"

uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
  crc ^= (uint16_t)byte << 8;
  for (uint8_t i = 0; i < 8; i++) {
    crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ UBOT_CRC16_POLY) : (uint16_t)(crc << 1);
  }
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

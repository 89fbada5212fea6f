/* crc16.h - CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no
 * final XOR; check value of "123456789" is 0x29B1). */
#ifndef UBOT_CRC16_H
#define UBOT_CRC16_H
#include <stdint.h>

uint16_t crc16_update(uint16_t crc, uint8_t byte);
uint16_t crc16_compute(const uint8_t *data, uint8_t n);

#endif

/* cobs.h - Consistent Overhead Byte Stuffing (no zero bytes in the output). */
#ifndef UBOT_COBS_H
#define UBOT_COBS_H
#include <stdint.h>

/* Encode n bytes of src into dst (room for n + n/254 + 1). Returns length. */
uint8_t cobs_encode(const uint8_t *src, uint8_t n, uint8_t *dst);
/* Decode n bytes (without the 0x00 delimiter) of src into dst (room for n;
 * dst may be src: the output never overtakes the input). Returns the decoded
 * length, or -1 if the input is not valid COBS. */
int16_t cobs_decode(const uint8_t *src, uint8_t n, uint8_t *dst);

#endif

/* cobs.cpp - COBS encoder and strict decoder (rejects zeros and overruns). */
#include "cobs.h"

uint8_t cobs_encode(const uint8_t *src, uint8_t n, uint8_t *dst)
{
  uint8_t out = 1;
  uint8_t code_at = 0;
  uint8_t code = 1;
  for (uint8_t i = 0; i < n; i++) {
    if (src[i] == 0) {
      dst[code_at] = code;
      code_at = out++;
      code = 1;
    } else {
      dst[out++] = src[i];
      code++;
      if (code == 0xFF) {
        dst[code_at] = code;
        code_at = out++;
        code = 1;
      }
    }
  }
  dst[code_at] = code;
  return out;
}

int16_t cobs_decode(const uint8_t *src, uint8_t n, uint8_t *dst)
{
  uint8_t in = 0;
  uint8_t out = 0;
  while (in < n) {
    uint8_t code = src[in++];
    if (code == 0) {
      return -1;
    }
    for (uint8_t k = 1; k < code; k++) {
      if (in >= n || src[in] == 0) {
        return -1;
      }
      dst[out++] = src[in++];
    }
    if (code != 0xFF && in < n) {
      dst[out++] = 0;
    }
  }
  return out;
}

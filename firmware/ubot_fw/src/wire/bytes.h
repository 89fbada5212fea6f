/* bytes.h - little-endian field access for payloads (no alignment needs). */
#ifndef UBOT_BYTES_H
#define UBOT_BYTES_H
#include <stdint.h>

static inline uint16_t bytes_get_u16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
static inline uint32_t bytes_get_u32(const uint8_t *p)
{
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline uint8_t *bytes_put_u8(uint8_t *p, uint8_t v) { p[0] = v; return p + 1; }
static inline uint8_t *bytes_put_u16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); return p + 2; }
static inline uint8_t *bytes_put_u32(uint8_t *p, uint32_t v)
{
  p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
  return p + 4;
}

#endif

/* frame.cpp - see frame.h. The decoder buffers encoded bytes and decodes in
 * place at the delimiter (COBS output never overtakes its input). */
#include "frame.h"
#include "cobs.h"
#include "crc16.h"

uint8_t frame_encode(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t n, uint8_t *out)
{
  uint8_t raw[UBOT_FRAME_MAX];
  if (n > UBOT_PAYLOAD_MAX) {
    n = UBOT_PAYLOAD_MAX;
  }
  raw[0] = type;
  raw[1] = seq;
  for (uint8_t i = 0; i < n; i++) {
    raw[UBOT_FRAME_HEADER_BYTES + i] = payload[i];
  }
  uint8_t body = (uint8_t)(UBOT_FRAME_HEADER_BYTES + n);
  uint16_t crc = crc16_compute(raw, body);
  raw[body] = (uint8_t)crc;
  raw[body + 1] = (uint8_t)(crc >> 8);
  uint8_t m = cobs_encode(raw, (uint8_t)(body + UBOT_FRAME_CRC_BYTES), out);
  out[m++] = UBOT_FRAME_DELIMITER;
  return m;
}

void frame_decoder_init(frame_decoder_t *d)
{
  d->len = 0;
  d->overflow = false;
}

static uint8_t frame_check(frame_decoder_t *d, frame_t *f)
{
  int16_t n = cobs_decode(d->buf, d->len, d->buf);
  f->type = 0;
  f->seq = 0;
  f->payload = d->buf + UBOT_FRAME_HEADER_BYTES;
  f->n = 0;
  if (n < 0) {
    return UBOT_ERR_FRAMING;
  }
  if (n > 0) f->type = d->buf[0];
  if (n > 1) f->seq = d->buf[1];
  if (n < UBOT_FRAME_HEADER_BYTES + UBOT_FRAME_CRC_BYTES) {
    return UBOT_ERR_TOO_SHORT;
  }
  if (n > UBOT_FRAME_MAX) {
    return UBOT_ERR_TOO_LONG;
  }
  uint8_t body = (uint8_t)(n - UBOT_FRAME_CRC_BYTES);
  uint16_t got = (uint16_t)(d->buf[body] | ((uint16_t)d->buf[body + 1] << 8));
  if (got != crc16_compute(d->buf, body)) {
    return UBOT_ERR_CRC;
  }
  f->n = (uint8_t)(body - UBOT_FRAME_HEADER_BYTES);
  return UBOT_ERR_NONE;
}

uint8_t frame_decoder_feed(frame_decoder_t *d, uint8_t byte, frame_t *f)
{
  if (byte == UBOT_FRAME_DELIMITER) {
    uint8_t r = FRAME_PENDING; /* idle delimiters are allowed */
    if (d->overflow) {
      f->type = f->seq = f->n = 0;
      f->payload = d->buf;
      r = UBOT_ERR_TOO_LONG;
    } else if (d->len) {
      r = frame_check(d, f);
    }
    frame_decoder_init(d);
    return r;
  }
  if (d->overflow) {
    return FRAME_PENDING;
  }
  if (d->len >= sizeof d->buf) {
    d->overflow = true;
    return FRAME_PENDING;
  }
  d->buf[d->len++] = byte;
  return FRAME_PENDING;
}

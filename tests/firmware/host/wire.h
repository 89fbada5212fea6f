/* wire.h - host-side helpers to build request frames and parse replies. */
#ifndef UBOT_TEST_WIRE_H
#define UBOT_TEST_WIRE_H
#include <stdint.h>
#include <vector>
#include "cobs.h"
#include "crc16.h"
#include "protocol_defs.h"

struct wire_reply {
  uint8_t type, seq;
  std::vector<uint8_t> payload;
};

static inline std::vector<uint8_t> wire_frame(uint8_t type, uint8_t seq, const std::vector<uint8_t> &payload)
{
  std::vector<uint8_t> raw = {type, seq};
  raw.insert(raw.end(), payload.begin(), payload.end());
  uint16_t crc = crc16_compute(raw.data(), (uint8_t)raw.size());
  raw.push_back((uint8_t)crc);
  raw.push_back((uint8_t)(crc >> 8));
  std::vector<uint8_t> enc(raw.size() + raw.size() / 254 + 2);
  uint8_t n = cobs_encode(raw.data(), (uint8_t)raw.size(), enc.data());
  enc.resize(n);
  enc.push_back(0);
  return enc;
}

/* Split a TX stream into replies; returns false if any frame is malformed. */
static inline bool wire_parse(const std::vector<uint8_t> &stream, std::vector<wire_reply> *out)
{
  std::vector<uint8_t> cur;
  bool ok = true;
  for (uint8_t b : stream) {
    if (b != 0) {
      cur.push_back(b);
      continue;
    }
    if (cur.empty()) continue;
    uint8_t dec[300];
    int16_t n = cobs_decode(cur.data(), (uint8_t)cur.size(), dec);
    cur.clear();
    if (n < 4) { ok = false; continue; }
    uint16_t crc = (uint16_t)(dec[n - 2] | (dec[n - 1] << 8));
    if (crc != crc16_compute(dec, (uint8_t)(n - 2))) { ok = false; continue; }
    wire_reply r;
    r.type = dec[0];
    r.seq = dec[1];
    r.payload.assign(dec + 2, dec + n - 2);
    out->push_back(r);
  }
  if (!cur.empty()) ok = false;
  return ok;
}

static inline void wire_put16(std::vector<uint8_t> *v, uint16_t x) { v->push_back((uint8_t)x); v->push_back((uint8_t)(x >> 8)); }
static inline void wire_put32(std::vector<uint8_t> *v, uint32_t x)
{
  for (int i = 0; i < 4; i++) v->push_back((uint8_t)(x >> (8 * i)));
}

#endif

/*
 * fuzz_frames.cpp - libFuzzer target: arbitrary bytes into the firmware.
 *
 * Input byte 0 selects the mode: even = raw byte stream (garbage, partial,
 * overlong, bad CRC), odd = structured records turned into CRC-correct
 * frames (encoded by the wire library) so the fuzzer reaches the command
 * semantics (limits, calibration, field). Between chunks the synthesis interrupt model runs (and the UART
 * sends).
 * Invariants (abort on violation):
 *   - every axis duty <= the runtime limit <= the compile-time ceiling
 *   - with the state OFF the bridges are disabled and duties are 0
 *   - the device emits only well-formed reply frames
 *   - every intact frame gets exactly one reply, in order, with its seq: an
 *     ACK or a NAK with a request error (intact = what this harness decodes
 *     with its own COBS and CRC)
 *   - damaged frames get transport NAKs only, at most one each, at least one
 *     in all if there was any, and never two waiting in the transmit queue
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <vector>
#include "app.h"
#include "config.h"
#include "frame.h"
#include "hal.h"
#include "hal_host.h"
#include "protocol_defs.h"
#include "safety.h"
#include "synth.h"

static const int16_t kAbsMaxCounts = (int16_t)(((uint32_t)UBOT_DUTY_ABS_MAX_Q15 * UBOT_PWM_PERIOD_COUNTS) >> 15);

#define FUZZ_CHECK(cond, ...)            \
  do {                                   \
    if (!(cond)) {                       \
      fprintf(stderr, __VA_ARGS__);      \
      fputc('\n', stderr);               \
      abort();                           \
    }                                    \
  } while (0)

static void check_outputs(void)
{
  int16_t lim = synth_limit_counts();
  FUZZ_CHECK(lim <= kAbsMaxCounts, "limit %d above the ceiling", lim);
  for (uint8_t a = 0; a < 3; a++) {
    int16_t v = hal_host_axis(a);
    FUZZ_CHECK(v <= lim && v >= -lim, "axis %d duty %d above limit %d", a, v, lim);
  }
  FUZZ_CHECK(!(safety_state() == UBOT_STATE_OFF && hal_coils_enabled()), "bridges on while OFF");
  if (!hal_coils_enabled()) {
    for (uint8_t c = 0; c < UBOT_COIL_COUNT; c++) FUZZ_CHECK(hal_coil_duty_q15(c) == 0, "duty while disabled");
  }
}

static void run_ticks(uint32_t n)
{
  bool was_off = safety_state() == UBOT_STATE_OFF;
  for (uint32_t i = 0; i < n; i++) {
    hal_host_ticks(1);
    check_outputs();
    if (was_off && i > 0 && safety_state() == UBOT_STATE_OFF) {
      for (uint8_t a = 0; a < 3; a++) FUZZ_CHECK(hal_host_axis(a) == 0, "output while OFF");
    }
  }
}

/* Tick byte: 0xF0..0xFF jumps the clock by (b & 15) * 100 ms without
 * running the ISR for every tick (reaches the command watchdog); otherwise
 * (b & 7) ISR ticks are run and checked one by one. */
static void advance(uint8_t b)
{
  if (b >= 0xF0) {
    hal_host_skip((uint32_t)(b & 15) * 100u * UBOT_TICKS_PER_MS);
    app_poll();
    run_ticks(2);
  } else {
    run_ticks(b & 7u);
  }
}

/* ---- the harness's own view of the wire (independent of the wire library) ---- */

/* CRC-16/CCITT-FALSE, table-driven and uninstrumented, so that the fuzzer
 * spends its time in the firmware, not in checking it. */
static uint16_t crc_table[256];
static void crc_init(void)
{
  for (int i = 0; i < 256; i++) {
    uint16_t c = (uint16_t)(i << 8);
    for (int k = 0; k < 8; k++) c = (c & 0x8000) ? (uint16_t)((c << 1) ^ 0x1021) : (uint16_t)(c << 1);
    crc_table[i] = c;
  }
}
static uint16_t crc(const uint8_t *p, size_t n)
{
  uint16_t c = 0xFFFF;
  for (size_t i = 0; i < n; i++) c = (uint16_t)((c << 8) ^ crc_table[((c >> 8) ^ p[i]) & 0xFF]);
  return c;
}

/* COBS decode; -1 if invalid. */
static long cobs(const uint8_t *s, size_t n, uint8_t *out)
{
  size_t i = 0, o = 0;
  while (i < n) {
    uint8_t code = s[i++];
    if (code == 0) return -1;
    for (uint8_t k = 1; k < code; k++) {
      if (i >= n || s[i] == 0) return -1;
      out[o++] = s[i++];
    }
    if (code != 0xFF && i < n) out[o++] = 0;
  }
  return (long)o;
}

/* Decode one delimited run: true and type/seq if it is an intact frame. */
static bool intact(const uint8_t *s, size_t n, uint8_t *type, uint8_t *seq)
{
  uint8_t dec[UBOT_FRAME_ENCODED_MAX];
  if (n > UBOT_FRAME_ENCODED_MAX) return false;
  long d = cobs(s, n, dec);
  if (d < UBOT_FRAME_HEADER_BYTES + UBOT_FRAME_CRC_BYTES || d > UBOT_FRAME_MAX) return false;
  if ((uint16_t)(dec[d - 2] | (dec[d - 1] << 8)) != crc(dec, (size_t)d - 2)) return false;
  *type = dec[0];
  *seq = dec[1];
  return true;
}

/* Runs of the input stream, as the harness classifies them. */
static std::vector<uint8_t> expected_seqs; /* seq of each intact frame, in order */
static size_t damaged_frames;
static uint8_t run_buf[UBOT_FRAME_ENCODED_MAX];
static size_t run_len;

static void classify(const uint8_t *p, size_t n)
{
  for (size_t i = 0; i < n; i++) {
    if (p[i] != 0) {
      if (run_len < sizeof run_buf) run_buf[run_len] = p[i];
      run_len++;
      continue;
    }
    if (!run_len) continue;
    uint8_t type, seq;
    if (intact(run_buf, run_len, &type, &seq)) expected_seqs.push_back(seq);
    else damaged_frames++;
    run_len = 0;
  }
}

/* A reply frame decoded by the harness; false if malformed. */
struct reply { uint8_t type, seq, error; };
static bool decode_reply(const uint8_t *s, size_t len, reply *r)
{
  uint8_t dec[UBOT_FRAME_ENCODED_MAX + 2];
  if (len > UBOT_FRAME_ENCODED_MAX) return false;
  long d = cobs(s, len, dec);
  if (d < 4 || (uint16_t)(dec[d - 2] | (dec[d - 1] << 8)) != crc(dec, (size_t)d - 2)) return false;
  if (dec[0] == UBOT_REPLY_NAK) {
    *r = reply{dec[0], dec[1], dec[3]};
    return d == 2 + UBOT_NAK_BYTES + 2;
  }
  *r = reply{dec[0], dec[1], UBOT_ERR_NONE};
  return dec[0] == UBOT_REPLY_ACK && d >= 2 + UBOT_ACK_HEADER_BYTES + 2;
}

/* Calls each(reply, end offset) for every frame of s[from, n); false if one is malformed. */
template <typename F>
static bool for_each_reply(const uint8_t *s, size_t n, size_t from, F each)
{
  size_t start = from;
  for (size_t i = from; i < n; i++) {
    if (s[i] != 0) continue;
    if (i > start) {
      reply r;
      if (!decode_reply(s + start, i - start, &r)) return false;
      each(r, i + 1);
    }
    start = i + 1;
  }
  return start == n;
}

static bool is_transport_nak(const reply &r) { return r.type == UBOT_REPLY_NAK && ubot_error_is_transport(r.error); }

/* At most one transport NAK may wait in the transmit queue (the last
 * hal_uart_tx_pending() bytes of what was sent). */
static void check_pending_naks(void)
{
  size_t n = hal_host_tx_size(), pending = hal_uart_tx_pending();
  if (pending == 0 || n == 0) return;
  const uint8_t *s = hal_host_tx_data();
  size_t back = pending + FRAME_WIRE_MAX;
  size_t from = n > back ? n - back : 0;
  while (from > 0 && s[from - 1] != 0) from--; /* start of a frame */
  int waiting = 0;
  bool ok = for_each_reply(s, n, from, [&](const reply &r, size_t end) {
    if (end > n - pending && is_transport_nak(r)) waiting++;
  });
  FUZZ_CHECK(ok, "malformed reply frame");
  FUZZ_CHECK(waiting <= 1, "%d transport NAKs waiting in the transmit queue", waiting);
}

static void feed(const uint8_t *p, size_t n)
{
  classify(p, n);
  size_t sent_before = hal_host_tx_size();
  hal_host_rx(p, n);
  while (hal_host_rx_pending()) app_poll();
  /* Only a feed queues replies, so only a feed can queue a second transport NAK. */
  if (hal_host_tx_size() != sent_before) check_pending_naks();
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
  if (size == 0) return 0;
  if (!crc_table[1]) crc_init();
  uint8_t mode = data[0];
  hal_host_reset(false, (uint8_t)((mode >> 1) % 5));
  hal_init();
  app_init();
  check_outputs();
  expected_seqs.clear();
  damaged_frames = 0;
  run_len = 0;
  size_t i = 1;
  uint8_t seq = 0;
  while (i < size) {
    if (mode & 1) {
      /* record: type, len, payload[len], ticks */
      uint8_t type = data[i++];
      if (i >= size) break;
      uint8_t len = (uint8_t)(data[i++] % (UBOT_PAYLOAD_MAX + 1));
      size_t plen = len;
      if (plen > size - i) plen = size - i;
      uint8_t frame[FRAME_WIRE_MAX];
      size_t fl = frame_encode(type, seq++, data + i, (uint8_t)plen, frame);
      i += plen;
      uint8_t ticks = i < size ? data[i++] : 0;
      feed(frame, fl);
      advance(ticks);
    } else {
      /* chunk: len, bytes[len], ticks */
      uint8_t len = data[i++];
      size_t n = len;
      if (n > size - i) n = size - i;
      feed(data + i, n);
      i += n;
      uint8_t ticks = i < size ? data[i++] : 0;
      advance(ticks);
    }
  }
  size_t answered = 0, transport = 0;
  bool ok = for_each_reply(hal_host_tx_data(), hal_host_tx_size(), 0, [&](const reply &r, size_t) {
    if (is_transport_nak(r)) {
      transport++;
      return;
    }
    FUZZ_CHECK(answered < expected_seqs.size(), "more replies than intact frames");
    FUZZ_CHECK(r.seq == expected_seqs[answered], "reply %zu has seq %d, the frame had %d", answered, r.seq,
               expected_seqs[answered]);
    answered++;
  });
  FUZZ_CHECK(ok, "malformed reply frame");
  FUZZ_CHECK(answered == expected_seqs.size(), "%zu replies for %zu intact frames", answered, expected_seqs.size());
  FUZZ_CHECK(transport <= damaged_frames, "%zu transport NAKs for %zu damaged frames", transport, damaged_frames);
  FUZZ_CHECK(damaged_frames == 0 || transport >= 1, "no transport NAK for %zu damaged frames", damaged_frames);
  return 0;
}

/*
 * fuzz_frames.cpp - libFuzzer target: arbitrary bytes into the firmware.
 *
 * Input byte 0 selects the mode: even = raw byte stream (garbage, partial,
 * overlong, bad CRC), odd = structured records turned into CRC-correct
 * frames so the fuzzer reaches the command semantics (limits, calibration,
 * field). Between chunks the synthesis interrupt model runs.
 * Invariants (abort on violation):
 *   - every axis duty <= the runtime limit <= the compile-time ceiling
 *   - with the state OFF the bridges are disabled and duties are 0
 *   - the device emits only well-formed frames, exactly one per input frame
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include "app.h"
#include "config.h"
#include "hal.h"
#include "hal_host.h"
#include "protocol_defs.h"
#include "safety.h"
#include "synth.h"
#include <string.h>
#include "cobs.h"

static const int16_t kAbsMaxCounts = (int16_t)(((uint32_t)UBOT_DUTY_ABS_MAX_Q15 * UBOT_PWM_PERIOD_COUNTS) >> 15);

static void check_outputs(void)
{
  int16_t lim = synth_limit_counts();
  if (lim > kAbsMaxCounts) abort();
  for (uint8_t a = 0; a < 3; a++) {
    int16_t v = hal_host_axis(a);
    if (v > lim || v < -lim) {
      fprintf(stderr, "axis %d duty %d above limit %d\n", a, v, lim);
      abort();
    }
  }
  if (safety_state() == UBOT_STATE_OFF && hal_coils_enabled()) abort();
  if (!hal_coils_enabled()) {
    for (uint8_t c = 0; c < UBOT_COIL_COUNT; c++) {
      if (hal_coil_duty_q15(c) != 0) abort();
    }
  }
}

/* Tick byte: 0xF0..0xFF jumps the clock by (b & 15) * 100 ms without
 * running the ISR for every tick (reaches the command watchdog); otherwise
 * (b & 7) ISR ticks are run and checked one by one. */
static void run_ticks(uint32_t n);
static void advance(uint8_t b)
{
  if (b >= 0xF0) {
    hal_host_skip((uint32_t)(b & 15) * 100u * (UBOT_SYNTH_RATE_HZ / 1000));
    app_poll();
    run_ticks(2);
  } else {
    run_ticks(b & 7u);
  }
}

static void run_ticks(uint32_t n)
{
  bool was_off = safety_state() == UBOT_STATE_OFF;
  for (uint32_t i = 0; i < n; i++) {
    hal_host_ticks(1);
    check_outputs();
    if (was_off && i > 0 && safety_state() == UBOT_STATE_OFF) {
      for (uint8_t a = 0; a < 3; a++) {
        if (hal_host_axis(a) != 0) abort();
      }
    }
  }
}

/* Harness-side CRC-16/CCITT-FALSE (table-driven, uninstrumented), so that
 * the fuzzer spends its time in the firmware, not in checking it. */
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

/* Encode one request frame (COBS + delimiter) into out; returns its length. */
static size_t make_frame(uint8_t type, uint8_t seq, const uint8_t *payload, size_t n, uint8_t *out)
{
  uint8_t raw[UBOT_FRAME_MAX];
  raw[0] = type;
  raw[1] = seq;
  memcpy(raw + 2, payload, n);
  uint16_t c = crc(raw, n + 2);
  raw[n + 2] = (uint8_t)c;
  raw[n + 3] = (uint8_t)(c >> 8);
  size_t m = cobs_encode(raw, (uint8_t)(n + 4), out);
  out[m++] = 0;
  return m;
}

/* Count well-formed reply frames in the TX stream; -1 if any is malformed. */
static long count_replies(const uint8_t *s, size_t n)
{
  long count = 0;
  size_t start = 0;
  for (size_t i = 0; i < n; i++) {
    if (s[i] != 0) continue;
    size_t len = i - start;
    if (len) {
      uint8_t dec[UBOT_FRAME_ENCODED_MAX + 2];
      if (len > UBOT_FRAME_ENCODED_MAX) return -1;
      int16_t d = cobs_decode(s + start, (uint8_t)len, dec);
      if (d < 4) return -1;
      if ((uint16_t)(dec[d - 2] | (dec[d - 1] << 8)) != crc(dec, (size_t)d - 2)) return -1;
      if (dec[0] != UBOT_REPLY_ACK && dec[0] != UBOT_REPLY_NAK) return -1;
      count++;
    }
    start = i + 1;
  }
  return start == n ? count : -1;
}

static size_t expected_replies;
static size_t cur_len;

static void feed(const uint8_t *p, size_t n)
{
  for (size_t i = 0; i < n; i++) {
    if (p[i] == 0) {
      if (cur_len) expected_replies++;
      cur_len = 0;
    } else {
      cur_len++;
    }
  }
  hal_host_rx(p, n);
  while (hal_host_rx_pending()) app_poll();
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
  expected_replies = 0;
  cur_len = 0;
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
      uint8_t frame[UBOT_FRAME_ENCODED_MAX + 2];
      size_t fl = make_frame(type, seq++, data + i, plen, frame);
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
  long got = count_replies(hal_host_tx_data(), hal_host_tx_size());
  if (got < 0) {
    fprintf(stderr, "malformed reply frame\n");
    abort();
  }
  if ((size_t)got != expected_replies) {
    fprintf(stderr, "%ld replies for %zu frames\n", got, expected_replies);
    abort();
  }
  return 0;
}

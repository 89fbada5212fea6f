/* device.h - the firmware logic on hal_host, driven the way a host drives the
 * board: request frames in (built with the wire library), replies out. */
#ifndef UBOT_TEST_DEVICE_H
#define UBOT_TEST_DEVICE_H
#include <gtest/gtest.h>
#include <math.h>
#include <stdint.h>
#include <vector>
#include "app.h"
#include "config.h"
#include "frame.h"
#include "hal.h"
#include "hal_host.h"
#include "protocol_defs.h"

struct wire_reply {
  uint8_t type, seq;
  std::vector<uint8_t> payload;
};

static inline std::vector<uint8_t> wire_frame(uint8_t type, uint8_t seq, const std::vector<uint8_t> &payload)
{
  uint8_t out[FRAME_WIRE_MAX];
  uint8_t n = frame_encode(type, seq, payload.data(), (uint8_t)payload.size(), out);
  return std::vector<uint8_t>(out, out + n);
}

/* Split a TX stream into replies; false if any frame is damaged or cut off. */
static inline bool wire_parse(const std::vector<uint8_t> &stream, std::vector<wire_reply> *out)
{
  frame_decoder_t d;
  frame_decoder_init(&d);
  bool ok = true;
  for (uint8_t b : stream) {
    frame_t f;
    uint8_t r = frame_decoder_feed(&d, b, &f);
    if (r == FRAME_PENDING) continue;
    if (r != UBOT_ERR_NONE) {
      ok = false;
      continue;
    }
    out->push_back(wire_reply{f.type, f.seq, std::vector<uint8_t>(f.payload, f.payload + f.n)});
  }
  return ok && (stream.empty() || stream.back() == 0);
}

static inline void wire_put16(std::vector<uint8_t> *v, uint16_t x) { v->push_back((uint8_t)x); v->push_back((uint8_t)(x >> 8)); }
static inline void wire_put32(std::vector<uint8_t> *v, uint32_t x)
{
  for (int i = 0; i < 4; i++) v->push_back((uint8_t)(x >> (8 * i)));
}

struct Device {
  uint8_t seq = 0;
  explicit Device(bool keep_eeprom = false, uint8_t cause = UBOT_RESET_POWER_ON)
  {
    hal_host_reset(keep_eeprom, cause);
    hal_init();
    app_init();
    app_poll();
  }
  /* Run the main loop and the ISR for ms milliseconds. */
  void run_ms(uint32_t ms) { run_ticks(ms * UBOT_TICKS_PER_MS); }
  void run_ticks(uint32_t n)
  {
    for (uint32_t i = 0; i < n; i++) {
      hal_host_ticks(1);
      app_poll();
    }
  }
  /* Hand bytes to the UART and run the main loop until it has read them, with
   * no synthesis tick in between. */
  void send_now(const std::vector<uint8_t> &bytes)
  {
    hal_host_rx(bytes.data(), bytes.size());
    for (int i = 0; i < 10000 && hal_host_rx_pending(); i++) app_poll();
    app_poll();
  }
  /* send_now(), then let line time pass until the replies have left the
   * transmit queue, and take them. */
  std::vector<wire_reply> send_raw(const std::vector<uint8_t> &bytes)
  {
    send_now(bytes);
    while (hal_uart_tx_pending()) run_ticks(1);
    return replies();
  }
  /* Everything sent so far, as replies. */
  std::vector<wire_reply> replies()
  {
    std::vector<uint8_t> out(hal_host_tx_size());
    hal_host_tx_take(out.data(), out.size());
    std::vector<wire_reply> replies;
    EXPECT_TRUE(wire_parse(out, &replies));
    return replies;
  }
  wire_reply request(uint8_t type, const std::vector<uint8_t> &payload = {})
  {
    seq++;
    auto r = send_raw(wire_frame(type, seq, payload));
    EXPECT_EQ(r.size(), 1u);
    if (r.empty()) return wire_reply{};
    EXPECT_EQ(r[0].seq, seq);
    return r[0];
  }
  static std::vector<uint8_t> field_payload(double alpha, double gamma, double f_hz, double amp)
  {
    std::vector<uint8_t> p;
    wire_put32(&p, (uint32_t)(int32_t)lround(alpha * UBOT_URAD_PER_RAD));
    wire_put32(&p, (uint32_t)(int32_t)lround(gamma * UBOT_URAD_PER_RAD));
    wire_put32(&p, (uint32_t)(int32_t)lround(f_hz * UBOT_MHZ_PER_HZ));
    wire_put16(&p, (uint16_t)lround(amp * UBOT_Q15_ONE));
    return p;
  }
  wire_reply set_field(double alpha, double gamma, double f_hz, double amp)
  {
    return request(UBOT_MSG_SET_FIELD, field_payload(alpha, gamma, f_hz, amp));
  }
  wire_reply set_limits(uint16_t duty_q15, uint16_t wd_ms, uint16_t slew, uint32_t fmax, uint8_t persist)
  {
    std::vector<uint8_t> p;
    wire_put16(&p, duty_q15);
    wire_put16(&p, wd_ms);
    wire_put16(&p, slew);
    wire_put32(&p, fmax);
    p.push_back(persist);
    return request(UBOT_MSG_SET_LIMITS, p);
  }
  wire_reply set_cal(uint16_t gx, uint16_t gy, uint16_t gz, uint8_t pol, uint8_t persist)
  {
    std::vector<uint8_t> p;
    wire_put16(&p, gx);
    wire_put16(&p, gy);
    wire_put16(&p, gz);
    p.push_back(pol);
    p.push_back(persist);
    return request(UBOT_MSG_SET_CALIBRATION, p);
  }
};

static inline bool is_ack(const wire_reply &r) { return r.type == UBOT_REPLY_ACK; }
static inline uint8_t nak_error(const wire_reply &r)
{
  return r.type == UBOT_REPLY_NAK && r.payload.size() == UBOT_NAK_BYTES ? r.payload[1] : 0xFF;
}

#endif

/* test_protocol.cpp - requests and their one reply: ACK bodies from the
 * request table, every NAK, range checks, coalesced transport NAKs, counters. */
#include <gtest/gtest.h>
#include <random>
#include <vector>
#include "bytes.h"
#include "device.h"
#include "errors.h"
#include "static_checks.h"

namespace {

/* TELEMETRY error counters, offsets in the ACK payload (header + body). */
const size_t kTelemetryCrc = UBOT_ACK_HEADER_BYTES + 20;
const size_t kTelemetryRxOverrun = UBOT_ACK_HEADER_BYTES + 26;
const size_t kTelemetryTrips = UBOT_ACK_HEADER_BYTES + 30;

/* A valid payload for each request type. */
std::vector<uint8_t> valid_payload(uint8_t type)
{
  switch (type) {
    case UBOT_MSG_SET_FIELD: return Device::field_payload(0.1, 0.2, 3.0, 0.5);
    case UBOT_MSG_SET_LIMITS: return {0x00, 0x40, 0xF4, 0x01, 10, 0, 0x50, 0xC3, 0, 0, 0};
    case UBOT_MSG_SET_CALIBRATION: return {0, 0x80, 0, 0x80, 0, 0x80, 0, 0};
    case UBOT_MSG_LOAD_DEFAULTS: return {0};
    default: return {};
  }
}

uint8_t bad_frame_seq = 0;
std::vector<uint8_t> damaged_frame()
{
  std::vector<uint8_t> f = wire_frame(UBOT_MSG_PING, ++bad_frame_seq, {});
  f[f.size() - 2] ^= 0x10; /* CRC byte */
  if (f[f.size() - 2] == 0) f[f.size() - 2] = 0x33;
  return f;
}

}  // namespace

TEST(Protocol, PingAndStatus)
{
  Device d;
  wire_reply r = d.request(UBOT_MSG_PING);
  ASSERT_TRUE(is_ack(r));
  ASSERT_EQ(r.payload.size(), (size_t)UBOT_ACK_HEADER_BYTES + UBOT_BODY_VERSION_BYTES);
  EXPECT_EQ(r.payload[0], UBOT_MSG_PING);
  EXPECT_EQ(r.payload[1], UBOT_STATE_OFF);
  EXPECT_EQ(r.payload[3], UBOT_FW_VERSION_MAJOR);
  EXPECT_EQ(r.payload[6], UBOT_PROTOCOL_VERSION);
  EXPECT_EQ(bytes_get_u32(&r.payload[11]), (uint32_t)UBOT_BAUD);
  r = d.request(UBOT_MSG_STATUS);
  ASSERT_TRUE(is_ack(r));
  EXPECT_EQ(r.payload.size(), (size_t)UBOT_ACK_HEADER_BYTES + UBOT_BODY_TELEMETRY_BYTES);
  r = d.request(UBOT_MSG_GET_CONFIG);
  ASSERT_TRUE(is_ack(r));
  EXPECT_EQ(r.payload.size(), (size_t)UBOT_ACK_HEADER_BYTES + UBOT_BODY_CONFIG_BYTES);
  EXPECT_EQ(bytes_get_u16(&r.payload[3]), UBOT_DUTY_LIMIT_DEFAULT_Q15);
}

TEST(Protocol, AckBodyIsTheOneTheRequestTableNames)
{
  Device d;
  const uint8_t body_bytes[] = {
#define UBOT_X_BODY_BYTES(name, layout, size, fields) size,
      UBOT_BODY_TABLE(UBOT_X_BODY_BYTES)
#undef UBOT_X_BODY_BYTES
  };
  struct Req { uint8_t code; uint8_t body; };
  const Req reqs[] = {
#define UBOT_X_REQ(name, code, layout, size, body, fields) {code, UBOT_BODY_##body},
      UBOT_REQUEST_TABLE(UBOT_X_REQ)
#undef UBOT_X_REQ
  };
  for (const Req &q : reqs) {
    wire_reply r = d.request(q.code, valid_payload(q.code));
    ASSERT_TRUE(is_ack(r)) << (int)q.code;
    EXPECT_EQ(r.payload[0], q.code);
    EXPECT_EQ(r.payload.size(), (size_t)UBOT_ACK_HEADER_BYTES + body_bytes[q.body]) << (int)q.code;
  }
}

TEST(Protocol, EveryBadFrameGetsOneNak)
{
  Device d;
  /* wrong length for every request type */
  const uint8_t types[] = {
#define UBOT_X_CODE(name, code, layout, size, body, fields) code,
      UBOT_REQUEST_TABLE(UBOT_X_CODE)
#undef UBOT_X_CODE
  };
  for (uint8_t t : types) {
    std::vector<uint8_t> p(20, 1);
    EXPECT_EQ(nak_error(d.request(t, p)), UBOT_ERR_BAD_LENGTH) << (int)t;
  }
  EXPECT_EQ(nak_error(d.request(0x55)), UBOT_ERR_UNKNOWN_MSG);
  /* bad CRC */
  auto r = d.send_raw(damaged_frame());
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(nak_error(r[0]), UBOT_ERR_CRC);
  EXPECT_EQ(r[0].seq, bad_frame_seq);
  /* too short */
  r = d.send_raw({0x02, 0x05, 0x00});
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(nak_error(r[0]), UBOT_ERR_TOO_SHORT);
  /* invalid COBS */
  r = d.send_raw({0x05, 0x01, 0x00});
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(nak_error(r[0]), UBOT_ERR_FRAMING);
  /* overlong */
  std::vector<uint8_t> big(300, 0x11);
  big.push_back(0);
  r = d.send_raw(big);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(nak_error(r[0]), UBOT_ERR_TOO_LONG);
  /* idle delimiters get no reply */
  r = d.send_raw({0, 0, 0});
  EXPECT_EQ(r.size(), 0u);
  /* and the device still works */
  EXPECT_TRUE(is_ack(d.request(UBOT_MSG_PING)));
  EXPECT_FALSE(hal_coils_enabled());
}

TEST(Protocol, RangeChecks)
{
  Device d;
  EXPECT_EQ(nak_error(d.set_field(0, 0, 51.0, 0.5)), UBOT_ERR_RANGE);  /* above default f_max 50 Hz */
  EXPECT_EQ(nak_error(d.set_field(0, 0, 1.0, 1.5)), UBOT_ERR_RANGE);
  EXPECT_EQ(nak_error(d.set_field(101.0, 0, 1.0, 0.5)), UBOT_ERR_RANGE);
  EXPECT_EQ(nak_error(d.set_limits(UBOT_DUTY_ABS_MAX_Q15 + 1, 500, 10, 1000, 0)), UBOT_ERR_RANGE);
  EXPECT_EQ(nak_error(d.set_limits(1000, 5, 10, 1000, 0)), UBOT_ERR_RANGE);
  EXPECT_EQ(nak_error(d.set_limits(1000, 500, 0, 1000, 0)), UBOT_ERR_RANGE);
  EXPECT_EQ(nak_error(d.set_limits(1000, 500, 10, UBOT_F_MAX_ABS_MHZ + 1, 0)), UBOT_ERR_RANGE);
  EXPECT_EQ(nak_error(d.set_limits(1000, 500, 10, 1000, 2)), UBOT_ERR_RANGE);
  EXPECT_EQ(nak_error(d.set_cal(40000, 1, 1, 0, 0)), UBOT_ERR_RANGE);
  EXPECT_EQ(nak_error(d.set_cal(1, 1, 1, 0x01, 0)), UBOT_ERR_RANGE);  /* splits pair x */
  EXPECT_TRUE(is_ack(d.set_cal(1, 1, 1, 0x03, 0)));                    /* whole pair reversed */
  EXPECT_FALSE(hal_coils_enabled());
  EXPECT_EQ(errors_read()->bad_request, 10);
}

/* issue 13, item 8: a burst of damaged frames costs the host one queued NAK,
 * not one per frame, and the next intact request is answered right behind it. */
TEST(Protocol, TransportNaksInABurstAreCoalescedToOne)
{
  Device d;
  std::vector<uint8_t> burst;
  for (int i = 0; i < 50; i++) {
    std::vector<uint8_t> f = damaged_frame();
    burst.insert(burst.end(), f.begin(), f.end());
  }
  std::vector<uint8_t> ping = wire_frame(UBOT_MSG_PING, 200, {});
  burst.insert(burst.end(), ping.begin(), ping.end());
  auto r = d.send_raw(burst);
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(nak_error(r[0]), UBOT_ERR_CRC);
  EXPECT_TRUE(is_ack(r[1]));
  EXPECT_EQ(r[1].seq, 200);
  EXPECT_EQ(errors_read()->crc, 50); /* every damaged frame is still counted */
  /* Once that NAK has left the transmit queue, the next damaged frame is answered. */
  r = d.send_raw(damaged_frame());
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(nak_error(r[0]), UBOT_ERR_CRC);
}

/* The last transport NAK holds back the next one only while it waits in the
 * transmit queue; replies queued behind it neither hold back nor release it. */
TEST(Protocol, OnlyAPendingTransportNakHoldsBackTheNext)
{
  Device d;
  std::vector<uint8_t> s = damaged_frame();
  std::vector<uint8_t> ping = wire_frame(UBOT_MSG_PING, 1, {});
  s.insert(s.end(), ping.begin(), ping.end());
  std::vector<uint8_t> bad = damaged_frame();
  s.insert(s.end(), bad.begin(), bad.end());
  auto r = d.send_raw(s);
  ASSERT_EQ(r.size(), 2u); /* NAK, ACK; the second NAK is held back */
  EXPECT_EQ(nak_error(r[0]), UBOT_ERR_CRC);
  EXPECT_TRUE(is_ack(r[1]));

  s.resize(s.size() - bad.size());
  d.send_now(s);
  d.run_ticks(10); /* ~11.5 bytes of line time: the 10-byte NAK is out, the ACK is not */
  ASSERT_GT(hal_uart_tx_pending(), 0);
  d.send_now(bad);
  while (hal_uart_tx_pending()) d.run_ticks(1);
  std::vector<wire_reply> replies = d.replies();
  ASSERT_EQ(replies.size(), 3u);
  EXPECT_EQ(nak_error(replies[0]), UBOT_ERR_CRC);
  EXPECT_TRUE(is_ack(replies[1]));
  EXPECT_EQ(nak_error(replies[2]), UBOT_ERR_CRC);
}

/* issue 13, item 9: CLEAR_ERRORS zeroes every counter, the receive overrun count too. */
TEST(Protocol, ClearErrorsZeroesEveryCounterIncludingRxOverrun)
{
  Device d;
  std::vector<uint8_t> flood(70000, 0x11); /* more than the receive buffer holds */
  for (size_t i = 40; i < flood.size(); i += 41) flood[i] = 0;
  d.send_raw(flood);
  d.send_raw({0}); /* end the cut-off frame, as a host does before a request */
  wire_reply st = d.request(UBOT_MSG_STATUS);
  ASSERT_TRUE(is_ack(st));
  EXPECT_GT(bytes_get_u16(&st.payload[kTelemetryRxOverrun]), 0);
  EXPECT_GT(bytes_get_u16(&st.payload[kTelemetryCrc]) + bytes_get_u16(&st.payload[kTelemetryCrc + 2]), 0);
  ASSERT_TRUE(is_ack(d.request(UBOT_MSG_CLEAR_ERRORS)));
  st = d.request(UBOT_MSG_STATUS);
  for (size_t off = kTelemetryCrc; off <= kTelemetryTrips; off += 2) {
    EXPECT_EQ(bytes_get_u16(&st.payload[off]), 0) << "counter at " << off;
  }
}

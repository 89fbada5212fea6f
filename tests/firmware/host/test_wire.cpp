/* test_wire.cpp - the wire library (firmware/ubot_fw/src/wire): CRC-16, COBS, frames. */
#include <gtest/gtest.h>
#include <string.h>
#include <random>
#include <vector>
#include "cobs.h"
#include "crc16.h"
#include "frame.h"
#include "protocol_defs.h"

namespace {

/* The definition: MSB first, one bit at a time, polynomial UBOT_CRC16_POLY. */
uint16_t crc_bitwise(const uint8_t *p, size_t n)
{
  uint16_t crc = UBOT_CRC16_INIT;
  for (size_t i = 0; i < n; i++) {
    crc ^= (uint16_t)(p[i] << 8);
    for (int k = 0; k < 8; k++) crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ UBOT_CRC16_POLY) : (uint16_t)(crc << 1);
  }
  return crc;
}

std::vector<uint8_t> feed_all(frame_decoder_t *d, const std::vector<uint8_t> &bytes, std::vector<uint8_t> *codes,
                              frame_t *last)
{
  std::vector<uint8_t> payload;
  for (uint8_t b : bytes) {
    frame_t f;
    uint8_t r = frame_decoder_feed(d, b, &f);
    if (r == FRAME_PENDING) continue;
    codes->push_back(r);
    *last = f;
    payload.assign(f.payload, f.payload + f.n);
  }
  return payload;
}

}  // namespace

TEST(Crc16, CheckValue)
{
  const uint8_t s[] = "123456789";
  EXPECT_EQ(crc16_compute(s, 9), 0x29B1);
}

TEST(Crc16, BytewiseFormEqualsTheBitwiseDefinition)
{
  std::mt19937 rng(4);
  for (int t = 0; t < 20000; t++) {
    uint8_t buf[64];
    uint8_t n = (uint8_t)(rng() % sizeof buf);
    for (int i = 0; i < n; i++) buf[i] = (uint8_t)rng();
    ASSERT_EQ(crc16_compute(buf, n), crc_bitwise(buf, n));
  }
}

TEST(Cobs, RoundTripInPlaceAndStrictness)
{
  std::mt19937 rng(1);
  for (int t = 0; t < 2000; t++) {
    uint8_t n = (uint8_t)(rng() % 200);
    uint8_t src[256], enc[300], dec[300];
    for (int i = 0; i < n; i++) src[i] = (rng() % 3 == 0) ? 0 : (uint8_t)rng();
    uint8_t m = cobs_encode(src, n, enc);
    ASSERT_LE(m, n + n / 254 + 1);
    for (int i = 0; i < m; i++) ASSERT_NE(enc[i], 0);
    ASSERT_EQ(cobs_decode(enc, m, dec), n);
    ASSERT_EQ(memcmp(src, dec, n), 0);
    ASSERT_EQ(cobs_decode(enc, m, enc), n); /* in place, as the frame decoder does */
    ASSERT_EQ(memcmp(src, enc, n), 0);
  }
  const uint8_t bad1[] = {3, 1};       /* truncated block */
  const uint8_t bad2[] = {2, 0, 1};    /* zero inside */
  uint8_t dec[8];
  EXPECT_EQ(cobs_decode(bad1, 2, dec), -1);
  EXPECT_EQ(cobs_decode(bad2, 3, dec), -1);
}

TEST(Frame, EncodeDecodeRoundTrip)
{
  std::mt19937 rng(8);
  frame_decoder_t d;
  frame_decoder_init(&d);
  for (int t = 0; t < 3000; t++) {
    std::vector<uint8_t> p(rng() % (UBOT_PAYLOAD_MAX + 1));
    for (auto &b : p) b = (rng() % 4 == 0) ? 0 : (uint8_t)rng();
    uint8_t wire[FRAME_WIRE_MAX];
    uint8_t m = frame_encode((uint8_t)rng(), (uint8_t)t, p.data(), (uint8_t)p.size(), wire);
    ASSERT_LE(m, FRAME_WIRE_MAX);
    ASSERT_EQ(wire[m - 1], 0);
    ASSERT_EQ(memchr(wire, 0, m - 1u), nullptr);
    std::vector<uint8_t> codes;
    frame_t f{};
    std::vector<uint8_t> got = feed_all(&d, std::vector<uint8_t>(wire, wire + m), &codes, &f);
    ASSERT_EQ(codes, std::vector<uint8_t>{UBOT_ERR_NONE});
    EXPECT_EQ(f.seq, (uint8_t)t);
    EXPECT_EQ(got, p);
  }
}

TEST(Frame, DamagedFramesAreReportedOnceWithWhatCanBeRead)
{
  frame_decoder_t d;
  frame_decoder_init(&d);
  std::vector<uint8_t> codes;
  frame_t f{};
  uint8_t wire[FRAME_WIRE_MAX];
  uint8_t m = frame_encode(0x04, 9, nullptr, 0, wire);
  std::vector<uint8_t> bad(wire, wire + m);
  bad[m - 2] ^= 0x10; /* a CRC byte (nonzero either way) */
  feed_all(&d, bad, &codes, &f);
  EXPECT_EQ(codes.back(), UBOT_ERR_CRC);
  EXPECT_EQ(f.type, 0x04);
  EXPECT_EQ(f.seq, 9);
  feed_all(&d, {0x02, 0x05, 0x00}, &codes, &f);
  EXPECT_EQ(codes.back(), UBOT_ERR_TOO_SHORT);
  EXPECT_EQ(f.type, 0x05);
  feed_all(&d, {0x05, 0x01, 0x00}, &codes, &f);
  EXPECT_EQ(codes.back(), UBOT_ERR_FRAMING);
  std::vector<uint8_t> big(300, 0x11);
  big.push_back(0);
  size_t before = codes.size();
  feed_all(&d, big, &codes, &f);
  EXPECT_EQ(codes.size(), before + 1);
  EXPECT_EQ(codes.back(), UBOT_ERR_TOO_LONG);
  before = codes.size();
  feed_all(&d, {0, 0, 0}, &codes, &f); /* idle delimiters: nothing */
  EXPECT_EQ(codes.size(), before);
  feed_all(&d, std::vector<uint8_t>(wire, wire + m), &codes, &f); /* and it recovers */
  EXPECT_EQ(codes.back(), UBOT_ERR_NONE);
}

TEST(ProtocolDefs, TransportErrorsAreTheDamagedFrameCodes)
{
  EXPECT_TRUE(ubot_error_is_transport(UBOT_ERR_CRC));
  EXPECT_TRUE(ubot_error_is_transport(UBOT_ERR_FRAMING));
  EXPECT_TRUE(ubot_error_is_transport(UBOT_ERR_TOO_LONG));
  EXPECT_TRUE(ubot_error_is_transport(UBOT_ERR_TOO_SHORT));
  EXPECT_FALSE(ubot_error_is_transport(UBOT_ERR_NONE));
  EXPECT_FALSE(ubot_error_is_transport(UBOT_ERR_RANGE));
  EXPECT_FALSE(ubot_error_is_transport(UBOT_ERR_BAD_LENGTH));
  EXPECT_FALSE(ubot_error_is_transport(200));
}

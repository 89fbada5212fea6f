/* test_firmware.cpp - host unit tests of the firmware logic (GoogleTest).
 * Runs the real protocol/synth/safety/settings modules against hal_host. */
#include <gtest/gtest.h>
#include <math.h>
#include <string.h>
#include <random>
#include <vector>
#include "app.h"
#include "bytes.h"
#include "cobs.h"
#include "command.h"
#include "config.h"
#include "crc16.h"
#include "frame.h"
#include "hal.h"
#include "hal_host.h"
#include "protocol_defs.h"
#include "safety.h"
#include "settings.h"
#include "sine_table.h"
#include "static_checks.h"
#include "synth.h"
#include "wire.h"

namespace {

const double kPi = 3.14159265358979323846;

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
  void run_ms(uint32_t ms)
  {
    for (uint32_t i = 0; i < ms; i++) {
      hal_host_ticks(UBOT_SYNTH_RATE_HZ / 1000);
      app_poll();
    }
  }
  std::vector<wire_reply> send_raw(const std::vector<uint8_t> &bytes)
  {
    hal_host_rx(bytes.data(), bytes.size());
    for (int i = 0; i < 100 && hal_host_rx_pending(); i++) app_poll();
    app_poll();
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
  wire_reply set_field(double alpha, double gamma, double f_hz, double amp)
  {
    std::vector<uint8_t> p;
    wire_put32(&p, (uint32_t)(int32_t)lround(alpha * 1e6));
    wire_put32(&p, (uint32_t)(int32_t)lround(gamma * 1e6));
    wire_put32(&p, (uint32_t)(int32_t)lround(f_hz * 1000));
    wire_put16(&p, (uint16_t)lround(amp * 32768));
    return request(UBOT_MSG_SET_FIELD, p);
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

bool is_ack(const wire_reply &r) { return r.type == UBOT_REPLY_ACK; }
uint8_t nak_error(const wire_reply &r) { return r.type == UBOT_REPLY_NAK && r.payload.size() == 4 ? r.payload[1] : 0xFF; }

/* eq. 1 of the paper, unit amplitude. */
void eq1(double alpha, double gamma, double theta, double b[3])
{
  b[0] = cos(gamma) * cos(alpha) * cos(theta) + sin(alpha) * sin(theta);
  b[1] = -cos(gamma) * sin(alpha) * cos(theta) + cos(alpha) * sin(theta);
  b[2] = sin(gamma) * cos(theta);
}

}  // namespace

TEST(Crc16, CheckValue)
{
  const uint8_t s[] = "123456789";
  EXPECT_EQ(crc16_compute(s, 9), 0x29B1);
}

TEST(Cobs, RoundTripAndStrictness)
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
  }
  const uint8_t bad1[] = {3, 1};       /* truncated block */
  const uint8_t bad2[] = {2, 0, 1};    /* zero inside */
  uint8_t dec[8];
  EXPECT_EQ(cobs_decode(bad1, 2, dec), -1);
  EXPECT_EQ(cobs_decode(bad2, 3, dec), -1);
}

TEST(Synth, SineTableMatchesLibm)
{
  for (unsigned i = 0; i < UBOT_SINE_TABLE_ENTRIES; i++) {
    double want = 32767.0 * sin(2 * kPi * (i + 0.5) / UBOT_SINE_TABLE_SIZE);
    ASSERT_LE(fabs(sine_table[i] - want), 0.5 + 1e-9) << i;
  }
}

TEST(Synth, ProductTermIsExact)
{
  std::mt19937 rng(2);
  for (int t = 0; t < 100000; t++) {
    int16_t a = (int16_t)((int)(rng() % 4097) - 2048);
    int16_t b = (int16_t)rng();
    int64_t exact = (int64_t)a * b - (int64_t)(uint8_t)a * (uint8_t)b;
    ASSERT_EQ(exact % 256, 0);
    ASSERT_EQ(synth_term(a, b), exact / 256);
  }
}

TEST(Synth, FrequencyExactness)
{
  const int32_t fs[] = {1, 100, 1000, 5000, 12345, 50000, 250000, -7000};
  for (int32_t f : fs) {
    double ideal = (double)f / 1000.0 * 4294967296.0 / UBOT_SYNTH_RATE_HZ;
    double got = (double)(int32_t)synth_increment_for_mhz(f);
    EXPECT_LE(fabs(got - ideal), 0.5) << f;
    if (llabs(f) >= 100) {
      EXPECT_LT(fabs(got - ideal) / fabs(ideal), 1e-5) << f;
    }
  }
}

TEST(Synth, FollowsEq1OverFullRotation)
{
  struct Case { double a, g, f, amp; } cases[] = {
    {0.0, 0.0, 5.0, 0.5}, {0.7, 0.3, 10.0, 0.8}, {-2.0, 1.2, 3.0, 0.25}, {3.0, -0.9, -8.0, 0.6}};
  for (const Case &c : cases) {
    Device d;
    ASSERT_TRUE(is_ack(d.set_limits(UBOT_DUTY_ABS_MAX_Q15, 500, 32767, 50000, 0)));
    ASSERT_TRUE(is_ack(d.set_field(c.a, c.g, c.f, c.amp)));
    d.run_ms(20);
    ASSERT_EQ(synth_amplitude_now_q15(), (uint16_t)lround(c.amp * 32768));
    unsigned n = (unsigned)(UBOT_SYNTH_RATE_HZ / fabs(c.f)) + 1;
    double worst = 0;
    for (unsigned i = 0; i < n; i++) {
      hal_host_ticks(1);
      double theta = (double)synth_phase / 4294967296.0 * 2 * kPi;
      double b[3];
      eq1(c.a, c.g, theta, b);
      for (int a = 0; a < 3; a++) {
        double want = c.amp * b[a] * UBOT_PWM_PERIOD_COUNTS * (32767.0 / 32768.0);
        worst = fmax(worst, fabs(hal_host_axis(a) - want));
      }
    }
    /* Table phase step pi/1024 at this amplitude, plus 2 counts of rounding. */
    double tol = c.amp * UBOT_PWM_PERIOD_COUNTS * kPi / UBOT_SINE_TABLE_SIZE + 2.0;
    EXPECT_LE(worst, tol) << c.a << " " << c.g;
  }
}

TEST(Synth, NoPhaseJumpOnParameterChange)
{
  Device d;
  ASSERT_TRUE(is_ack(d.set_field(0.1, 0.2, 7.0, 0.5)));
  d.run_ms(5);
  uint32_t inc = synth_increment_for_mhz(7000);
  uint32_t before = synth_phase;
  ASSERT_TRUE(is_ack(d.set_field(1.1, -0.4, 7.0, 0.3)));
  EXPECT_EQ(synth_phase, before);
  hal_host_ticks(1);
  EXPECT_EQ(synth_phase, before + inc);
  ASSERT_TRUE(is_ack(d.set_field(1.1, -0.4, 9.0, 0.3)));
  uint32_t p2 = synth_phase;
  hal_host_ticks(1);
  EXPECT_EQ(synth_phase, p2 + synth_increment_for_mhz(9000));
}

TEST(Synth, AmplitudeIsSlewLimited)
{
  Device d;
  ASSERT_TRUE(is_ack(d.set_limits(UBOT_DUTY_LIMIT_DEFAULT_Q15, 500, 100, 50000, 0)));
  ASSERT_TRUE(is_ack(d.set_field(0, 0, 1.0, 1.0)));
  uint16_t prev = synth_amplitude_now_q15();
  EXPECT_LE(prev, 100);
  for (int ms = 0; ms < 400; ms++) {
    d.run_ms(1);
    uint16_t now = synth_amplitude_now_q15();
    ASSERT_LE(now - prev, 100);
    prev = now;
  }
  EXPECT_EQ(prev, 32768);
  /* OFF is immediate. */
  ASSERT_TRUE(is_ack(d.request(UBOT_MSG_OFF)));
  EXPECT_EQ(synth_amplitude_now_q15(), 0);
  EXPECT_FALSE(hal_coils_enabled());
}

TEST(Synth, DutyLimitHoldsForAnyCommand)
{
  std::mt19937 rng(3);
  for (int t = 0; t < 60; t++) {
    Device d;
    uint16_t lim = (uint16_t)(rng() % (UBOT_DUTY_ABS_MAX_Q15 + 1));
    ASSERT_TRUE(is_ack(d.set_limits(lim, 500, 32767, 250000, 0)));
    ASSERT_TRUE(is_ack(d.set_cal((uint16_t)(rng() % 32769), (uint16_t)(rng() % 32769), (uint16_t)(rng() % 32769), 0, 0)));
    double a = (rng() % 10000) / 1000.0 - 5, g = (rng() % 10000) / 1000.0 - 5;
    ASSERT_TRUE(is_ack(d.set_field(a, g, 250.0 * ((rng() % 2000) / 1000.0 - 1), 1.0)));
    d.run_ms(400);
    int16_t lim_counts = (int16_t)(((uint32_t)lim * UBOT_PWM_PERIOD_COUNTS) >> 15);
    for (int i = 0; i < 2000; i++) {
      hal_host_ticks(1);
      for (int ax = 0; ax < 3; ax++) ASSERT_LE(abs(hal_host_axis(ax)), lim_counts);
    }
  }
}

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
  r = d.request(UBOT_MSG_STATUS);
  ASSERT_TRUE(is_ack(r));
  EXPECT_EQ(r.payload.size(), (size_t)UBOT_ACK_HEADER_BYTES + UBOT_BODY_TELEMETRY_BYTES);
  r = d.request(UBOT_MSG_GET_CONFIG);
  ASSERT_TRUE(is_ack(r));
  EXPECT_EQ(r.payload.size(), (size_t)UBOT_ACK_HEADER_BYTES + UBOT_BODY_CONFIG_BYTES);
  EXPECT_EQ(bytes_get_u16(&r.payload[3]), UBOT_DUTY_LIMIT_DEFAULT_Q15);
}

TEST(Protocol, EveryBadFrameGetsOneNak)
{
  Device d;
  /* wrong length for every request type */
  const uint8_t types[] = {UBOT_MSG_PING, UBOT_MSG_SET_FIELD, UBOT_MSG_OFF, UBOT_MSG_STATUS, UBOT_MSG_SET_LIMITS,
                           UBOT_MSG_GET_CONFIG, UBOT_MSG_SET_CALIBRATION, UBOT_MSG_LOAD_DEFAULTS,
                           UBOT_MSG_CLEAR_ERRORS};
  for (uint8_t t : types) {
    std::vector<uint8_t> p(20, 1);
    EXPECT_EQ(nak_error(d.request(t, p)), UBOT_ERR_BAD_LENGTH) << (int)t;
  }
  EXPECT_EQ(nak_error(d.request(0x55)), UBOT_ERR_UNKNOWN_MSG);
  /* bad CRC */
  std::vector<uint8_t> f = wire_frame(UBOT_MSG_PING, 9, {});
  f[1] ^= 0x10;
  if (f[1] == 0) f[1] = 0x33;
  auto r = d.send_raw(f);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(nak_error(r[0]), UBOT_ERR_CRC);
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
  EXPECT_EQ(command_bad_requests, 10);
}

TEST(Safety, BootsOffAndCommandWatchdogTrips)
{
  Device d;
  EXPECT_FALSE(hal_coils_enabled());
  EXPECT_EQ(safety_state(), UBOT_STATE_OFF);
  ASSERT_TRUE(is_ack(d.set_field(0.2, 0.1, 5.0, 0.5)));
  EXPECT_TRUE(hal_coils_enabled());
  d.run_ms(400);
  EXPECT_TRUE(hal_coils_enabled());
  ASSERT_TRUE(is_ack(d.request(UBOT_MSG_PING))); /* any valid frame feeds it */
  d.run_ms(450);
  EXPECT_TRUE(hal_coils_enabled());
  d.run_ms(100);
  EXPECT_FALSE(hal_coils_enabled());
  EXPECT_EQ(safety_state(), UBOT_STATE_OFF);
  EXPECT_EQ(safety_watchdog_trips(), 1);
  EXPECT_EQ(synth_amplitude_now_q15(), 0);
  hal_host_ticks(2);
  for (int a = 0; a < 3; a++) EXPECT_EQ(hal_host_axis(a), 0);
  wire_reply r = d.request(UBOT_MSG_STATUS);
  EXPECT_TRUE(r.payload[2] & UBOT_FLAG_WATCHDOG_TRIPPED);
}

TEST(Safety, GarbageDoesNotFeedWatchdogNorMoveCoils)
{
  Device d;
  ASSERT_TRUE(is_ack(d.set_field(0.2, 0.1, 5.0, 0.5)));
  std::mt19937 rng(5);
  for (int ms = 0; ms < 700; ms++) {
    std::vector<uint8_t> junk(8);
    for (auto &b : junk) b = (uint8_t)rng();
    d.send_raw(junk);
    d.run_ms(1);
  }
  EXPECT_FALSE(hal_coils_enabled());
}

TEST(Settings, PersistAndCorruption)
{
  {
    Device d;
    EXPECT_EQ(settings_source(), 1);
    ASSERT_TRUE(is_ack(d.set_limits(20000, 300, 50, 20000, 1)));
    ASSERT_TRUE(is_ack(d.set_cal(30000, 20000, 10000, 0x30, 1)));
  }
  {
    Device d(true);
    EXPECT_EQ(settings_source(), 0);
    EXPECT_EQ(settings.duty_limit_q15, 20000);
    EXPECT_EQ(settings.watchdog_ms, 300);
    EXPECT_EQ(settings.gain_q15[2], 10000);
    EXPECT_EQ(settings.polarity, 0x30);
  }
  hal_host_eeprom()[7] ^= 0x01; /* flip one bit */
  {
    Device d(true);
    EXPECT_EQ(settings_source(), 1);
    EXPECT_EQ(settings.duty_limit_q15, UBOT_DUTY_LIMIT_DEFAULT_Q15);
  }
  {
    Device d;
    hal_host_eeprom_fail(true);
    EXPECT_EQ(nak_error(d.set_limits(20000, 300, 50, 20000, 1)), UBOT_ERR_EEPROM);
    hal_host_eeprom_fail(false);
    EXPECT_TRUE(is_ack(d.set_limits(20000, 300, 50, 20000, 1)));
    wire_reply r = d.request(UBOT_MSG_LOAD_DEFAULTS, {1});
    ASSERT_TRUE(is_ack(r));
    EXPECT_EQ(bytes_get_u16(&r.payload[3]), UBOT_DUTY_LIMIT_DEFAULT_Q15);
  }
}

TEST(Safety, WatchdogResetIsReported)
{
  Device d(false, UBOT_RESET_WATCHDOG);
  wire_reply r = d.request(UBOT_MSG_PING);
  EXPECT_TRUE(r.payload[2] & UBOT_FLAG_HW_WATCHDOG_RESET);
  EXPECT_FALSE(hal_coils_enabled());
}

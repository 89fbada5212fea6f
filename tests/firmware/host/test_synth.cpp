/* test_synth.cpp - the field synthesis: sine table, the ISR's C model, eq. 1
 * over a rotation, phase continuity, slew and the duty limit. */
#include <gtest/gtest.h>
#include <math.h>
#include <random>
#include "device.h"
#include "sine_table.h"
#include "synth.h"

namespace {

const double kPi = 3.14159265358979323846;

/* eq. 1 of the paper, unit amplitude. */
void eq1(double alpha, double gamma, double theta, double b[3])
{
  b[0] = cos(gamma) * cos(alpha) * cos(theta) + sin(alpha) * sin(theta);
  b[1] = -cos(gamma) * sin(alpha) * cos(theta) + cos(alpha) * sin(theta);
  b[2] = sin(gamma) * cos(theta);
}

}  // namespace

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
  d.send_now(wire_frame(UBOT_MSG_SET_FIELD, 50, Device::field_payload(1.1, -0.4, 7.0, 0.3)));
  EXPECT_EQ(synth_phase, before);
  hal_host_ticks(1);
  EXPECT_EQ(synth_phase, before + inc);
  d.send_now(wire_frame(UBOT_MSG_SET_FIELD, 51, Device::field_payload(1.1, -0.4, 9.0, 0.3)));
  uint32_t p2 = synth_phase;
  hal_host_ticks(1);
  EXPECT_EQ(synth_phase, p2 + synth_increment_for_mhz(9000));
  auto r = d.replies();
  ASSERT_EQ(r.size(), 2u);
  EXPECT_TRUE(is_ack(r[0]) && is_ack(r[1]));
}

TEST(Synth, AmplitudeIsSlewLimited)
{
  Device d;
  ASSERT_TRUE(is_ack(d.set_limits(UBOT_DUTY_LIMIT_DEFAULT_Q15, 500, 100, 50000, 0)));
  d.send_now(wire_frame(UBOT_MSG_SET_FIELD, 50, Device::field_payload(0, 0, 1.0, 1.0)));
  ASSERT_TRUE(is_ack(d.replies().at(0)));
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

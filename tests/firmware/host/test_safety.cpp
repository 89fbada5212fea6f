/* test_safety.cpp - boot state, the command watchdog (what feeds it and when
 * it trips), EEPROM settings, the reset cause. */
#include <gtest/gtest.h>
#include <random>
#include <vector>
#include "bytes.h"
#include "device.h"
#include "safety.h"
#include "settings.h"
#include "synth.h"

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

/* issue 13, item 10: a host stuck resending a refused request does not keep
 * the field on; only accepted requests feed the watchdog. */
TEST(Safety, RefusedRequestsDoNotFeedTheWatchdog)
{
  Device d;
  ASSERT_TRUE(is_ack(d.set_field(0.2, 0.1, 5.0, 0.5)));
  for (int i = 0; i < 20; i++) { /* 1 s of out-of-range SET_FIELDs every 50 ms */
    d.run_ms(50);
    EXPECT_EQ(nak_error(d.set_field(0.2, 0.1, 80.0, 0.5)), UBOT_ERR_RANGE);
  }
  EXPECT_FALSE(hal_coils_enabled());
  EXPECT_EQ(safety_watchdog_trips(), 1);
}

TEST(Safety, PingIsAHeartbeat)
{
  Device d;
  ASSERT_TRUE(is_ack(d.set_field(0.2, 0.1, 5.0, 0.5)));
  for (int i = 0; i < 20; i++) {
    d.run_ms(100);
    ASSERT_TRUE(is_ack(d.request(UBOT_MSG_PING)));
  }
  EXPECT_TRUE(hal_coils_enabled());
  EXPECT_EQ(safety_watchdog_trips(), 0);
}

/* issue 13, item 11: the coils go off watchdog_ms after the request arrived,
 * on the tick (was: 501 ms and more), also when the main loop reads it late. */
TEST(Safety, WatchdogTripsOnTheTickOfItsDeadline)
{
  const uint16_t wd_ms[] = {20, 500, 1234};
  for (uint16_t wd : wd_ms) {
    Device d;
    ASSERT_TRUE(is_ack(d.set_limits(UBOT_DUTY_LIMIT_DEFAULT_Q15, wd, 1000, 50000, 0)));
    d.run_ticks(3);
    const uint32_t w = (uint32_t)wd * UBOT_TICKS_PER_MS;
    for (uint32_t late : {0u, 7u, 300u}) { /* ticks between arrival and the main loop reading it */
      if (late + 1 >= w) continue;
      std::vector<uint8_t> f = wire_frame(UBOT_MSG_SET_FIELD, 7, Device::field_payload(0.2, 0.1, 5.0, 0.5));
      hal_host_rx(f.data(), f.size()); /* arrives now */
      hal_host_ticks(late);
      app_poll();
      ASSERT_TRUE(hal_coils_enabled());
      d.run_ticks(w - late - 1);
      EXPECT_TRUE(hal_coils_enabled()) << wd << " " << late;
      d.run_ticks(1);
      EXPECT_FALSE(hal_coils_enabled()) << wd << " " << late;
      d.replies();
    }
  }
}

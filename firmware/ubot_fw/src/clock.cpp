/* clock.cpp - see clock.h. */
#include "clock.h"
#include "config.h"
#include "hal.h"

static uint16_t hal_last;
static uint32_t ticks;
static uint32_t poll_ticks;
static uint16_t tick_rem;
static uint32_t now_ms;

void clock_init(void)
{
  hal_last = hal_ticks();
  ticks = hal_last; /* the low bits stay those of hal_ticks() (arrival stamps) */
  poll_ticks = ticks;
  tick_rem = 0;
  now_ms = 0;
}

uint32_t clock_ticks(void)
{
  uint16_t t = hal_ticks();
  ticks += (uint16_t)(t - hal_last);
  hal_last = t;
  return ticks;
}

uint16_t clock_poll(void)
{
  uint32_t t = clock_ticks();
  /* < 2^16 ticks since the last pass (the AVR watchdog resets a loop stuck
   * for 250 ms); split to avoid overflowing the sum. */
  uint16_t d = (uint16_t)(t - poll_ticks);
  poll_ticks = t;
  uint16_t ms = (uint16_t)(d / UBOT_TICKS_PER_MS);
  uint16_t rem = (uint16_t)(tick_rem + d % UBOT_TICKS_PER_MS);
  ms = (uint16_t)(ms + rem / UBOT_TICKS_PER_MS);
  tick_rem = (uint16_t)(rem % UBOT_TICKS_PER_MS);
  now_ms += ms;
  return ms;
}

uint32_t clock_ms(void) { return now_ms; }

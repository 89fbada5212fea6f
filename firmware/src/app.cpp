/* app.cpp - see app.h. */
#include "app.h"
#include "command.h"
#include "config.h"
#include "frame.h"
#include "hal.h"
#include "safety.h"
#include "settings.h"
#include "synth.h"

#define TICKS_PER_MS (UBOT_SYNTH_RATE_HZ / 1000u)
/* Bytes handled per iteration before the clock and watchdog are serviced. */
#define APP_BYTES_PER_POLL 32

static uint16_t last_ticks;
static uint16_t tick_rem;
static uint32_t now_ms;

uint32_t app_now_ms(void) { return now_ms; }

void app_init(void)
{
  synth_init();
  settings_load();
  frame_init();
  command_init();
  safety_init(hal_reset_cause());
  command_apply_settings();
  synth_service(0);
  now_ms = 0;
  tick_rem = 0;
  last_ticks = hal_ticks();
  hal_synth_start();
}

static uint16_t app_clock(void)
{
  uint16_t t = hal_ticks();
  uint16_t d = (uint16_t)(t - last_ticks);
  last_ticks = t;
  /* d < 2^16 ticks; split to avoid overflowing the sum. */
  uint16_t ms = (uint16_t)(d / TICKS_PER_MS);
  uint16_t rem = (uint16_t)(tick_rem + d % TICKS_PER_MS);
  ms = (uint16_t)(ms + rem / TICKS_PER_MS);
  tick_rem = (uint16_t)(rem % TICKS_PER_MS);
  now_ms += ms;
  return ms;
}

void app_poll(void)
{
  for (uint8_t i = 0; i < APP_BYTES_PER_POLL; i++) {
    int16_t b = hal_uart_read();
    if (b < 0) break;
    frame_feed((uint8_t)b);
  }
  uint16_t ms = app_clock();
  safety_poll(now_ms);
  synth_service(ms);
  /* Kick the AVR watchdog once per millisecond of progress: proves that the
   * clock, the safety check and the slew all ran (a stuck clock also resets). */
  if (ms) hal_watchdog_kick();
}

/* app.cpp - see app.h. */
#include "app.h"
#include "clock.h"
#include "errors.h"
#include "hal.h"
#include "protocol.h"
#include "report.h"
#include "safety.h"
#include "settings.h"
#include "synth.h"

void app_init(void)
{
  synth_init();
  settings_load();
  clock_init();
  errors_clear();
  protocol_init();
  report_init();
  safety_init(hal_reset_cause());
  settings_apply();
  synth_service(0);
  hal_synth_start();
}

void app_poll(void)
{
  protocol_poll();
  uint16_t ms = clock_poll();
  safety_poll(clock_ticks());
  synth_service(ms);
  /* Kick the AVR watchdog once per millisecond of progress: proves that the
   * clock, the safety check and the slew all ran (a stuck clock also resets). */
  if (ms) hal_watchdog_kick();
}

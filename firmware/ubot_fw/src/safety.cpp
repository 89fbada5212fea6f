/* safety.cpp - see safety.h. */
#include "safety.h"
#include "config.h"
#include "hal.h"
#include "synth.h"
#include "settings.h"
#include "wire/protocol_defs.h"

static struct {
  uint8_t state;
  bool tripped;
  uint16_t trips;
  uint8_t reset_cause;
  uint32_t fed_tick;
} sf;

void safety_init(uint8_t reset_cause)
{
  sf.state = UBOT_STATE_OFF;
  sf.tripped = false;
  sf.trips = 0;
  sf.reset_cause = reset_cause;
  sf.fed_tick = 0;
  hal_coils_enable(false);
}

void safety_feed(uint32_t tick) { sf.fed_tick = tick; }

void safety_run(void)
{
  sf.tripped = false;
  sf.state = UBOT_STATE_RUNNING;
  hal_coils_enable(true);
}

void safety_off(void)
{
  hal_coils_enable(false);
  synth_off();
  sf.state = UBOT_STATE_OFF;
}

void safety_poll(uint32_t tick)
{
  /* Off on the tick that completes watchdog_ms since the request's arrival
   * tick (plus the time from that tick to this check, a fraction of a tick
   * in an idle loop): between watchdog_ms - 1 tick and watchdog_ms after it. */
  if (sf.state == UBOT_STATE_RUNNING &&
      (uint32_t)(tick - sf.fed_tick) >= (uint32_t)settings.watchdog_ms * UBOT_TICKS_PER_MS) {
    safety_off();
    sf.tripped = true;
    sf.trips++;
  }
}

uint8_t safety_state(void) { return sf.state; }

uint8_t safety_flags(void)
{
  uint8_t f = 0;
  if (settings_source()) f |= UBOT_FLAG_SETTINGS_DEFAULTS;
  if (sf.tripped) f |= UBOT_FLAG_WATCHDOG_TRIPPED;
  if (synth_slewing()) f |= UBOT_FLAG_SLEWING;
  if (synth_limited() && sf.state == UBOT_STATE_RUNNING) f |= UBOT_FLAG_DUTY_LIMITED;
  if (sf.reset_cause == UBOT_RESET_WATCHDOG) f |= UBOT_FLAG_HW_WATCHDOG_RESET;
  return f;
}

uint16_t safety_watchdog_trips(void) { return sf.trips; }
uint8_t safety_reset_cause(void) { return sf.reset_cause; }
void safety_clear_errors(void) { sf.trips = 0; sf.tripped = false; }

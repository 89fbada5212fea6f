/* safety.cpp - see safety.h. */
#include "safety.h"
#include "hal.h"
#include "synth.h"
#include "settings.h"
#include "protocol_defs.h"

static struct {
  uint8_t state;
  bool tripped;
  uint16_t trips;
  uint8_t reset_cause;
  uint32_t last_frame_ms;
} sf;

void safety_init(uint8_t reset_cause)
{
  sf.state = UBOT_STATE_OFF;
  sf.tripped = false;
  sf.trips = 0;
  sf.reset_cause = reset_cause;
  sf.last_frame_ms = 0;
  hal_coils_enable(false);
}

void safety_frame_ok(uint32_t now_ms) { sf.last_frame_ms = now_ms; }

void safety_run(uint32_t now_ms)
{
  sf.last_frame_ms = now_ms;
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

void safety_poll(uint32_t now_ms)
{
  if (sf.state == UBOT_STATE_RUNNING && (uint32_t)(now_ms - sf.last_frame_ms) > settings.watchdog_ms) {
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

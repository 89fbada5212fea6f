/* settings.cpp - EEPROM record: magic u16, version u8, length u8, the
 * settings bytes, crc16 over all of it. */
#include <stddef.h>
#include <string.h>
#include "settings.h"
#include "config.h"
#include "wire/crc16.h"
#include "hal.h"
#include "wire/protocol_defs.h"
#include "synth.h"

settings_t settings;
static uint8_t source = 1;

typedef struct {
  uint16_t magic;
  uint8_t version;
  uint8_t length;
  settings_t body;
  uint16_t crc;
} settings_record_t;

void settings_defaults(settings_t *s)
{
  s->duty_limit_q15 = UBOT_DUTY_LIMIT_DEFAULT_Q15;
  s->watchdog_ms = UBOT_CMD_WATCHDOG_DEFAULT_MS;
  s->slew_q15_per_ms = UBOT_SLEW_DEFAULT_Q15_PER_MS;
  s->f_max_mhz = UBOT_F_MAX_DEFAULT_MHZ;
  s->gain_q15[0] = s->gain_q15[1] = s->gain_q15[2] = UBOT_GAIN_DEFAULT_Q15;
  s->polarity = UBOT_POLARITY_DEFAULT;
}

bool settings_valid(const settings_t *s)
{
  if (s->duty_limit_q15 > UBOT_DUTY_ABS_MAX_Q15) return false;
  if (s->watchdog_ms < UBOT_WATCHDOG_MIN_MS || s->watchdog_ms > UBOT_WATCHDOG_MAX_MS) return false;
  if (s->slew_q15_per_ms < UBOT_SLEW_MIN_Q15_PER_MS) return false;
  if (s->f_max_mhz > (uint32_t)UBOT_F_MAX_ABS_MHZ) return false;
  for (uint8_t a = 0; a < 3; a++) {
    if (s->gain_q15[a] > UBOT_GAIN_MAX_Q15) return false;
  }
  if (!synth_polarity_valid(s->polarity)) return false;
  return true;
}

static uint16_t record_crc(const settings_record_t *r)
{
  return crc16_compute((const uint8_t *)r, (uint8_t)offsetof(settings_record_t, crc));
}

bool settings_load(void)
{
  settings_record_t r;
  hal_eeprom_read(UBOT_SETTINGS_EEPROM_ADDR, &r, sizeof r);
  bool ok = r.magic == UBOT_SETTINGS_MAGIC && r.version == UBOT_SETTINGS_VERSION &&
            r.length == sizeof(settings_t) && r.crc == record_crc(&r) && settings_valid(&r.body);
  if (ok) {
    settings = r.body;
    source = 0;
  } else {
    settings_defaults(&settings);
    source = 1;
  }
  return ok;
}

bool settings_save(void)
{
  settings_record_t r;
  memset(&r, 0, sizeof r);
  r.magic = UBOT_SETTINGS_MAGIC;
  r.version = UBOT_SETTINGS_VERSION;
  r.length = sizeof(settings_t);
  r.body = settings;
  r.crc = record_crc(&r);
  hal_eeprom_write(UBOT_SETTINGS_EEPROM_ADDR, &r, sizeof r);
  settings_record_t back;
  hal_eeprom_read(UBOT_SETTINGS_EEPROM_ADDR, &back, sizeof back);
  bool ok = memcmp(&r, &back, sizeof r) == 0;
  if (ok) source = 0;
  return ok;
}

void settings_apply(void)
{
  synth_set_limit(settings.duty_limit_q15);
  synth_set_slew(settings.slew_q15_per_ms);
  (void)synth_set_gains(settings.gain_q15, settings.polarity);
}

uint8_t settings_source(void) { return source; }

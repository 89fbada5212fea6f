/* settings.h - limits and calibration, persisted in EEPROM with a version
 * and a CRC-16. A missing or corrupt record loads the defaults. */
#ifndef UBOT_SETTINGS_H
#define UBOT_SETTINGS_H
#include <stdint.h>
#include <stdbool.h>

typedef struct {
  uint16_t duty_limit_q15;
  uint16_t watchdog_ms;
  uint16_t slew_q15_per_ms;
  uint32_t f_max_mhz;
  uint16_t gain_q15[3];
  uint8_t polarity;
} settings_t;

extern settings_t settings;

void settings_defaults(settings_t *s);
/* True when every field is inside its documented range. */
bool settings_valid(const settings_t *s);
/* Load from EEPROM; returns true if the stored record was valid. */
bool settings_load(void);
/* Write the current settings to EEPROM and read them back. */
bool settings_save(void);
/* Hand the current limits and calibration to the synthesis. */
void settings_apply(void);
/* 0 = loaded from EEPROM, 1 = defaults (no valid record). */
uint8_t settings_source(void);

#endif

/* command.cpp - see command.h and docs/protocol.md ("Requests"). */
#include "command.h"
#include "wire/bytes.h"
#include "errors.h"
#include "wire/protocol_defs.h"
#include "safety.h"
#include "settings.h"
#include "synth.h"

/* SET_LIMITS, SET_CALIBRATION and LOAD_DEFAULTS: validate a whole new
 * settings block, apply it, and store it if asked. */
static uint8_t commit_settings(const settings_t *s, uint8_t persist)
{
  if (!settings_valid(s) || persist > 1) {
    return UBOT_ERR_RANGE;
  }
  settings = *s;
  settings_apply();
  synth_service(0);
  if (persist && !settings_save()) {
    return UBOT_ERR_EEPROM;
  }
  return UBOT_ERR_NONE;
}

static bool in_range_i32(int32_t v, int32_t max_abs) { return v >= -max_abs && v <= max_abs; }

static uint8_t set_field(const uint8_t *p)
{
  int32_t alpha = (int32_t)bytes_get_u32(p);
  int32_t gamma = (int32_t)bytes_get_u32(p + 4);
  int32_t f = (int32_t)bytes_get_u32(p + 8);
  uint16_t amp = bytes_get_u16(p + 12);
  if (!in_range_i32(alpha, UBOT_ANGLE_MAX_URAD) || !in_range_i32(gamma, UBOT_ANGLE_MAX_URAD) ||
      !in_range_i32(f, (int32_t)settings.f_max_mhz) || amp > UBOT_AMPLITUDE_MAX_Q15) {
    return UBOT_ERR_RANGE;
  }
  synth_set_field(alpha, gamma, f, amp);
  safety_run();
  /* Publish now, with the first slew step, so that the field starts at the
   * next tick instead of the next millisecond (command-to-duty latency);
   * later steps follow the 1 ms clock. */
  synth_service(1);
  return UBOT_ERR_NONE;
}

static uint8_t set_limits(const uint8_t *p)
{
  settings_t s = settings;
  s.duty_limit_q15 = bytes_get_u16(p);
  s.watchdog_ms = bytes_get_u16(p + 2);
  s.slew_q15_per_ms = bytes_get_u16(p + 4);
  s.f_max_mhz = bytes_get_u32(p + 6);
  return commit_settings(&s, p[10]);
}

static uint8_t set_calibration(const uint8_t *p)
{
  settings_t s = settings;
  s.gain_q15[0] = bytes_get_u16(p);
  s.gain_q15[1] = bytes_get_u16(p + 2);
  s.gain_q15[2] = bytes_get_u16(p + 4);
  s.polarity = p[6];
  return commit_settings(&s, p[7]);
}

static uint8_t load_defaults(const uint8_t *p)
{
  settings_t s;
  settings_defaults(&s);
  return commit_settings(&s, p[0]);
}

/* Payload bytes of a request type (UBOT_REQUEST_TABLE), 0xFF if unknown. */
static uint8_t expected_size(uint8_t type)
{
  switch (type) {
#define UBOT_X_SIZE_CASE(name, code, layout, size, body, fields) case code: return size;
    UBOT_REQUEST_TABLE(UBOT_X_SIZE_CASE)
#undef UBOT_X_SIZE_CASE
    default: return 0xFF;
  }
}

uint8_t command_execute(uint8_t type, const uint8_t *p, uint8_t n)
{
  uint8_t want = expected_size(type);
  if (want == 0xFF) return UBOT_ERR_UNKNOWN_MSG;
  if (n != want) return UBOT_ERR_BAD_LENGTH;
  switch (type) {
    case UBOT_MSG_SET_FIELD: return set_field(p);
    case UBOT_MSG_OFF: safety_off(); return UBOT_ERR_NONE;
    case UBOT_MSG_SET_LIMITS: return set_limits(p);
    case UBOT_MSG_SET_CALIBRATION: return set_calibration(p);
    case UBOT_MSG_LOAD_DEFAULTS: return load_defaults(p);
    case UBOT_MSG_CLEAR_ERRORS:
      errors_clear();
      safety_clear_errors();
      return UBOT_ERR_NONE;
    default: return UBOT_ERR_NONE; /* PING, STATUS, GET_CONFIG: the reply is the whole answer */
  }
}

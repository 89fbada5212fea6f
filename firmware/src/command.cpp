/* command.cpp - see command.h and docs/protocol.md. */
#include "command.h"
#include "app.h"
#include "bytes.h"
#include "config.h"
#include "frame.h"
#include "hal.h"
#include "pins.h"
#include "protocol_defs.h"
#include "safety.h"
#include "settings.h"
#include "synth.h"

uint16_t command_bad_requests;

void command_init(void) { command_bad_requests = 0; }

void command_nak(uint8_t type, uint8_t seq, uint8_t error)
{
  uint8_t p[UBOT_NAK_BYTES];
  p[0] = type;
  p[1] = error;
  p[2] = safety_state();
  p[3] = safety_flags();
  frame_send(UBOT_REPLY_NAK, seq, p, sizeof p);
}

static void reject(uint8_t type, uint8_t seq, uint8_t error)
{
  command_bad_requests++;
  command_nak(type, seq, error);
}

static uint8_t *put_version(uint8_t *q)
{
  q = bytes_put_u8(q, UBOT_FW_VERSION_MAJOR);
  q = bytes_put_u8(q, UBOT_FW_VERSION_MINOR);
  q = bytes_put_u8(q, UBOT_FW_VERSION_PATCH);
  q = bytes_put_u8(q, UBOT_PROTOCOL_VERSION);
  q = bytes_put_u32(q, app_now_ms());
  q = bytes_put_u32(q, UBOT_BAUD);
  return q;
}

static uint8_t *put_telemetry(uint8_t *q)
{
  q = bytes_put_u32(q, app_now_ms());
  q = bytes_put_u32(q, synth_phase_read());
  for (uint8_t c = 0; c < UBOT_COIL_COUNT; c++) {
    q = bytes_put_u16(q, (uint16_t)hal_coil_duty_q15(c));
  }
  q = bytes_put_u16(q, frame_errors.crc);
  q = bytes_put_u16(q, frame_errors.framing);
  q = bytes_put_u16(q, frame_errors.too_long);
  q = bytes_put_u16(q, hal_uart_overruns());
  q = bytes_put_u16(q, command_bad_requests);
  q = bytes_put_u16(q, safety_watchdog_trips());
  q = bytes_put_u16(q, synth_amplitude_now_q15());
  q = bytes_put_u16(q, synth_amplitude_target_q15());
  q = bytes_put_u32(q, (uint32_t)synth_frequency_mhz());
  q = bytes_put_u8(q, safety_reset_cause());
  return q;
}

static uint8_t *put_config(uint8_t *q)
{
  q = bytes_put_u16(q, settings.duty_limit_q15);
  q = bytes_put_u16(q, settings.watchdog_ms);
  q = bytes_put_u16(q, settings.slew_q15_per_ms);
  q = bytes_put_u32(q, settings.f_max_mhz);
  for (uint8_t a = 0; a < 3; a++) q = bytes_put_u16(q, settings.gain_q15[a]);
  q = bytes_put_u8(q, settings.polarity);
  q = bytes_put_u16(q, UBOT_DUTY_ABS_MAX_Q15);
  q = bytes_put_u16(q, (uint16_t)UBOT_SYNTH_RATE_HZ);
  q = bytes_put_u16(q, UBOT_PWM_TOP);
  q = bytes_put_u8(q, settings_source());
  return q;
}

static void ack(uint8_t type, uint8_t seq, uint8_t body_kind)
{
  uint8_t p[UBOT_PAYLOAD_MAX];
  uint8_t *q = p;
  q = bytes_put_u8(q, type);
  q = bytes_put_u8(q, safety_state());
  q = bytes_put_u8(q, safety_flags());
  if (body_kind == 1) q = put_version(q);
  else if (body_kind == 2) q = put_telemetry(q);
  else if (body_kind == 3) q = put_config(q);
  frame_send(UBOT_REPLY_ACK, seq, p, (uint8_t)(q - p));
}

/* Apply the stored settings to the synthesis. */
void command_apply_settings(void)
{
  synth_set_limit(settings.duty_limit_q15);
  synth_set_slew(settings.slew_q15_per_ms);
  (void)synth_set_gains(settings.gain_q15, settings.polarity);
}

/* SET_LIMITS, SET_CALIBRATION and LOAD_DEFAULTS: validate a whole new settings block, apply it,
 * optionally persist it, and answer with the CONFIG body. */
static void commit_settings(uint8_t type, uint8_t seq, const settings_t *s, uint8_t persist)
{
  if (!settings_valid(s) || persist > 1) {
    reject(type, seq, UBOT_ERR_RANGE);
    return;
  }
  settings = *s;
  command_apply_settings();
  synth_service(0);
  if (persist && !settings_save()) {
    reject(type, seq, UBOT_ERR_EEPROM);
    return;
  }
  ack(type, seq, 3);
}

static bool in_range_i32(int32_t v, int32_t max_abs) { return v >= -max_abs && v <= max_abs; }

static uint8_t expected_size(uint8_t type)
{
  switch (type) {
#define UBOT_X_SIZE_CASE(name, code, layout, size) case code: return size;
    UBOT_REQUEST_TABLE(UBOT_X_SIZE_CASE)
#undef UBOT_X_SIZE_CASE
    default: return 0xFF;
  }
}

void command_handle(uint8_t type, uint8_t seq, const uint8_t *p, uint8_t n)
{
  uint8_t want = expected_size(type);
  if (want == 0xFF) {
    reject(type, seq, UBOT_ERR_UNKNOWN_MSG);
    return;
  }
  if (n != want) {
    reject(type, seq, UBOT_ERR_BAD_LENGTH);
    return;
  }
  uint32_t now = app_now_ms();
  safety_frame_ok(now);
  switch (type) {
    case UBOT_MSG_PING:
      ack(type, seq, 1);
      return;
    case UBOT_MSG_SET_FIELD: {
      int32_t alpha = (int32_t)bytes_get_u32(p);
      int32_t gamma = (int32_t)bytes_get_u32(p + 4);
      int32_t f = (int32_t)bytes_get_u32(p + 8);
      uint16_t amp = bytes_get_u16(p + 12);
      if (!in_range_i32(alpha, UBOT_ANGLE_MAX_URAD) || !in_range_i32(gamma, UBOT_ANGLE_MAX_URAD) ||
          !in_range_i32(f, (int32_t)settings.f_max_mhz) || amp > UBOT_AMPLITUDE_MAX_Q15) {
        reject(type, seq, UBOT_ERR_RANGE);
        return;
      }
      synth_set_field(alpha, gamma, f, amp);
      safety_run(now);
      /* Publish now, with the first slew step, so that the field starts at
       * the next tick instead of the next millisecond (command-to-duty
       * latency); later steps follow the 1 ms clock. */
      synth_service(1);
      ack(type, seq, 0);
      return;
    }
    case UBOT_MSG_OFF:
      safety_off();
      ack(type, seq, 0);
      return;
    case UBOT_MSG_STATUS:
      ack(type, seq, 2);
      return;
    case UBOT_MSG_SET_LIMITS: {
      settings_t s = settings;
      s.duty_limit_q15 = bytes_get_u16(p);
      s.watchdog_ms = bytes_get_u16(p + 2);
      s.slew_q15_per_ms = bytes_get_u16(p + 4);
      s.f_max_mhz = bytes_get_u32(p + 6);
      uint8_t persist = p[10];
      commit_settings(type, seq, &s, persist);
      return;
    }
    case UBOT_MSG_GET_CONFIG:
      ack(type, seq, 3);
      return;
    case UBOT_MSG_SET_CALIBRATION: {
      settings_t s = settings;
      s.gain_q15[0] = bytes_get_u16(p);
      s.gain_q15[1] = bytes_get_u16(p + 2);
      s.gain_q15[2] = bytes_get_u16(p + 4);
      s.polarity = p[6];
      uint8_t persist = p[7];
      commit_settings(type, seq, &s, persist);
      return;
    }
    case UBOT_MSG_LOAD_DEFAULTS: {
      settings_t s;
      settings_defaults(&s);
      commit_settings(type, seq, &s, p[0]);
      return;
    }
    case UBOT_MSG_CLEAR_ERRORS:
      frame_init();
      command_bad_requests = 0;
      safety_clear_errors();
      ack(type, seq, 0);
      return;
    default:
      reject(type, seq, UBOT_ERR_UNKNOWN_MSG);
      return;
  }
}

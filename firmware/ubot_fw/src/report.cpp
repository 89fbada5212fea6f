/* report.cpp - see report.h and docs/protocol.md ("Replies"). */
#include "report.h"
#include "wire/bytes.h"
#include "clock.h"
#include "config.h"
#include "errors.h"
#include "wire/frame.h"
#include "hal.h"
#include "wire/protocol_defs.h"
#include "safety.h"
#include "settings.h"
#include "synth.h"

/* Bytes queued since the last transport NAK (saturating): that NAK is still
 * waiting while more bytes than these are pending in the transmit queue. */
static uint8_t since_nak;
static bool nak_sent;

void report_init(void)
{
  since_nak = 0;
  nak_sent = false;
}

static void send(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t n)
{
  uint8_t wire[FRAME_WIRE_MAX];
  uint8_t m = frame_encode(type, seq, payload, n, wire);
  hal_uart_write(wire, m);
  since_nak = (uint8_t)(since_nak > 255 - m ? 255 : since_nak + m);
}

static void nak(uint8_t type, uint8_t seq, uint8_t error)
{
  uint8_t p[UBOT_NAK_BYTES];
  p[0] = type;
  p[1] = error;
  p[2] = safety_state();
  p[3] = safety_flags();
  send(UBOT_REPLY_NAK, seq, p, sizeof p);
}

static uint8_t *put_version(uint8_t *q)
{
  q = bytes_put_u8(q, UBOT_FW_VERSION_MAJOR);
  q = bytes_put_u8(q, UBOT_FW_VERSION_MINOR);
  q = bytes_put_u8(q, UBOT_FW_VERSION_PATCH);
  q = bytes_put_u8(q, UBOT_PROTOCOL_VERSION);
  q = bytes_put_u32(q, clock_ms());
  q = bytes_put_u32(q, UBOT_BAUD);
  return q;
}

static uint8_t *put_telemetry(uint8_t *q)
{
  const errors_t *e = errors_read();
  q = bytes_put_u32(q, clock_ms());
  q = bytes_put_u32(q, synth_phase_read());
  for (uint8_t c = 0; c < UBOT_COIL_COUNT; c++) {
    q = bytes_put_u16(q, (uint16_t)hal_coil_duty_q15(c));
  }
  q = bytes_put_u16(q, e->crc);
  q = bytes_put_u16(q, e->framing);
  q = bytes_put_u16(q, e->too_long);
  q = bytes_put_u16(q, hal_uart_overruns());
  q = bytes_put_u16(q, e->bad_request);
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

/* ACK body of a request type (UBOT_REQUEST_TABLE). */
static uint8_t body_of(uint8_t type)
{
  switch (type) {
#define UBOT_X_BODY_CASE(name, code, layout, size, body, fields) case code: return UBOT_BODY_##body;
    UBOT_REQUEST_TABLE(UBOT_X_BODY_CASE)
#undef UBOT_X_BODY_CASE
    default: return UBOT_BODY_EMPTY;
  }
}

void report_status(uint8_t type, uint8_t seq, uint8_t status)
{
  if (status != UBOT_ERR_NONE) {
    nak(type, seq, status);
    return;
  }
  uint8_t p[UBOT_PAYLOAD_MAX];
  uint8_t *q = p;
  q = bytes_put_u8(q, type);
  q = bytes_put_u8(q, safety_state());
  q = bytes_put_u8(q, safety_flags());
  switch (body_of(type)) {
    case UBOT_BODY_VERSION: q = put_version(q); break;
    case UBOT_BODY_TELEMETRY: q = put_telemetry(q); break;
    case UBOT_BODY_CONFIG: q = put_config(q); break;
    default: break;
  }
  send(UBOT_REPLY_ACK, seq, p, (uint8_t)(q - p));
}

bool report_transport_error(uint8_t type, uint8_t seq, uint8_t error)
{
  if (nak_sent && hal_uart_tx_pending() > since_nak) {
    return false;
  }
  nak(type, seq, error);
  nak_sent = true;
  since_nak = 0;
  return true;
}

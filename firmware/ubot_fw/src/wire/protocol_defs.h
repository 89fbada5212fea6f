/*
 * protocol_defs.h - the one table of the ubot serial protocol: everything a
 * host must agree on with the firmware.
 *
 * Framing constants, message types, the ACK body of each request, payload
 * layouts, error codes, states, flag bits, reset causes, the line rate, the
 * unit scalings of the payload fields and the limits a request may carry.
 * The Python side, python/ubot/firmware/protocol_defs.py, is generated from
 * this file by firmware/tools/gen_protocol_py.py (a test regenerates it and
 * fails if the committed copy differs); ubot-controller includes it through
 * the ubot_wire library. docs/protocol.md explains every entry.
 *
 * Layout strings are Python struct formats (little endian, '<'); the C side
 * only uses the byte sizes, which are checked in static_checks.h.
 * Keep the X-macro lines one per entry and every value a plain integer or an
 * expression of earlier UBOT_ names: the generator parses them.
 */
#ifndef UBOT_PROTOCOL_DEFS_H
#define UBOT_PROTOCOL_DEFS_H

#define UBOT_PROTOCOL_VERSION 1

/* Line rate of UART0 (the Mega's USB serial), 8N1. The firmware runs the UART
 * with U2X like the Arduino core: 115200 gives 117647 baud (+2.1 %), which USB
 * bridges accept. PING reports the value it was built with. */
#ifndef UBOT_BAUD
#define UBOT_BAUD 115200
#endif

/* Frame (before COBS): type u8 | seq u8 | payload (0..UBOT_PAYLOAD_MAX) | crc16 u16 LE.
 * CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout)
 * over type, seq and payload. On the wire: COBS(frame) followed by 0x00. */
#define UBOT_FRAME_DELIMITER 0x00
#define UBOT_PAYLOAD_MAX 48
#define UBOT_FRAME_HEADER_BYTES 2
#define UBOT_FRAME_CRC_BYTES 2
#define UBOT_FRAME_MAX (UBOT_FRAME_HEADER_BYTES + UBOT_PAYLOAD_MAX + UBOT_FRAME_CRC_BYTES)
/* COBS adds at most one byte per 254 plus one. */
#define UBOT_FRAME_ENCODED_MAX (UBOT_FRAME_MAX + UBOT_FRAME_MAX / 254 + 1)
#define UBOT_CRC16_INIT 0xFFFF
#define UBOT_CRC16_POLY 0x1021

/* Requests: X(name, code, payload layout, payload bytes, ACK body, "payload fields").
 * The ACK body names an entry of UBOT_BODY_TABLE. */
#define UBOT_REQUEST_TABLE(X) \
  X(PING,            0x01, "<",      0,  VERSION,   "") \
  X(SET_FIELD,       0x02, "<iiiH",  14, EMPTY,     "alpha_urad gamma_urad f_mhz amplitude_q15") \
  X(OFF,             0x03, "<",      0,  EMPTY,     "") \
  X(STATUS,          0x04, "<",      0,  TELEMETRY, "") \
  X(SET_LIMITS,      0x05, "<HHHIB", 11, CONFIG,    "duty_limit_q15 watchdog_ms slew_q15_per_ms f_max_mhz persist") \
  X(GET_CONFIG,      0x06, "<",      0,  CONFIG,    "") \
  X(SET_CALIBRATION, 0x07, "<HHHBB", 8,  CONFIG,    "gain_x_q15 gain_y_q15 gain_z_q15 polarity persist") \
  X(LOAD_DEFAULTS,   0x08, "<B",     1,  CONFIG,    "persist") \
  X(CLEAR_ERRORS,    0x09, "<",      0,  EMPTY,     "")

/* Replies: X(name, code, header layout, header bytes, "header fields").
 * ACK: the header, then the request's ACK body. NAK: the header only. */
#define UBOT_REPLY_TABLE(X) \
  X(ACK, 0x80, "<BBB",  3, "request state flags") \
  X(NAK, 0x81, "<BBBB", 4, "request error state flags")

/* ACK bodies: X(name, layout, bytes, "fields").
 * VERSION   firmware version, protocol version, ms since reset, line rate.
 * TELEMETRY phase: u32, 2^32 = one turn; dutyN_q15: coil N as output (i16 Q15 of
 *   full PWM, sign = direction: + = RPWM side, 0 while the bridges are disabled);
 *   error counters (u16, wrapping); amplitude now and target (Q15); f_mhz; reset cause.
 * CONFIG    the runtime limits and calibration, the compile-time ceiling, the
 *   synthesis rate, the PWM top, settings source (0 EEPROM, 1 defaults). */
#define UBOT_BODY_TABLE(X) \
  X(EMPTY,     "<",                   0,  "") \
  X(VERSION,   "<BBBBII",             12, "fw_major fw_minor fw_patch protocol_version uptime_ms baud") \
  X(TELEMETRY, "<IIhhhhhhHHHHHHHHiB", 41, "uptime_ms phase duty0_q15 duty1_q15 duty2_q15 duty3_q15 duty4_q15 duty5_q15 err_crc err_framing err_too_long err_rx_overrun err_bad_request watchdog_trips amplitude_now_q15 amplitude_target_q15 f_mhz reset_cause") \
  X(CONFIG,    "<HHHIHHHBHHHB",       24, "duty_limit_q15 watchdog_ms slew_q15_per_ms f_max_mhz gain_x_q15 gain_y_q15 gain_z_q15 polarity duty_abs_max_q15 synth_rate_hz pwm_top settings_source")

/* Error codes carried in NAK: X(name, code, transport).
 * transport 1: the frame was damaged on the way (the request was not read);
 * a host resends. The device answers these with at most one NAK in flight:
 * while one transport NAK waits in its transmit queue, further damaged frames
 * are counted but not answered (a burst of line noise cannot bury the reply
 * to the next intact request). transport 0: the request was read and refused. */
#define UBOT_ERROR_TABLE(X) \
  X(NONE,        0, 0) \
  X(CRC,         1, 1) \
  X(FRAMING,     2, 1) \
  X(TOO_LONG,    3, 1) \
  X(TOO_SHORT,   4, 1) \
  X(UNKNOWN_MSG, 5, 0) \
  X(BAD_LENGTH,  6, 0) \
  X(RANGE,       7, 0) \
  X(EEPROM,      8, 0)

/* Device states: X(name, code) */
#define UBOT_STATE_TABLE(X) \
  X(OFF,     0) \
  X(RUNNING, 1)

/* Flag bits in ACK/NAK headers: X(name, bit) */
#define UBOT_FLAG_TABLE(X) \
  X(SETTINGS_DEFAULTS, 0) \
  X(WATCHDOG_TRIPPED,  1) \
  X(SLEWING,           2) \
  X(DUTY_LIMITED,      3) \
  X(HW_WATCHDOG_RESET, 4)

/* Reset causes (TELEMETRY.reset_cause): X(name, code) */
#define UBOT_RESET_TABLE(X) \
  X(POWER_ON, 0) \
  X(EXTERNAL, 1) \
  X(BROWN_OUT, 2) \
  X(WATCHDOG, 3) \
  X(UNKNOWN, 4)

/* Unit scalings of the payload fields (wire value = physical value x scale). */
#define UBOT_URAD_PER_RAD 1000000      /* angles alpha, gamma: i32 microradians */
#define UBOT_MHZ_PER_HZ 1000           /* frequencies: millihertz */
#define UBOT_Q15_ONE 32768             /* amplitude, duty, gains: Q15, 32768 = 1.0 */
#define UBOT_MS_PER_S 1000             /* slew: Q15 per ms = full scales per s x Q15_ONE / MS_PER_S */
#define UBOT_PHASE_BITS 32             /* phase: u32, 2^32 = one turn */
#define UBOT_COIL_COUNT 6              /* TELEMETRY duties, coil order +x, -x, +y, -y, +z, -z */

/* Absolute duty ceiling (Q15 of full PWM). No command, limit setting or
 * calibration can exceed it: SET_LIMITS refuses a higher duty limit and the
 * coefficients are scaled to the limit. 0.95 keeps the BTS7960 bootstrap alive
 * and leaves margin for coil heating. Hosts take their amplitude ceiling from it. */
#define UBOT_DUTY_ABS_MAX_Q15 31130      /* 0.95 of full PWM */

/* Value ranges accepted in requests (outside -> NAK RANGE). */
#define UBOT_ANGLE_MAX_URAD 100000000    /* |alpha|,|gamma| <= 100 rad */
#define UBOT_AMPLITUDE_MAX_Q15 32768     /* 1.0 of full scale */
#define UBOT_WATCHDOG_MIN_MS 20          /* command watchdog, ms */
#define UBOT_WATCHDOG_MAX_MS 10000
#define UBOT_SLEW_MIN_Q15_PER_MS 1       /* amplitude slew */
#define UBOT_GAIN_MAX_Q15 32768          /* per-axis gain 1.0 */
/* Highest f_max_mhz SET_LIMITS accepts: >= 40 samples per turn at the 10 kHz
 * synthesis rate (checked in static_checks.h). */
#define UBOT_F_MAX_ABS_MHZ 250000        /* 250 Hz */

#ifndef __ASSEMBLER__
#ifndef __cplusplus
#include <stdbool.h>
#endif
/* C enums generated from the tables. */
#define UBOT_X_ENUM_REQ(name, code, layout, size, body, fields) UBOT_MSG_##name = code,
#define UBOT_X_ENUM_REP(name, code, layout, size, fields) UBOT_REPLY_##name = code,
#define UBOT_X_ENUM_REP_SIZE(name, code, layout, size, fields) UBOT_REPLY_##name##_BYTES = size,
#define UBOT_X_ENUM_BODY(name, layout, size, fields) UBOT_BODY_##name,
#define UBOT_X_ENUM_BODY_SIZE(name, layout, size, fields) UBOT_BODY_##name##_BYTES = size,
#define UBOT_X_ENUM_REQ_SIZE(name, code, layout, size, body, fields) UBOT_MSG_##name##_BYTES = size,
#define UBOT_X_ENUM_ERR(name, code, transport) UBOT_ERR_##name = code,
#define UBOT_X_ENUM_STATE(name, code) UBOT_STATE_##name = code,
#define UBOT_X_ENUM_FLAG(name, bit) UBOT_FLAG_##name = (1u << (bit)),
#define UBOT_X_ENUM_RESET(name, code) UBOT_RESET_##name = code,

enum ubot_msg_type { UBOT_REQUEST_TABLE(UBOT_X_ENUM_REQ) UBOT_REPLY_TABLE(UBOT_X_ENUM_REP) };
enum ubot_msg_size {
  UBOT_REQUEST_TABLE(UBOT_X_ENUM_REQ_SIZE) UBOT_REPLY_TABLE(UBOT_X_ENUM_REP_SIZE) UBOT_BODY_TABLE(UBOT_X_ENUM_BODY_SIZE)
};
enum ubot_body { UBOT_BODY_TABLE(UBOT_X_ENUM_BODY) UBOT_BODY_KINDS };
enum ubot_error { UBOT_ERROR_TABLE(UBOT_X_ENUM_ERR) };
enum ubot_state { UBOT_STATE_TABLE(UBOT_X_ENUM_STATE) };
enum ubot_flag { UBOT_FLAG_TABLE(UBOT_X_ENUM_FLAG) };
enum ubot_reset_cause { UBOT_RESET_TABLE(UBOT_X_ENUM_RESET) };

#define UBOT_ACK_HEADER_BYTES UBOT_REPLY_ACK_BYTES
#define UBOT_NAK_BYTES UBOT_REPLY_NAK_BYTES

/* True for the error codes that mean "damaged in transit, resend". */
static inline bool ubot_error_is_transport(unsigned char error)
{
  switch (error) {
#define UBOT_X_TRANSPORT_CASE(name, code, transport) case code: return transport != 0;
    UBOT_ERROR_TABLE(UBOT_X_TRANSPORT_CASE)
#undef UBOT_X_TRANSPORT_CASE
    default: return false;
  }
}
#endif /* __ASSEMBLER__ */

#endif

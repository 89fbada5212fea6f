/*
 * protocol_defs.h - the one table of the ubot serial protocol.
 *
 * Everything on the wire is defined here: framing constants, message types,
 * payload layouts, error codes, states and flag bits. The Python side
 * (python/ubot/protocol.py) carries the same numbers and a test
 * (tests/firmware/test_fw_protocol_defs.py) parses this file and fails if the
 * two diverge. docs/protocol.md explains every entry.
 *
 * Layout strings are Python struct formats (little endian, '<'); the C side
 * only uses the byte sizes, which are checked in static_checks.h.
 * Keep the X-macro lines one per entry: the Python test parses them.
 */
#ifndef UBOT_PROTOCOL_DEFS_H
#define UBOT_PROTOCOL_DEFS_H

#define UBOT_PROTOCOL_VERSION 1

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

/* Requests: X(name, code, request payload layout, request payload bytes) */
#define UBOT_REQUEST_TABLE(X) \
  X(PING,            0x01, "<",      0) \
  X(SET_FIELD,       0x02, "<iiiH",  14) \
  X(OFF,             0x03, "<",      0) \
  X(STATUS,          0x04, "<",      0) \
  X(SET_LIMITS,      0x05, "<HHHIB", 11) \
  X(GET_CONFIG,      0x06, "<",      0) \
  X(SET_CALIBRATION, 0x07, "<HHHBB", 8) \
  X(LOAD_DEFAULTS,   0x08, "<B",     1) \
  X(CLEAR_ERRORS,    0x09, "<",      0)

/* Replies: X(name, code, reply header layout, header bytes).
 * ACK header: request type, state, flags; then a body chosen by the request
 * (see UBOT_BODY_TABLE). NAK: request type, error code, state, flags. */
#define UBOT_REPLY_TABLE(X) \
  X(ACK, 0x80, "<BBB",  3) \
  X(NAK, 0x81, "<BBBB", 4)

/* ACK bodies: X(name, layout, bytes).
 * VERSION   after PING: fw major, minor, patch, protocol version, uptime_ms, baud.
 * TELEMETRY after STATUS: uptime_ms, phase (u32, 2^32 = one turn),
 *   duty per coil 0..5 (i16 Q15 of full PWM, sign = direction: + = RPWM side),
 *   errors: crc, framing, too_long, rx_overrun, bad_request, watchdog_trips,
 *   amplitude now and target (u16 Q15), f_mhz (i32), reset cause (u8).
 * CONFIG    after GET_CONFIG, SET_LIMITS, SET_CALIBRATION, LOAD_DEFAULTS:
 *   duty_limit_q15, watchdog_ms, slew_q15_per_ms, f_max_mhz, gain x/y/z Q15,
 *   polarity mask, duty_abs_max_q15 (compile time), synth_rate_hz,
 *   pwm_top, settings source (0 EEPROM, 1 defaults).
 * EMPTY     after SET_FIELD, OFF, CLEAR_ERRORS. */
#define UBOT_BODY_TABLE(X) \
  X(EMPTY,     "<",                      0) \
  X(VERSION,   "<BBBBII",                12) \
  X(TELEMETRY, "<IIhhhhhhHHHHHHHHiB",    41) \
  X(CONFIG,    "<HHHIHHHBHHHB",          24)

/* Error codes carried in NAK: X(name, code) */
#define UBOT_ERROR_TABLE(X) \
  X(NONE,        0) \
  X(CRC,         1) \
  X(FRAMING,     2) \
  X(TOO_LONG,    3) \
  X(TOO_SHORT,   4) \
  X(UNKNOWN_MSG, 5) \
  X(BAD_LENGTH,  6) \
  X(RANGE,       7) \
  X(EEPROM,      8)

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

/* Value ranges accepted in requests (outside -> NAK RANGE). */
#define UBOT_ANGLE_MAX_URAD 100000000L   /* |alpha|,|gamma| <= 100 rad */
#define UBOT_AMPLITUDE_MAX_Q15 32768     /* 1.0 of full scale */
#define UBOT_WATCHDOG_MIN_MS 20
#define UBOT_WATCHDOG_MAX_MS 10000
#define UBOT_SLEW_MIN_Q15_PER_MS 1
#define UBOT_GAIN_MAX_Q15 32768

/* C enums generated from the tables. */
#define UBOT_X_ENUM_REQ(name, code, layout, size) UBOT_MSG_##name = code,
#define UBOT_X_ENUM_REP(name, code, layout, size) UBOT_REPLY_##name = code,
#define UBOT_X_ENUM_BODY_SIZE(name, layout, size) UBOT_BODY_##name##_BYTES = size,
#define UBOT_X_ENUM_REQ_SIZE(name, code, layout, size) UBOT_MSG_##name##_BYTES = size,
#define UBOT_X_ENUM_ERR(name, code) UBOT_ERR_##name = code,
#define UBOT_X_ENUM_STATE(name, code) UBOT_STATE_##name = code,
#define UBOT_X_ENUM_FLAG(name, bit) UBOT_FLAG_##name = (1u << (bit)),
#define UBOT_X_ENUM_RESET(name, code) UBOT_RESET_##name = code,

enum ubot_msg_type { UBOT_REQUEST_TABLE(UBOT_X_ENUM_REQ) UBOT_REPLY_TABLE(UBOT_X_ENUM_REP) };
enum ubot_msg_size { UBOT_REQUEST_TABLE(UBOT_X_ENUM_REQ_SIZE) UBOT_BODY_TABLE(UBOT_X_ENUM_BODY_SIZE) };
enum ubot_error { UBOT_ERROR_TABLE(UBOT_X_ENUM_ERR) };
enum ubot_state { UBOT_STATE_TABLE(UBOT_X_ENUM_STATE) };
enum ubot_flag { UBOT_FLAG_TABLE(UBOT_X_ENUM_FLAG) };
enum ubot_reset_cause { UBOT_RESET_TABLE(UBOT_X_ENUM_RESET) };

#define UBOT_ACK_HEADER_BYTES 3
#define UBOT_NAK_BYTES 4

#endif

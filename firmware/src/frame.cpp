/* frame.cpp - see frame.h. Input is buffered encoded; a 0x00 ends a frame.
 * Overlong input is dropped up to the next delimiter and NAKed once. */
#include "frame.h"
#include "cobs.h"
#include "crc16.h"
#include "command.h"
#include "hal.h"
#include "protocol_defs.h"

frame_errors_t frame_errors;

static uint8_t rx_buf[UBOT_FRAME_ENCODED_MAX];
static uint8_t rx_len;
static bool rx_overflow;

void frame_init(void)
{
  rx_len = 0;
  rx_overflow = false;
  frame_errors.crc = frame_errors.framing = frame_errors.too_long = frame_errors.too_short = 0;
}

static void frame_process(void)
{
  uint8_t dec[UBOT_FRAME_ENCODED_MAX];
  int16_t n = cobs_decode(rx_buf, rx_len, dec);
  if (n < 0) {
    frame_errors.framing++;
    command_nak(0, 0, UBOT_ERR_FRAMING);
    return;
  }
  uint8_t type = n > 0 ? dec[0] : 0;
  uint8_t seq = n > 1 ? dec[1] : 0;
  if (n < UBOT_FRAME_HEADER_BYTES + UBOT_FRAME_CRC_BYTES) {
    frame_errors.too_short++;
    command_nak(type, seq, UBOT_ERR_TOO_SHORT);
    return;
  }
  if (n > UBOT_FRAME_MAX) {
    frame_errors.too_long++;
    command_nak(type, seq, UBOT_ERR_TOO_LONG);
    return;
  }
  uint8_t body = (uint8_t)(n - UBOT_FRAME_CRC_BYTES);
  uint16_t got = (uint16_t)(dec[body] | ((uint16_t)dec[body + 1] << 8));
  if (got != crc16_compute(dec, body)) {
    frame_errors.crc++;
    command_nak(type, seq, UBOT_ERR_CRC);
    return;
  }
  command_handle(type, seq, dec + UBOT_FRAME_HEADER_BYTES, (uint8_t)(body - UBOT_FRAME_HEADER_BYTES));
}

void frame_feed(uint8_t byte)
{
  if (byte == UBOT_FRAME_DELIMITER) {
    if (rx_overflow) {
      rx_overflow = false;
      rx_len = 0;
      frame_errors.too_long++;
      command_nak(0, 0, UBOT_ERR_TOO_LONG);
      return;
    }
    if (rx_len == 0) {
      return; /* idle delimiters are allowed */
    }
    frame_process();
    rx_len = 0;
    return;
  }
  if (rx_overflow) {
    return;
  }
  if (rx_len >= sizeof rx_buf) {
    rx_overflow = true;
    return;
  }
  rx_buf[rx_len++] = byte;
}

void frame_send(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t n)
{
  uint8_t raw[UBOT_FRAME_MAX];
  uint8_t enc[UBOT_FRAME_ENCODED_MAX + 1];
  if (n > UBOT_PAYLOAD_MAX) {
    n = UBOT_PAYLOAD_MAX;
  }
  raw[0] = type;
  raw[1] = seq;
  for (uint8_t i = 0; i < n; i++) {
    raw[UBOT_FRAME_HEADER_BYTES + i] = payload[i];
  }
  uint8_t body = (uint8_t)(UBOT_FRAME_HEADER_BYTES + n);
  uint16_t crc = crc16_compute(raw, body);
  raw[body] = (uint8_t)crc;
  raw[body + 1] = (uint8_t)(crc >> 8);
  uint8_t m = cobs_encode(raw, (uint8_t)(body + UBOT_FRAME_CRC_BYTES), enc);
  enc[m++] = UBOT_FRAME_DELIMITER;
  hal_uart_write(enc, m);
}

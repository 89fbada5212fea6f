/* frame.h - byte stream <-> frames: COBS, delimiter, CRC-16, length. */
#ifndef UBOT_FRAME_H
#define UBOT_FRAME_H
#include <stdint.h>

typedef struct {
  uint16_t crc;       /* CRC mismatch */
  uint16_t framing;   /* invalid COBS */
  uint16_t too_long;  /* more bytes than UBOT_FRAME_ENCODED_MAX before 0x00 */
  uint16_t too_short; /* decoded frame shorter than header + CRC */
} frame_errors_t;

extern frame_errors_t frame_errors;

void frame_init(void);
/* Feed one received byte; complete frames go to command_handle(), broken
 * ones are answered with a NAK here. */
void frame_feed(uint8_t byte);
/* Send one frame (payload n <= UBOT_PAYLOAD_MAX). */
void frame_send(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t n);

#endif

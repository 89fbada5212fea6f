/* errors.h - the error counters TELEMETRY reports (u16 each, wrapping) and
 * CLEAR_ERRORS zeroes. The receive overrun count lives in the HAL (the UART
 * interrupt counts it); errors_clear() zeroes it too. */
#ifndef UBOT_ERRORS_H
#define UBOT_ERRORS_H
#include <stdint.h>

typedef struct {
  uint16_t crc;         /* CRC mismatch */
  uint16_t framing;     /* invalid COBS */
  uint16_t too_long;    /* more than UBOT_FRAME_ENCODED_MAX bytes before 0x00 */
  uint16_t too_short;   /* decoded frame shorter than header + CRC */
  uint16_t bad_request; /* intact frame refused: unknown type, bad length, range, EEPROM */
} errors_t;

/* Zero every counter, the receive overrun count included. */
void errors_clear(void);
/* Count one NAK reason (a ubot_error code other than UBOT_ERR_NONE). */
void errors_count(uint8_t error);
const errors_t *errors_read(void);

#endif

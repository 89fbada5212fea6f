/*
 * frame.h - frames <-> bytes on the wire: COBS, 0x00 delimiter, CRC-16, length
 * (docs/protocol.md, "Frame layout"). Plain C++ with no state outside the
 * decoder object, so the firmware, the host tests and ubot-controller share it.
 */
#ifndef UBOT_FRAME_H
#define UBOT_FRAME_H
#include <stdint.h>
#include "protocol_defs.h"

/* Room for one encoded frame and its delimiter. */
#define FRAME_WIRE_MAX (UBOT_FRAME_ENCODED_MAX + 1)

/* Encode one frame (payload n <= UBOT_PAYLOAD_MAX, longer is cut) into out
 * (FRAME_WIRE_MAX bytes): COBS of type, seq, payload, CRC, then the 0x00.
 * Returns the number of bytes to send. */
uint8_t frame_encode(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t n, uint8_t *out);

/* A decoded frame. For a damaged one, type and seq are copied from the damaged
 * bytes when they are there (else 0) and payload is empty. */
typedef struct {
  uint8_t type;
  uint8_t seq;
  const uint8_t *payload; /* points into the decoder; valid until the next feed */
  uint8_t n;
} frame_t;

/* Streaming decoder: bytes in, complete frames out. */
typedef struct {
  uint8_t buf[UBOT_FRAME_ENCODED_MAX];
  uint8_t len;
  bool overflow;
} frame_decoder_t;

/* What frame_decoder_feed() returns besides the ubot_error codes. */
#define FRAME_PENDING 0xFF

void frame_decoder_init(frame_decoder_t *d);
/* Feed one byte. Returns FRAME_PENDING (no frame ended here; also for idle
 * delimiters), UBOT_ERR_NONE (*f is an intact frame: COBS valid, long enough,
 * CRC correct) or the transport error of a damaged one (UBOT_ERR_FRAMING,
 * TOO_SHORT, TOO_LONG, CRC). More than UBOT_FRAME_ENCODED_MAX bytes before a
 * delimiter are dropped and reported once, as TOO_LONG, at the delimiter. */
uint8_t frame_decoder_feed(frame_decoder_t *d, uint8_t byte, frame_t *f);

#endif

/* report.h - the replies: the only module that encodes frames for the host and
 * hands them to the UART. */
#ifndef UBOT_REPORT_H
#define UBOT_REPORT_H
#include <stdint.h>
#include <stdbool.h>

void report_init(void);
/* The one reply to an intact request: ACK (request type, state, flags and the
 * request's ACK body from UBOT_REQUEST_TABLE) when status is UBOT_ERR_NONE,
 * else NAK with the status. */
void report_status(uint8_t type, uint8_t seq, uint8_t status);
/* NAK a damaged frame (transport error), unless the last transport NAK is
 * still waiting in the transmit queue: a burst of line noise then costs the
 * host at most one queued NAK. Returns true if a NAK was queued. */
bool report_transport_error(uint8_t type, uint8_t seq, uint8_t error);

#endif

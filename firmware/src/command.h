/* command.h - execution of decoded requests and their single reply. */
#ifndef UBOT_COMMAND_H
#define UBOT_COMMAND_H
#include <stdint.h>

/* Requests with an unknown type, a wrong length or out-of-range values. */
extern uint16_t command_bad_requests;

void command_init(void);
/* Execute one CRC-checked request and send exactly one ACK or NAK. */
void command_handle(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t n);
/* Send a NAK with the current state. */
void command_nak(uint8_t type, uint8_t seq, uint8_t error);

#endif

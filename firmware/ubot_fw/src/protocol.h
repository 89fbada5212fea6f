/* protocol.h - the dispatcher: bytes from the UART -> frames -> one execution
 * and one reply each. The only place where requests meet their replies. */
#ifndef UBOT_PROTOCOL_H
#define UBOT_PROTOCOL_H

void protocol_init(void);
/* Take up to UBOT_RX_BYTES_PER_POLL received bytes; answer every frame they end. */
void protocol_poll(void);

#endif

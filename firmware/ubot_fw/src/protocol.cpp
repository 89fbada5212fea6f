/* protocol.cpp - see protocol.h. An intact frame is executed and answered
 * (report_status(command_execute(...))); an accepted request feeds the command
 * watchdog; a damaged frame is counted and answered by a coalesced NAK. */
#include "protocol.h"
#include "clock.h"
#include "command.h"
#include "config.h"
#include "errors.h"
#include "wire/frame.h"
#include "hal.h"
#include "wire/protocol_defs.h"
#include "report.h"
#include "safety.h"

static frame_decoder_t rx;

void protocol_init(void) { frame_decoder_init(&rx); }

void protocol_poll(void)
{
  for (uint8_t i = 0; i < UBOT_RX_BYTES_PER_POLL; i++) {
    int16_t b = hal_uart_read();
    if (b < 0) return;
    frame_t f;
    uint8_t r = frame_decoder_feed(&rx, (uint8_t)b, &f);
    if (r == FRAME_PENDING) continue;
    if (r != UBOT_ERR_NONE) {
      errors_count(r);
      report_transport_error(f.type, f.seq, r);
      continue;
    }
    /* The frame ended at most one tick before this count (the main loop reads
     * the receive buffer many times per tick): the watchdog counts from the
     * tick before, so the coils go off no later than watchdog_ms after the
     * frame's last byte, and at most two ticks earlier. */
    uint32_t ended_by = clock_ticks() - 1;
    uint8_t status = command_execute(f.type, f.payload, f.n);
    if (status == UBOT_ERR_NONE) {
      safety_feed(ended_by);
    } else {
      errors_count(status);
    }
    report_status(f.type, f.seq, status);
  }
}

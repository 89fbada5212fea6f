/* protocol.cpp - see protocol.h. An intact frame is executed and answered
 * (report_status(command_execute(...))); an accepted request feeds the command
 * watchdog with the tick its last byte arrived at; a damaged frame is counted
 * and answered by a coalesced NAK. */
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
static uint32_t empty_at; /* clock tick when the receive buffer was last seen empty */

void protocol_init(void)
{
  frame_decoder_init(&rx);
  empty_at = clock_ticks();
}

/* Clock tick at which a byte stamped `stamp` (low 8 bits of the tick count)
 * arrived. Exact while the byte waited < 256 ticks (25.6 ms); longer (only
 * behind an EEPROM write) it is dated as early as the buffer allows, so the
 * command watchdog can only trip early, never late. */
static uint32_t arrival(uint8_t stamp)
{
  uint32_t now = clock_ticks();
  uint32_t age = (uint8_t)((uint8_t)now - stamp);
  while (age + 256 <= now - empty_at) age += 256;
  return now - age;
}

void protocol_poll(void)
{
  for (uint8_t i = 0; i < UBOT_RX_BYTES_PER_POLL; i++) {
    uint8_t stamp;
    int16_t b = hal_uart_read(&stamp);
    if (b < 0) {
      empty_at = clock_ticks();
      return;
    }
    frame_t f;
    uint8_t r = frame_decoder_feed(&rx, (uint8_t)b, &f);
    if (r == FRAME_PENDING) continue;
    if (r != UBOT_ERR_NONE) {
      errors_count(r);
      report_transport_error(f.type, f.seq, r);
      continue;
    }
    uint32_t ended_at = arrival(stamp); /* the frame's last byte */
    uint8_t status = command_execute(f.type, f.payload, f.n);
    if (status == UBOT_ERR_NONE) {
      safety_feed(ended_at);
    } else {
      errors_count(status);
    }
    report_status(f.type, f.seq, status);
  }
}

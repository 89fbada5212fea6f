/* errors.cpp - see errors.h. */
#include "errors.h"
#include "hal.h"
#include "wire/protocol_defs.h"

static errors_t counts;

void errors_clear(void)
{
  counts.crc = counts.framing = counts.too_long = counts.too_short = counts.bad_request = 0;
  hal_uart_clear_overruns();
}

void errors_count(uint8_t error)
{
  switch (error) {
    case UBOT_ERR_NONE: break;
    case UBOT_ERR_CRC: counts.crc++; break;
    case UBOT_ERR_FRAMING: counts.framing++; break;
    case UBOT_ERR_TOO_LONG: counts.too_long++; break;
    case UBOT_ERR_TOO_SHORT: counts.too_short++; break;
    default: counts.bad_request++; break;
  }
}

const errors_t *errors_read(void) { return &counts; }

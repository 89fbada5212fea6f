/* clock.h - time since boot, counted in synthesis ticks (UBOT_TICKS_PER_MS per
 * millisecond, crystal exact): a 32-bit tick count (wraps after 4.97 days;
 * only differences are used) and whole milliseconds (wraps after 49.7 days). */
#ifndef UBOT_CLOCK_H
#define UBOT_CLOCK_H
#include <stdint.h>

void clock_init(void);
/* Ticks since boot, now; its low 16 bits are hal_ticks(). Call at least every
 * 6.5 s (the HAL count is 16 bits). */
uint32_t clock_ticks(void);
/* Advance the millisecond count; returns the whole milliseconds elapsed since
 * the last call. Once per main-loop pass. */
uint16_t clock_poll(void);
/* Milliseconds since boot as of the last clock_poll(). */
uint32_t clock_ms(void);

#endif

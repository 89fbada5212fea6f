/* app.h - the main loop, host-testable: bytes in, time, safety, slew. */
#ifndef UBOT_APP_H
#define UBOT_APP_H
#include <stdint.h>

/* Initialise all logic modules (after hal_init) and start synthesis. */
void app_init(void);
/* One main-loop iteration. */
void app_poll(void);
/* Milliseconds since boot, derived from the synthesis tick counter. */
uint32_t app_now_ms(void);
/* Apply settings to synth (defined in command.cpp). */
void command_apply_settings(void);

#endif

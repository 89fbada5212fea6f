/* app.h - start-up and the main loop, host-testable (no avr/ includes). */
#ifndef UBOT_APP_H
#define UBOT_APP_H

/* Initialise all logic modules (after hal_init) and start synthesis. */
void app_init(void);
/* One main-loop pass: received bytes, clock, command watchdog, slew. */
void app_poll(void);

#endif

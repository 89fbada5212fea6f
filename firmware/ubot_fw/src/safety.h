/* safety.h - the coil state machine: OFF <-> RUNNING, the command watchdog
 * and the bridge enables. Only this module switches the bridges on. */
#ifndef UBOT_SAFETY_H
#define UBOT_SAFETY_H
#include <stdint.h>
#include <stdbool.h>

void safety_init(uint8_t reset_cause);
/* An accepted request's last byte arrived at clock tick `tick`: feeds the command watchdog. */
void safety_feed(uint32_t tick);
/* Enable the bridges (state RUNNING); the field follows synth. */
void safety_run(void);
/* Coils off now: amplitude 0, duties 0, bridges disabled, state OFF. */
void safety_off(void);
/* Check the command watchdog at clock tick `tick`: RUNNING and watchdog_ms of
 * ticks since the last feed turns the coils off. Every main-loop pass. */
void safety_poll(uint32_t tick);
uint8_t safety_state(void);
uint8_t safety_flags(void);
uint16_t safety_watchdog_trips(void);
uint8_t safety_reset_cause(void);
void safety_clear_errors(void);

#endif

/*
 * hal.h - the thin hardware seam. Everything that touches AVR registers is
 * behind these functions (hal_avr.cpp on the chip, tests/firmware/host/
 * hal_host.cpp on the host). The logic modules include only this header.
 */
#ifndef UBOT_HAL_H
#define UBOT_HAL_H
#include <stdint.h>
#include <stdbool.h>

/* Pins to a safe state (bridges disabled, PWM low), timers, UART, watchdog. */
void hal_init(void);
/* Enable or disable all 12 half-bridges (R_EN and L_EN of every coil). */
void hal_coils_enable(bool on);
bool hal_coils_enabled(void);
/* Start the synthesis interrupt (after the logic has initialised). */
void hal_synth_start(void);
/* Next received byte, or -1 when the receive buffer is empty; *tick = the low
 * 8 bits of hal_ticks() when the byte arrived (its receive interrupt). */
int16_t hal_uart_read(uint8_t *tick);
/* Queue n bytes for sending; waits only while the transmit buffer is full. */
void hal_uart_write(const uint8_t *data, uint8_t n);
/* Bytes queued by hal_uart_write that the UART has not taken yet. */
uint8_t hal_uart_tx_pending(void);
/* Bytes lost because the receive buffer was full (wraps), and its reset. */
uint16_t hal_uart_overruns(void);
void hal_uart_clear_overruns(void);
/* Number of synthesis ticks since boot (wraps at 2^16). Call at least every
 * 25 ms (the ISR keeps only 8 bits). */
uint16_t hal_ticks(void);
/* Signed duty of a coil as output (Q15 of full PWM, + = RPWM side); 0 while
 * the bridges are disabled. */
int16_t hal_coil_duty_q15(uint8_t coil);
void hal_eeprom_read(uint16_t addr, void *dst, uint8_t n);
void hal_eeprom_write(uint16_t addr, const void *src, uint8_t n);
void hal_watchdog_kick(void);
/* Reset cause as UBOT_RESET_* (protocol_defs.h). */
uint8_t hal_reset_cause(void);
/* Interrupt masking for multi-byte reads of ISR-owned data. */
uint8_t hal_irq_save(void);
void hal_irq_restore(uint8_t state);

#endif

/* hal_host.h - host implementation of the firmware HAL for tests/fuzzing.
 * The synthesis "interrupt" runs the bit-exact C model synth_tick(); the UART
 * sends UBOT_BAUD / 10 bytes per second of ticks from a UBOT_TX_BUFFER_SIZE queue. */
#ifndef UBOT_HAL_HOST_H
#define UBOT_HAL_HOST_H
#include <stdint.h>
#include <stddef.h>

/* Reset the fake hardware (EEPROM erased to 0xFF unless keep_eeprom). */
void hal_host_reset(bool keep_eeprom, uint8_t reset_cause);
/* Bytes arriving at the UART receiver now (stamped with the current tick).
 * The receive buffer holds 64 KiB (tests
 * may hand over whole streams at once); bytes that find it full are lost and
 * counted as overruns, as on the chip. */
void hal_host_rx(const uint8_t *data, size_t n);
/* Bytes waiting in the receive buffer. */
size_t hal_host_rx_pending(void);
/* Everything the firmware queued for sending since the last take (sent or not). */
size_t hal_host_tx_take(uint8_t *dst, size_t max);
size_t hal_host_tx_size(void);
/* The untaken TX bytes (hal_host_tx_size() of them), without taking them. */
const uint8_t *hal_host_tx_data(void);
/* Run n synthesis ticks (the ISR model only after hal_synth_start()); the
 * UART sends meanwhile. */
void hal_host_ticks(uint32_t n);
/* Advance the tick counter by n without running the ISR model. */
void hal_host_skip(uint32_t n);
/* Last axis outputs in counts. */
int16_t hal_host_axis(uint8_t axis);
/* Largest |axis duty| (counts) ever output while the bridges were enabled. */
int16_t hal_host_max_enabled(void);
/* EEPROM access and fault injection. */
uint8_t *hal_host_eeprom(void);
void hal_host_eeprom_fail(bool fail);

#endif

/*
 * config.h - every compile-time setting of the ubot firmware, one place.
 * Each #define has a note saying what it is and what changing it implies.
 * Consistency between them is checked in static_checks.h. What a host must
 * agree on (line rate, duty ceiling, limits, scalings) is in protocol_defs.h.
 * Plain #defines only: synth_isr.S includes this file.
 */
#ifndef UBOT_CONFIG_H
#define UBOT_CONFIG_H

/* Firmware version reported by PING. Bump the minor on protocol additions. */
#define UBOT_FW_VERSION_MAJOR 1
#define UBOT_FW_VERSION_MINOR 1
#define UBOT_FW_VERSION_PATCH 0

/* CPU clock of the Arduino Mega 2560 (external 16 MHz crystal). All timer
 * settings below are derived from it. */
#ifndef UBOT_F_CPU_HZ
#define UBOT_F_CPU_HZ 16000000UL
#endif

/* Rate of the synthesis interrupt (timer 2, CTC). Every tick advances the
 * 32-bit phase accumulator and writes all 12 PWM compare registers. 10 kHz
 * gives 40 samples per turn at 250 Hz and costs ~2.7 M cycles/s (see the cycle
 * count beside the ISR in synth_isr.S). Must be F_CPU / (8 * N), N <= 256. */
#define UBOT_SYNTH_RATE_HZ 10000UL
#define UBOT_SYNTH_TIMER_PRESCALE 8UL
#define UBOT_SYNTH_TIMER_COMPARE ((UBOT_F_CPU_HZ / UBOT_SYNTH_TIMER_PRESCALE / UBOT_SYNTH_RATE_HZ) - 1)
/* Synthesis ticks per millisecond: the clock and the command watchdog count them. */
#define UBOT_TICKS_PER_MS (UBOT_SYNTH_RATE_HZ / 1000u)

/* PWM of the 12 H-bridge inputs: timers 1,3,4,5 in fast PWM mode 14
 * (TOP = ICRn), no prescaler: 16 MHz / 1024 = 15.625 kHz, 10-bit resolution.
 * Outputs run inverted so that OCR = TOP + 1 is a clean constant low (no
 * 1-clock spike, unlike OCR = 0 in non-inverting mode). */
#define UBOT_PWM_TOP 1023
#define UBOT_PWM_PERIOD_COUNTS (UBOT_PWM_TOP + 1)

/* log2 of the turn resolution of the sine table (sine_table.cpp): 1024 steps
 * per turn, stored as 1024 + 256 entries (cos reads a quarter turn further
 * without a wrap) = 2.5 KiB of flash; phase quantisation error <= pi/1024 rad
 * because entries sit at the centre of their phase interval. */
#define UBOT_SINE_TABLE_BITS 10
#define UBOT_SINE_TABLE_SIZE (1u << UBOT_SINE_TABLE_BITS)

/* Default runtime duty limit (Q15), stored in EEPROM by SET_LIMITS. The
 * ceiling every limit is held to is UBOT_DUTY_ABS_MAX_Q15 (protocol_defs.h). */
#define UBOT_DUTY_LIMIT_DEFAULT_Q15 26214

/* Command watchdog: with the field running, no accepted request for this many
 * milliseconds turns the coils off. Range UBOT_WATCHDOG_MIN_MS..MAX_MS. */
#define UBOT_CMD_WATCHDOG_DEFAULT_MS 500

/* Amplitude slew limit in Q15 per millisecond: 164 = full scale in ~200 ms.
 * Limits the di/dt the coils see on amplitude steps. OFF is not slewed. */
#define UBOT_SLEW_DEFAULT_Q15_PER_MS 164

/* Default rotation frequency limit in millihertz (SET_LIMITS can raise it to
 * UBOT_F_MAX_ABS_MHZ, protocol_defs.h). */
#define UBOT_F_MAX_DEFAULT_MHZ 50000L

/* Default per-axis calibration gain (Q15, 1.0 = full duty at amplitude 1).
 * Set the weakest axis to 1.0 and the others to ratio of field/ampere. */
#define UBOT_GAIN_DEFAULT_Q15 32767

/* Default coil polarity mask: bit i set inverts coil i (wiring reversed). */
#define UBOT_POLARITY_DEFAULT 0x00

/* Receive ring buffer of UART0 (bytes, power of two). At 115200 baud this is
 * 11 ms of input; the main loop polls far faster. Overruns are counted. */
#define UBOT_RX_BUFFER_SIZE 128

/* Transmit ring buffer of UART0 (bytes, power of two), emptied by the UDRE
 * interrupt: two full replies, so the main loop does not wait for the line
 * (a TELEMETRY reply is 4.3 ms of it). A reply that does not fit waits. */
#define UBOT_TX_BUFFER_SIZE 128

/* Bytes the main loop takes from the receive buffer per pass before it
 * services the clock, the command watchdog and the slew again. */
#define UBOT_RX_BYTES_PER_POLL 32

/* EEPROM byte address of the settings record (magic, version, crc16). */
#define UBOT_SETTINGS_EEPROM_ADDR 0
#define UBOT_SETTINGS_MAGIC 0x5542
#define UBOT_SETTINGS_VERSION 1

/* AVR hardware watchdog timeout code (avr/wdt.h WDTO_*); 5 = 500 ms is too
 * long next to the command watchdog, 4 = 250 ms. The main loop kicks it once
 * per millisecond of synthesis ticks; a hang resets into coils-off. */
#define UBOT_HW_WATCHDOG_WDTO 4

#endif

/*
 * config.h - every compile-time setting of the ubot firmware, one place.
 * Each #define has a note saying what it is and what changing it implies.
 * Consistency between them is checked in static_checks.h.
 */
#ifndef UBOT_CONFIG_H
#define UBOT_CONFIG_H

/* Firmware version reported by PING. Bump the minor on protocol additions. */
#define UBOT_FW_VERSION_MAJOR 1
#define UBOT_FW_VERSION_MINOR 0
#define UBOT_FW_VERSION_PATCH 0

/* CPU clock of the Arduino Mega 2560 (external 16 MHz crystal). All timer
 * settings below are derived from it. */
#ifndef UBOT_F_CPU_HZ
#define UBOT_F_CPU_HZ 16000000UL
#endif

/* Rate of the synthesis interrupt (timer 2, CTC). Every tick advances the
 * 32-bit phase accumulator and writes all 12 PWM compare registers. 10 kHz
 * gives 40 samples per turn at 250 Hz and costs ~2 M cycles/s (see the cycle
 * count beside the ISR in hal_avr.cpp). Must be F_CPU / (8 * N), N <= 256. */
#define UBOT_SYNTH_RATE_HZ 10000UL
#define UBOT_SYNTH_TIMER_PRESCALE 8UL
#define UBOT_SYNTH_TIMER_COMPARE ((UBOT_F_CPU_HZ / UBOT_SYNTH_TIMER_PRESCALE / UBOT_SYNTH_RATE_HZ) - 1)

/* PWM of the 12 H-bridge inputs: timers 1,3,4,5 in fast PWM mode 14
 * (TOP = ICRn), no prescaler: 16 MHz / 1024 = 15.625 kHz, 10-bit resolution.
 * Outputs run inverted so that OCR = TOP + 1 is a clean constant low (no
 * 1-clock spike, unlike OCR = 0 in non-inverting mode). */
#define UBOT_PWM_TOP 1023
#define UBOT_PWM_PERIOD_COUNTS (UBOT_PWM_TOP + 1)

/* log2 of the number of entries of the sine table (sine_table.c). 1024
 * entries = 2 KiB of flash; phase quantisation error <= pi/1024 rad because
 * entries sit at the centre of their phase interval. */
#define UBOT_SINE_TABLE_BITS 10
#define UBOT_SINE_TABLE_SIZE (1u << UBOT_SINE_TABLE_BITS)

/* Absolute duty ceiling (Q15 of full PWM). No command, limit setting or
 * calibration can exceed it: the ISR clamps to the runtime limit, and the
 * runtime limit is itself clamped to this. 0.95 keeps the BTS7960 bootstrap
 * alive and leaves margin for coil heating. */
#define UBOT_DUTY_ABS_MAX_Q15 31130

/* Default runtime duty limit (Q15), stored in EEPROM by SET_LIMITS. */
#define UBOT_DUTY_LIMIT_DEFAULT_Q15 26214

/* Command watchdog: with the field running, no valid frame for this many
 * milliseconds turns the coils off. Range UBOT_WATCHDOG_MIN_MS..MAX_MS. */
#define UBOT_CMD_WATCHDOG_DEFAULT_MS 500

/* Amplitude slew limit in Q15 per millisecond: 164 = full scale in ~200 ms.
 * Limits the di/dt the coils see on amplitude steps. OFF is not slewed. */
#define UBOT_SLEW_DEFAULT_Q15_PER_MS 164

/* Default and absolute maximum rotation frequency in millihertz. The
 * absolute maximum keeps >= 40 samples per turn at the synthesis rate. */
#define UBOT_F_MAX_DEFAULT_MHZ 50000L
#define UBOT_F_MAX_ABS_MHZ 250000L

/* Default per-axis calibration gain (Q15, 1.0 = full duty at amplitude 1).
 * Set the weakest axis to 1.0 and the others to ratio of field/ampere. */
#define UBOT_GAIN_DEFAULT_Q15 32767

/* Default coil polarity mask: bit i set inverts coil i (wiring reversed). */
#define UBOT_POLARITY_DEFAULT 0x00

/* Serial speed of UART0 (the USB serial of the Mega). U2X is used, as by the
 * Arduino core: 115200 gives 117647 baud (+2.1 %), which USB bridges accept. */
#ifndef UBOT_BAUD
#define UBOT_BAUD 115200UL
#endif

/* Receive ring buffer of UART0 (bytes, power of two). At 115200 baud this is
 * 11 ms of input; the main loop polls far faster. Overruns are counted. */
#define UBOT_RX_BUFFER_SIZE 128

/* EEPROM byte address of the settings record (magic, version, crc16). */
#define UBOT_SETTINGS_EEPROM_ADDR 0
#define UBOT_SETTINGS_MAGIC 0x5542
#define UBOT_SETTINGS_VERSION 1

/* AVR hardware watchdog timeout code (avr/wdt.h WDTO_*); 5 = 500 ms is too
 * long next to the command watchdog, 4 = 250 ms. The main loop kicks it every
 * iteration; a hang resets into coils-off. */
#define UBOT_HW_WATCHDOG_WDTO 4

#endif

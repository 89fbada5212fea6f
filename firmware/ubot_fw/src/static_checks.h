/*
 * static_checks.h - every compile-time consistency check of the firmware in
 * one place. Included by main.cpp and by the host tests.
 */
#ifndef UBOT_STATIC_CHECKS_H
#define UBOT_STATIC_CHECKS_H
#include <stddef.h>
#include "config.h"
#include "pins.h"
#include "wire/protocol_defs.h"
#include "synth.h"
#include "settings.h"

/* Synthesis timer: 8-bit CTC compare and an exact rate (frequency accuracy). */
static_assert(UBOT_SYNTH_TIMER_COMPARE <= 255, "synthesis compare must fit timer 2");
static_assert(UBOT_SYNTH_TIMER_PRESCALE * UBOT_SYNTH_RATE_HZ * (UBOT_SYNTH_TIMER_COMPARE + 1) == UBOT_F_CPU_HZ,
              "synthesis rate must divide F_CPU exactly");
static_assert(UBOT_SYNTH_RATE_HZ >= 5000, "issue requires >= 5 kHz synthesis");
static_assert(UBOT_SYNTH_RATE_HZ % 1000 == 0, "the clock derives ms from whole ticks");
static_assert(UBOT_SYNTH_RATE_HZ == 10000, "synth_increment_for_mhz() constant assumes 10 kHz");
static_assert((unsigned long long)UBOT_WATCHDOG_MAX_MS * UBOT_TICKS_PER_MS < (1ull << 31), "watchdog ticks fit 32 bits");
/* At least 40 samples per turn at the highest frequency. */
static_assert((long long)UBOT_F_MAX_ABS_MHZ * 40 <= (long long)UBOT_SYNTH_RATE_HZ * 1000, "too few samples per turn");
static_assert(UBOT_F_MAX_DEFAULT_MHZ <= UBOT_F_MAX_ABS_MHZ, "default f above absolute max");

/* PWM scaling: counts <-> Q15 conversions are exact shifts. */
static_assert((UBOT_PWM_PERIOD_COUNTS & (UBOT_PWM_PERIOD_COUNTS - 1)) == 0, "PWM period must be a power of two");
static_assert(UBOT_Q15_ONE == 32768 && UBOT_Q15_ONE % UBOT_PWM_PERIOD_COUNTS == 0, "Q15 must be a multiple of the PWM period");
static_assert(UBOT_DUTY_ABS_MAX_Q15 < UBOT_Q15_ONE, "duty ceiling must be below 100 %");
static_assert(UBOT_DUTY_LIMIT_DEFAULT_Q15 <= UBOT_DUTY_ABS_MAX_Q15, "default limit above ceiling");
/* U, W coefficients: |U| <= period << shift must fit int16. */
static_assert(SYNTH_UW_ONE <= 2048, "ISR products assume |U|,|W| <= 2048 (24-bit accumulator)");
static_assert(UBOT_PWM_PERIOD_COUNTS == 1024, "synth_isr.S writes OFF as 0x0400");
static_assert(UBOT_SINE_TABLE_BITS == 10, "synth_isr.S indexes the table with bits 31..22");
static_assert(UBOT_SINE_TABLE_BITS <= 16 && UBOT_SINE_TABLE_SIZE % 4 == 0, "quarter-turn offset must be exact");

/* Serial. */
static_assert((UBOT_RX_BUFFER_SIZE & (UBOT_RX_BUFFER_SIZE - 1)) == 0 && UBOT_RX_BUFFER_SIZE <= 256,
              "RX buffer must be a power of two <= 256");
static_assert((UBOT_TX_BUFFER_SIZE & (UBOT_TX_BUFFER_SIZE - 1)) == 0 && UBOT_TX_BUFFER_SIZE <= 256,
              "TX buffer must be a power of two <= 256");
static_assert(UBOT_TX_BUFFER_SIZE > UBOT_FRAME_ENCODED_MAX + 1, "a whole reply fits the TX buffer");
static_assert(UBOT_FRAME_ENCODED_MAX <= 255, "encoded frames are indexed by uint8_t");

/* Protocol: every ACK (header + the request's body) fits in a frame. */
#define UBOT_X_ACK_FITS(name, code, layout, size, body, fields)                                          \
  static_assert(UBOT_ACK_HEADER_BYTES + UBOT_BODY_##body##_BYTES <= UBOT_PAYLOAD_MAX, "ACK of " #name " too big"); \
  static_assert(size <= UBOT_PAYLOAD_MAX, "request " #name " too big");
UBOT_REQUEST_TABLE(UBOT_X_ACK_FITS)
#undef UBOT_X_ACK_FITS

/* Coils: six coils, two per axis, masks in one byte. */
static_assert(UBOT_COIL_COUNT == 2 * UBOT_AXIS_COUNT && UBOT_EN_MASK == 0x3F, "coil map");
/* The port masks that hal_avr.cpp sets as outputs cover exactly the 12 PWM pins of the table. */
struct static_checks_pin { char port; unsigned bit; };
#define UBOT_X_PIN(coil, side, timer, ch, port, bit) {(#port)[0], bit},
constexpr static_checks_pin static_checks_pins[] = {UBOT_PWM_TABLE(UBOT_X_PIN)};
#undef UBOT_X_PIN
constexpr unsigned static_checks_port_mask(char port, unsigned i = 0)
{
  return i == 2 * UBOT_COIL_COUNT ? 0u
         : ((static_checks_pins[i].port == port ? 1u << static_checks_pins[i].bit : 0u) |
            static_checks_port_mask(port, i + 1));
}
static_assert(sizeof static_checks_pins / sizeof static_checks_pins[0] == 2 * UBOT_COIL_COUNT, "12 PWM inputs");
static_assert(static_checks_port_mask('B') == UBOT_PWM_DDRB_MASK && static_checks_port_mask('E') == UBOT_PWM_DDRE_MASK &&
              static_checks_port_mask('H') == UBOT_PWM_DDRH_MASK && static_checks_port_mask('L') == UBOT_PWM_DDRL_MASK,
              "UBOT_PWM_DDRx_MASK must match UBOT_PWM_TABLE");
static_assert(__builtin_popcount(UBOT_PWM_DDRB_MASK) + __builtin_popcount(UBOT_PWM_DDRE_MASK) +
              __builtin_popcount(UBOT_PWM_DDRH_MASK) + __builtin_popcount(UBOT_PWM_DDRL_MASK) == 2 * UBOT_COIL_COUNT,
              "every PWM pin is on port B, E, H or L");
static_assert(sizeof(settings_t) < 64, "settings record must stay small");
#ifdef __AVR__
static_assert(sizeof(synth_params_t) == 14 && offsetof(synth_params_t, u) == 4 && offsetof(synth_params_t, w) == 10,
              "synth_isr.S hard-codes the parameter layout");
#endif
static_assert(UBOT_PAIR_OPPOSED_MASK <= 7, "one bit per axis");
static_assert(UBOT_POLARITY_DEFAULT <= 0x3F, "six coils");

#endif

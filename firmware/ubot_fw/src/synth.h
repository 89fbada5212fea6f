/*
 * synth.h - real-time field synthesis (paper eq. 1).
 *
 * B(t) = amplitude * (cos(wt) u + sin(wt) w) per axis, with
 *   u = [cos g cos a, -cos g sin a, sin g],  w = [sin a, cos a, 0].
 * The main loop (synth_service) folds amplitude, per-axis gain, axis sign and
 * the duty scale into integer coefficients U, W and publishes them with
 * interrupts masked (14 bytes, ~30 cycles). The interrupt only advances a
 * 32-bit phase accumulator, reads sin and cos from one table (cos = the same
 * table a quarter turn further) and does three multiply-adds. Parameter
 * changes never touch the phase: no phase jump.
 *
 * The interrupt is hand-written assembly on the AVR (synth_isr.S);
 * synth_tick() below is its bit-exact C model, used on the host by the unit
 * tests and the fuzzer.
 */
#ifndef UBOT_SYNTH_H
#define UBOT_SYNTH_H
#include <stdint.h>
#include <stdbool.h>
#include "config.h"
#include "pins.h"
#include "sine_table.h"

/* U and W are duty counts * 2 (Q1). Axis duty = high word of U*cos + W*sin
 * (products without the low-byte x low-byte term, rounded). */
#define SYNTH_UW_ONE (2 * UBOT_PWM_PERIOD_COUNTS)
/* Margin (counts) between the coefficient peak and the duty limit that
 * absorbs table and product rounding: |axis duty| <= limit always. */
#define SYNTH_LIMIT_MARGIN_COUNTS 3

typedef struct {
  uint32_t inc;        /* phase increment per tick (2^32 = one turn) */
  int16_t u[3];        /* cos coefficient per axis, Q1 duty counts */
  int16_t w[2];        /* sin coefficient for x and y (w_z is always 0) */
} synth_params_t;

/* Read by the ISR, written only by synth_publish() with interrupts masked.
 * extern "C" so that synth_isr.S can address them. */
extern "C" {
extern volatile synth_params_t synth_params;
extern volatile uint32_t synth_phase;
}

/* One product term of the ISR: (a*b - lo(a)*lo(b)) / 256, exactly. */
static inline int32_t synth_term(int16_t a, int16_t b)
{
  int32_t ah = (int8_t)(a >> 8), bh = (int8_t)(b >> 8);
  int32_t al = (uint8_t)a, bl = (uint8_t)b;
  return ah * bh * 256 + ah * bl + al * bh;
}

/* C model of the ISR: advances the phase, returns axis duty counts. */
static inline void synth_tick(int16_t out[3])
{
  uint32_t ph = synth_phase + synth_params.inc;
  synth_phase = ph;
  uint16_t idx = (uint16_t)(ph >> (32 - UBOT_SINE_TABLE_BITS));
  int16_t s = hal_pgm_read_i16(&sine_table[idx]);
  int16_t c = hal_pgm_read_i16(&sine_table[idx + UBOT_SINE_TABLE_SIZE / 4]);
  int32_t ax = 0x80 + synth_term(synth_params.u[0], c) + synth_term(synth_params.w[0], s);
  int32_t ay = 0x80 + synth_term(synth_params.u[1], c) + synth_term(synth_params.w[1], s);
  int32_t az = 0x80 + synth_term(synth_params.u[2], c);
  out[0] = (int16_t)(ax >> 8);
  out[1] = (int16_t)(ay >> 8);
  out[2] = (int16_t)(az >> 8);
}

void synth_init(void);
/* New field target. Angles in microradians, f in millihertz (sign = sense of
 * rotation), amplitude Q15 (32768 = 1). Ranges are checked by the caller. */
void synth_set_field(int32_t alpha_urad, int32_t gamma_urad, int32_t f_mhz, uint16_t amplitude_q15);
/* Immediate zero (no slew): all coefficients 0, phase kept. */
void synth_off(void);
/* Per-axis gains (Q15) and the coil polarity mask (bit i: coil i reversed).
 * Returns false (and changes nothing) if the mask is not realisable: the
 * relative polarity inside each pair is wiring (UBOT_PAIR_OPPOSED_MASK). */
bool synth_set_gains(const uint16_t gain_q15[3], uint8_t polarity);
bool synth_polarity_valid(uint8_t polarity);
/* Runtime duty limit (Q15), clamped to UBOT_DUTY_ABS_MAX_Q15. */
void synth_set_limit(uint16_t duty_limit_q15);
void synth_set_slew(uint16_t slew_q15_per_ms);
/* Advance the amplitude slew by elapsed_ms and publish new coefficients if
 * anything changed. Call from the main loop. */
void synth_service(uint16_t elapsed_ms);
bool synth_slewing(void);
/* True when the commanded peak exceeded the duty limit and was scaled down. */
bool synth_limited(void);
uint16_t synth_amplitude_now_q15(void);
uint16_t synth_amplitude_target_q15(void);
int32_t synth_frequency_mhz(void);
/* Duty limit in counts as applied. */
int16_t synth_limit_counts(void);
uint32_t synth_phase_read(void);
/* Phase increment for a frequency (exact rounding, 64-bit). */
uint32_t synth_increment_for_mhz(int32_t f_mhz);

#endif

/* synth.cpp - main-loop side of the synthesis: coefficients and slew. */
#include <math.h>
#include "synth.h"
#include "hal.h"
#include "wire/protocol_defs.h"
#include "hal_pgm.h"

extern "C" {
volatile synth_params_t synth_params;
volatile uint32_t synth_phase;
}

static struct {
  float u[3];            /* unit vectors of eq. 1 */
  float w[2];
  uint32_t inc;
  int32_t f_mhz;
  uint16_t amp_now_q15;
  uint16_t amp_target_q15;
  uint16_t gain_q15[3];
  uint8_t polarity;
  int16_t limit_counts;
  uint16_t slew_q15_per_ms;
  bool dirty;
  bool limited;
} st;

uint32_t synth_increment_for_mhz(int32_t f_mhz)
{
  /* inc = f * 2^32 / rate with f in mHz = f_mhz * (2^32 / (1000 * rate)).
   * The constant in 32.32 fixed point; a multiply instead of a 64-bit
   * division keeps SET_FIELD fast on the AVR. |f_mhz| <= 2.5e5 keeps the
   * product below 2^63 (rate checked in static_checks.h). */
  const int64_t SYNTH_INC_K = 1844674407371LL; /* round(2^64 / 1e7) */
  int64_t q = ((int64_t)f_mhz * SYNTH_INC_K + ((int64_t)1 << 31)) >> 32;
  return (uint32_t)q;
}

/* sin of a binary angle (2^32 = one turn) from the ISR's table with linear
 * interpolation: |error| < 2e-5, about 20x faster than sinf() on the AVR. */
static float synth_sin_bam(uint32_t p)
{
  p -= (uint32_t)1 << (31 - UBOT_SINE_TABLE_BITS); /* entries sit at half steps */
  uint16_t idx = (uint16_t)(p >> (32 - UBOT_SINE_TABLE_BITS));
  uint16_t frac = (uint16_t)(p >> (16 - UBOT_SINE_TABLE_BITS));
  int32_t a = hal_pgm_read_i16(&sine_table[idx]);
  int32_t b = hal_pgm_read_i16(&sine_table[idx + 1]);
  int32_t v = a + (int32_t)(((b - a) * (int32_t)frac) >> 16);
  return (float)v * (1.0f / 32767.0f);
}

/* microradians to a binary angle: urad * 2^32 / (2 pi 1e6), in 48.16 fixed point. */
static uint32_t synth_urad_to_bam(int32_t urad)
{
  const int64_t K = 44798134LL; /* round(2^48 / (2 pi 1e6)) */
  return (uint32_t)(((int64_t)urad * K) >> 16);
}

static void synth_publish(void)
{
  synth_params_t p;
  const float amp = (float)st.amp_now_q15 / 32768.0f;
  /* Largest coefficient magnitude sqrt(U^2 + W^2) allowed per axis (Q1). */
  float peak_max = 2.0f * (float)(st.limit_counts - SYNTH_LIMIT_MARGIN_COUNTS);
  if (peak_max < 0.0f) peak_max = 0.0f;
  bool limited = false;
  for (uint8_t a = 0; a < 3; a++) {
    float g = amp * ((float)st.gain_q15[a] / 32768.0f) * (float)SYNTH_UW_ONE;
    if (st.polarity & (1u << (2 * a))) g = -g;
    float uu = st.u[a] * g;
    float ww = (a < 2) ? st.w[a] * g : 0.0f;
    float peak2 = uu * uu + ww * ww;
    if (peak2 > peak_max * peak_max) {
      float k = peak_max / sqrtf(peak2);
      uu *= k;
      ww *= k;
      limited = true;
    }
    /* Truncate toward zero so that rounding can never raise the peak. */
    p.u[a] = (int16_t)uu;
    if (a < 2) p.w[a] = (int16_t)ww;
  }
  p.inc = st.inc;
  uint8_t s = hal_irq_save();
  synth_params.inc = p.inc;
  synth_params.u[0] = p.u[0];
  synth_params.u[1] = p.u[1];
  synth_params.u[2] = p.u[2];
  synth_params.w[0] = p.w[0];
  synth_params.w[1] = p.w[1];
  hal_irq_restore(s);
  st.limited = limited;
  st.dirty = false;
}

void synth_init(void)
{
  st.u[0] = st.u[1] = st.u[2] = 0.0f;
  st.w[0] = st.w[1] = 0.0f;
  st.inc = 0;
  st.f_mhz = 0;
  st.amp_now_q15 = 0;
  st.amp_target_q15 = 0;
  st.gain_q15[0] = st.gain_q15[1] = st.gain_q15[2] = UBOT_GAIN_DEFAULT_Q15;
  st.polarity = UBOT_POLARITY_DEFAULT;
  st.limit_counts = 0;
  st.slew_q15_per_ms = UBOT_SLEW_DEFAULT_Q15_PER_MS;
  st.limited = false;
  synth_phase = 0;
  synth_publish();
}

void synth_set_field(int32_t alpha_urad, int32_t gamma_urad, int32_t f_mhz, uint16_t amplitude_q15)
{
  const uint32_t quarter = (uint32_t)1 << 30;
  uint32_t a = synth_urad_to_bam(alpha_urad);
  uint32_t g = synth_urad_to_bam(gamma_urad);
  float ca = synth_sin_bam(a + quarter), sa = synth_sin_bam(a);
  float cg = synth_sin_bam(g + quarter), sg = synth_sin_bam(g);
  st.u[0] = cg * ca;
  st.u[1] = -cg * sa;
  st.u[2] = sg;
  st.w[0] = sa;
  st.w[1] = ca;
  st.f_mhz = f_mhz;
  st.inc = synth_increment_for_mhz(f_mhz);
  st.amp_target_q15 = amplitude_q15 > UBOT_AMPLITUDE_MAX_Q15 ? UBOT_AMPLITUDE_MAX_Q15 : amplitude_q15;
  st.dirty = true;
}

void synth_off(void)
{
  st.amp_now_q15 = 0;
  st.amp_target_q15 = 0;
  synth_publish();
}

bool synth_polarity_valid(uint8_t polarity)
{
  if (polarity & ~0x3F) return false;
  for (uint8_t a = 0; a < 3; a++) {
    uint8_t rel = (uint8_t)(((polarity >> (2 * a)) ^ (polarity >> (2 * a + 1))) & 1u);
    if (rel != ((UBOT_PAIR_OPPOSED_MASK >> a) & 1u)) return false;
  }
  return true;
}

bool synth_set_gains(const uint16_t gain_q15[3], uint8_t polarity)
{
  if (!synth_polarity_valid(polarity)) return false;
  for (uint8_t a = 0; a < 3; a++) {
    st.gain_q15[a] = gain_q15[a] > UBOT_GAIN_MAX_Q15 ? UBOT_GAIN_MAX_Q15 : gain_q15[a];
  }
  st.polarity = polarity;
  st.dirty = true;
  return true;
}

void synth_set_limit(uint16_t duty_limit_q15)
{
  if (duty_limit_q15 > UBOT_DUTY_ABS_MAX_Q15) duty_limit_q15 = UBOT_DUTY_ABS_MAX_Q15;
  st.limit_counts = (int16_t)(((uint32_t)duty_limit_q15 * UBOT_PWM_PERIOD_COUNTS) >> 15);
  st.dirty = true;
}

void synth_set_slew(uint16_t slew_q15_per_ms)
{
  st.slew_q15_per_ms = slew_q15_per_ms < UBOT_SLEW_MIN_Q15_PER_MS ? UBOT_SLEW_MIN_Q15_PER_MS : slew_q15_per_ms;
}

void synth_service(uint16_t elapsed_ms)
{
  if (st.amp_now_q15 != st.amp_target_q15 && elapsed_ms > 0) {
    uint32_t step = (uint32_t)st.slew_q15_per_ms * elapsed_ms;
    if (st.amp_now_q15 < st.amp_target_q15) {
      uint32_t n = (uint32_t)st.amp_now_q15 + step;
      st.amp_now_q15 = n > st.amp_target_q15 ? st.amp_target_q15 : (uint16_t)n;
    } else {
      st.amp_now_q15 = step >= (uint32_t)(st.amp_now_q15 - st.amp_target_q15)
                         ? st.amp_target_q15 : (uint16_t)(st.amp_now_q15 - step);
    }
    st.dirty = true;
  }
  if (st.dirty) {
    synth_publish();
  }
}

bool synth_slewing(void) { return st.amp_now_q15 != st.amp_target_q15; }
bool synth_limited(void) { return st.limited; }
uint16_t synth_amplitude_now_q15(void) { return st.amp_now_q15; }
uint16_t synth_amplitude_target_q15(void) { return st.amp_target_q15; }
int32_t synth_frequency_mhz(void) { return st.f_mhz; }
int16_t synth_limit_counts(void) { return st.limit_counts; }

uint32_t synth_phase_read(void)
{
  uint8_t s = hal_irq_save();
  uint32_t ph = synth_phase;
  hal_irq_restore(s);
  return ph;
}

/*
 * hal_pgm.h - the only hardware details the pure logic may see, as inline
 * seams: reading constant tables from flash and a fast signed 16x16->32
 * multiply. On the AVR they map to LPM and MULS/MULSU; on the host to plain C.
 */
#ifndef UBOT_HAL_PGM_H
#define UBOT_HAL_PGM_H
#include <stdint.h>

#ifdef __AVR__
#include <avr/pgmspace.h>
#define HAL_PROGMEM PROGMEM
__attribute__((always_inline)) static inline int16_t hal_pgm_read_i16(const int16_t *p) { return (int16_t)pgm_read_word(p); }

/* Signed 16x16 -> 32 multiply in 15 instructions (19 cycles), no libgcc call.
 * Cross products are sign-extended by decrementing the top byte when MULSU
 * leaves the carry (bit 15 of its result) set. */
__attribute__((always_inline)) static inline int32_t hal_mul_s16(int16_t a, int16_t b)
{
  int32_t r;
  uint8_t z;
  __asm__ (
    "clr   %[z]          \n\t"
    "muls  %B[a], %B[b]  \n\t"
    "movw  %C[r], r0     \n\t"
    "mul   %A[a], %A[b]  \n\t"
    "movw  %A[r], r0     \n\t"
    "mulsu %B[a], %A[b]  \n\t"
    "sbc   %D[r], %[z]   \n\t"
    "add   %B[r], r0     \n\t"
    "adc   %C[r], r1     \n\t"
    "adc   %D[r], %[z]   \n\t"
    "mulsu %B[b], %A[a]  \n\t"
    "sbc   %D[r], %[z]   \n\t"
    "add   %B[r], r0     \n\t"
    "adc   %C[r], r1     \n\t"
    "adc   %D[r], %[z]   \n\t"
    "clr   r1            \n\t"
    : [r] "=&r" (r), [z] "=&r" (z)
    : [a] "a" (a), [b] "a" (b));
  return r;
}
#else
#define HAL_PROGMEM
__attribute__((always_inline)) static inline int16_t hal_pgm_read_i16(const int16_t *p) { return *p; }
__attribute__((always_inline)) static inline int32_t hal_mul_s16(int16_t a, int16_t b) { return (int32_t)a * (int32_t)b; }
#endif

#endif

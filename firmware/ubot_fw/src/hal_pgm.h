/*
 * hal_pgm.h - the only hardware detail the pure logic may see, as an inline
 * seam: reading constant tables from flash (LPM on the AVR, a plain load on
 * the host).
 */
#ifndef UBOT_HAL_PGM_H
#define UBOT_HAL_PGM_H
#include <stdint.h>

#ifdef __AVR__
#include <avr/pgmspace.h>
#define HAL_PROGMEM PROGMEM
__attribute__((always_inline)) static inline int16_t hal_pgm_read_i16(const int16_t *p) { return (int16_t)pgm_read_word(p); }
#else
#define HAL_PROGMEM
__attribute__((always_inline)) static inline int16_t hal_pgm_read_i16(const int16_t *p) { return *p; }
#endif

#endif

/*
 * pins.h - the pin map of the ubot coil driver on an Arduino Mega 2560.
 *
 * Six coils (+x, -x, +y, -y, +z, -z), each on its own BTS7960 H-bridge with
 * two PWM inputs (RPWM, LPWM) and two enables (R_EN, L_EN). The 12 PWM inputs
 * are the 12 output-compare pins of the 16-bit timers 1, 3, 4, 5. All R_EN
 * are on PORTA, all L_EN on PORTC, so enabling/disabling is one write each.
 *
 *  coil  axis   RPWM            LPWM            R_EN        L_EN
 *  0     +x     OC1A  D11 PB5   OC1B  D12 PB6   D22 PA0     D37 PC0
 *  1     -x     OC1C  D13 PB7   OC3A  D5  PE3   D23 PA1     D36 PC1
 *  2     +y     OC3B  D2  PE4   OC3C  D3  PE5   D24 PA2     D35 PC2
 *  3     -y     OC4A  D6  PH3   OC4B  D7  PH4   D25 PA3     D34 PC3
 *  4     +z     OC4C  D8  PH5   OC5A  D46 PL3   D26 PA4     D33 PC4
 *  5     -z     OC5B  D45 PL4   OC5C  D44 PL5   D27 PA5     D32 PC5
 *
 * Fit 10 k pull-downs on the enable lines: during reset the pins float.
 * Register names are avr-libc's (<avr/io.h>); the emulator (firmware/emu/
 * pins.c) decodes the coil outputs from this same table, and static_checks.h
 * checks the port masks against it. Plain #defines only: synth_isr.S and the
 * emulator (C) include this file.
 */
#ifndef UBOT_PINS_H
#define UBOT_PINS_H

#define UBOT_AXIS_COUNT 3

/* Each PWM input: timer, compare channel, port letter, port bit. */
#define UBOT_COIL0_R 1, A, B, 5
#define UBOT_COIL0_L 1, B, B, 6
#define UBOT_COIL1_R 1, C, B, 7
#define UBOT_COIL1_L 3, A, E, 3
#define UBOT_COIL2_R 3, B, E, 4
#define UBOT_COIL2_L 3, C, E, 5
#define UBOT_COIL3_R 4, A, H, 3
#define UBOT_COIL3_L 4, B, H, 4
#define UBOT_COIL4_R 4, C, H, 5
#define UBOT_COIL4_L 5, A, L, 3
#define UBOT_COIL5_R 5, B, L, 4
#define UBOT_COIL5_L 5, C, L, 5

/* X(coil, side, timer, channel, port, bit) for the 12 inputs in coil order
 * (coil c: entry 2c = RPWM, 2c + 1 = LPWM). */
#define UBOT_PWM_ROW(X, coil, side, ...) X(coil, side, __VA_ARGS__)
#define UBOT_PWM_TABLE(X) \
  UBOT_PWM_ROW(X, 0, R, UBOT_COIL0_R) UBOT_PWM_ROW(X, 0, L, UBOT_COIL0_L) \
  UBOT_PWM_ROW(X, 1, R, UBOT_COIL1_R) UBOT_PWM_ROW(X, 1, L, UBOT_COIL1_L) \
  UBOT_PWM_ROW(X, 2, R, UBOT_COIL2_R) UBOT_PWM_ROW(X, 2, L, UBOT_COIL2_L) \
  UBOT_PWM_ROW(X, 3, R, UBOT_COIL3_R) UBOT_PWM_ROW(X, 3, L, UBOT_COIL3_L) \
  UBOT_PWM_ROW(X, 4, R, UBOT_COIL4_R) UBOT_PWM_ROW(X, 4, L, UBOT_COIL4_L) \
  UBOT_PWM_ROW(X, 5, R, UBOT_COIL5_R) UBOT_PWM_ROW(X, 5, L, UBOT_COIL5_L)

/* Compare register of an input (used by hal_avr.cpp and synth_isr.S). */
#define UBOT_PWM_APPLY(m, ...) m(__VA_ARGS__)
#define UBOT_PWM_OCR_OF(timer, ch, port, bit) OCR##timer##ch
#define UBOT_COIL0_RPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL0_R)
#define UBOT_COIL0_LPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL0_L)
#define UBOT_COIL1_RPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL1_R)
#define UBOT_COIL1_LPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL1_L)
#define UBOT_COIL2_RPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL2_R)
#define UBOT_COIL2_LPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL2_L)
#define UBOT_COIL3_RPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL3_R)
#define UBOT_COIL3_LPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL3_L)
#define UBOT_COIL4_RPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL4_R)
#define UBOT_COIL4_LPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL4_L)
#define UBOT_COIL5_RPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL5_R)
#define UBOT_COIL5_LPWM UBOT_PWM_APPLY(UBOT_PWM_OCR_OF, UBOT_COIL5_L)

/* Data-direction bits of the 12 PWM pins, per port (checked against the table). */
#define UBOT_PWM_DDRB_MASK ((1 << 5) | (1 << 6) | (1 << 7))
#define UBOT_PWM_DDRE_MASK ((1 << 3) | (1 << 4) | (1 << 5))
#define UBOT_PWM_DDRH_MASK ((1 << 3) | (1 << 4) | (1 << 5))
#define UBOT_PWM_DDRL_MASK ((1 << 3) | (1 << 4) | (1 << 5))

/* Enable lines: the port letter of all R_EN and of all L_EN; bit i of each
 * port = coil i. */
#define UBOT_EN_R A
#define UBOT_EN_L C
#define UBOT_EN_MASK 0x3F
#define UBOT_PINS_CAT_(a, b) a##b
#define UBOT_PINS_CAT(a, b) UBOT_PINS_CAT_(a, b)
#define UBOT_EN_R_PORT UBOT_PINS_CAT(PORT, UBOT_EN_R)
#define UBOT_EN_R_DDR UBOT_PINS_CAT(DDR, UBOT_EN_R)
#define UBOT_EN_L_PORT UBOT_PINS_CAT(PORT, UBOT_EN_L)
#define UBOT_EN_L_DDR UBOT_PINS_CAT(DDR, UBOT_EN_L)

/* Wiring: bit a set means coil 2a+1 is connected reversed relative to coil
 * 2a, so the ISR drives it with the opposite sign (the pair's fields add).
 * Fixed at build time because it is part of the harness; a reversed pair as a
 * whole (both coils) is runtime calibration (polarity mask, bit 2a). */
#define UBOT_PAIR_OPPOSED_MASK 0x0

/* Axis of each coil: coils 2a and 2a+1 form the pair of axis a. */
#define UBOT_COIL_AXIS(coil) ((coil) >> 1)

/* Interrupt vectors the emulator times by default: the synthesis tick and the
 * UART0 receive interrupt (avr-libc vector numbers). */
#define UBOT_SYNTH_VECTOR_NUM TIMER2_COMPA_vect_num
#define UBOT_RX_VECTOR_NUM USART0_RX_vect_num

#endif

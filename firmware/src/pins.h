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
 * The emulator (firmware/emu) decodes the same table; keep them in step.
 */
#ifndef UBOT_PINS_H
#define UBOT_PINS_H

#define UBOT_COIL_COUNT 6
#define UBOT_AXIS_COUNT 3

/* Compare registers per coil (AVR register names, used in hal_avr.cpp). */
#define UBOT_COIL0_RPWM OCR1A
#define UBOT_COIL0_LPWM OCR1B
#define UBOT_COIL1_RPWM OCR1C
#define UBOT_COIL1_LPWM OCR3A
#define UBOT_COIL2_RPWM OCR3B
#define UBOT_COIL2_LPWM OCR3C
#define UBOT_COIL3_RPWM OCR4A
#define UBOT_COIL3_LPWM OCR4B
#define UBOT_COIL4_RPWM OCR4C
#define UBOT_COIL4_LPWM OCR5A
#define UBOT_COIL5_RPWM OCR5B
#define UBOT_COIL5_LPWM OCR5C

/* Data-direction bits of the 12 PWM pins. */
#define UBOT_PWM_DDRB_MASK ((1 << 5) | (1 << 6) | (1 << 7))
#define UBOT_PWM_DDRE_MASK ((1 << 3) | (1 << 4) | (1 << 5))
#define UBOT_PWM_DDRH_MASK ((1 << 3) | (1 << 4) | (1 << 5))
#define UBOT_PWM_DDRL_MASK ((1 << 3) | (1 << 4) | (1 << 5))

/* Enable lines: bit i of each port = coil i. */
#define UBOT_EN_R_PORT PORTA
#define UBOT_EN_R_DDR DDRA
#define UBOT_EN_L_PORT PORTC
#define UBOT_EN_L_DDR DDRC
#define UBOT_EN_MASK 0x3F

/* Wiring: bit a set means coil 2a+1 is connected reversed relative to coil
 * 2a, so the ISR drives it with the opposite sign (the pair's fields add).
 * Fixed at build time because it is part of the harness; a reversed pair as a
 * whole (both coils) is runtime calibration (polarity mask, bit 2a). */
#define UBOT_PAIR_OPPOSED_MASK 0x0

/* Axis of each coil: coils 2a and 2a+1 form the pair of axis a. */
#define UBOT_COIL_AXIS(coil) ((coil) >> 1)

#endif

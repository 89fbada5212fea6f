/*
 * synth_isr.S - the synthesis interrupt (TIMER2_COMPA, UBOT_SYNTH_RATE_HZ).
 *
 * Bit-exact with synth_tick() in synth.h (its C model, used on the host):
 *   phase += inc                              (32-bit accumulator)
 *   s = table[phase>>22], c = table[(phase>>22) + 256]
 *   v_x = (0x80 + T(Ux, c) + T(Wx, s)) >> 8    T(a,b) = (a*b - lo(a)lo(b))/256
 *   v_y = (0x80 + T(Uy, c) + T(Wy, s)) >> 8    (24-bit accumulator, rounded)
 *   v_z = (0x80 + T(Uz, c)) >> 8
 * then per axis both coils get |v| on the side given by the sign (inverted
 * fast PWM: OCR = 1024 - |v|, the other side OCR = 1024 = constant low).
 * GPIOR0 bit a remembers the last sign of axis a so the idle side is only
 * rewritten when the direction flips. GPIOR1 counts ticks (hal_ticks()).
 *
 * Cycle count, from vector dispatch to the end of reti, measured in simavr by
 * bench/firmware/run_bench.py (`make -f firmware/firmware.mk firmware-bench`):
 *   min 268, median 270, max 285 cycles (10 kHz: 16.9 % of the CPU);
 *   the float sin/cos update of bench/firmware/float_ref: median 10268 (38x).
 * Static count of the steady path: 8 entry + 27 save + 28 phase + 25 table
 * + 100 products + 55 outputs + 3 tick + 27 restore + 5 reti = 278.
 *
 * Register use: r18:19 sin, r20:21 cos, r22:23 coefficient / on-time,
 * r25:r24:r31 24-bit accumulator, r30 zero, r0:r1 products.
 */
#include <avr/io.h>
#include "config.h"
#include "pins.h"

/* Byte offset of cos from sin in the table: a quarter turn of 16-bit
 * entries, minus the 2 bytes already stepped by lpm Z+ (static_checks.h). */
#define COS_STEP_BYTES 510

/* synth_params layout (checked in static_checks.h). */
#define P_INC (synth_params + 0)
#define P_U0 (synth_params + 4)
#define P_U1 (synth_params + 6)
#define P_U2 (synth_params + 8)
#define P_W0 (synth_params + 10)
#define P_W1 (synth_params + 12)

/* acc24 = 0x80 + T(coef, b): first product of an axis. */
.macro PRODUCT_FIRST coef, bl, bh
    lds   r22, \coef
    lds   r23, \coef + 1
    muls  r23, \bh
    movw  r24, r0
    ldi   r31, 0x80
    mulsu r23, \bl
    sbc   r25, r30
    add   r31, r0
    adc   r24, r1
    adc   r25, r30
    mulsu \bh, r22
    sbc   r25, r30
    add   r31, r0
    adc   r24, r1
    adc   r25, r30
.endm

/* acc24 += T(coef, b). */
.macro PRODUCT_NEXT coef, bl, bh
    lds   r22, \coef
    lds   r23, \coef + 1
    muls  r23, \bh
    add   r24, r0
    adc   r25, r1
    mulsu r23, \bl
    sbc   r25, r30
    add   r31, r0
    adc   r24, r1
    adc   r25, r30
    mulsu \bh, r22
    sbc   r25, r30
    add   r31, r0
    adc   r24, r1
    adc   r25, r30
.endm

.macro STORE16 reg, hi, lo
    sts   \reg + 1, \hi
    sts   \reg, \lo
.endm

/* Outputs of one axis from v = r25:r24. opp = coil b reversed (wiring).
 * ra..lb are data-space addresses of the 16-bit compare registers; the high
 * byte is written first (TEMP register). */
.macro AXIS_OUT bit, opp, ra, la, rb, lb
    sbrc  r25, 7
    rjmp  .Lneg\@
    ldi   r22, 0
    ldi   r23, 4
    sub   r22, r24
    sbc   r23, r25
    sbic  _SFR_IO_ADDR(GPIOR0), \bit
    rjmp  .Lposflip\@
.Lposw\@:
    STORE16 \ra, r23, r22
    .if \opp
    STORE16 \lb, r23, r22
    .else
    STORE16 \rb, r23, r22
    .endif
    rjmp  .Ldone\@
.Lposflip\@:
    cbi   _SFR_IO_ADDR(GPIOR0), \bit
    ldi   r31, 4
    STORE16 \la, r31, r30
    .if \opp
    STORE16 \rb, r31, r30
    .else
    STORE16 \lb, r31, r30
    .endif
    rjmp  .Lposw\@
.Lneg\@:
    ldi   r22, 0
    ldi   r23, 4
    add   r22, r24
    adc   r23, r25
    sbis  _SFR_IO_ADDR(GPIOR0), \bit
    rjmp  .Lnegflip\@
.Lnegw\@:
    STORE16 \la, r23, r22
    .if \opp
    STORE16 \rb, r23, r22
    .else
    STORE16 \lb, r23, r22
    .endif
    rjmp  .Ldone\@
.Lnegflip\@:
    sbi   _SFR_IO_ADDR(GPIOR0), \bit
    ldi   r31, 4
    STORE16 \ra, r31, r30
    .if \opp
    STORE16 \lb, r31, r30
    .else
    STORE16 \rb, r31, r30
    .endif
    rjmp  .Lnegw\@
.Ldone\@:
.endm

    .section .text.synth_isr, "ax", @progbits
    .global TIMER2_COMPA_vect
TIMER2_COMPA_vect:
    push  r0
    in    r0, _SFR_IO_ADDR(SREG)
    push  r0
    push  r1
    push  r18
    push  r19
    push  r20
    push  r21
    push  r22
    push  r23
    push  r24
    push  r25
    push  r30
    push  r31

    /* phase += inc; phase in r22..r25 */
    lds   r22, synth_phase
    lds   r23, synth_phase + 1
    lds   r24, synth_phase + 2
    lds   r25, synth_phase + 3
    lds   r18, P_INC
    lds   r19, P_INC + 1
    lds   r20, P_INC + 2
    lds   r21, P_INC + 3
    add   r22, r18
    adc   r23, r19
    adc   r24, r20
    adc   r25, r21
    sts   synth_phase, r22
    sts   synth_phase + 1, r23
    sts   synth_phase + 2, r24
    sts   synth_phase + 3, r25

    /* Z = sine_table + 2 * (phase >> 22) */
    mov   r30, r24
    swap  r30
    lsr   r30
    andi  r30, 0x06
    ldi   r31, 8
    mul   r25, r31
    or    r0, r30
    movw  r30, r0
    subi  r30, lo8(-(sine_table))
    sbci  r31, hi8(-(sine_table))
    lpm   r18, Z+
    lpm   r19, Z+
    subi  r30, lo8(-(COS_STEP_BYTES))
    sbci  r31, hi8(-(COS_STEP_BYTES))
    lpm   r20, Z+
    lpm   r21, Z
    clr   r30

    PRODUCT_FIRST P_U0, r20, r21
    PRODUCT_NEXT  P_W0, r18, r19
    AXIS_OUT 0, (UBOT_PAIR_OPPOSED_MASK & 1), UBOT_COIL0_RPWM, UBOT_COIL0_LPWM, UBOT_COIL1_RPWM, UBOT_COIL1_LPWM

    PRODUCT_FIRST P_U1, r20, r21
    PRODUCT_NEXT  P_W1, r18, r19
    AXIS_OUT 1, ((UBOT_PAIR_OPPOSED_MASK >> 1) & 1), UBOT_COIL2_RPWM, UBOT_COIL2_LPWM, UBOT_COIL3_RPWM, UBOT_COIL3_LPWM

    PRODUCT_FIRST P_U2, r20, r21
    AXIS_OUT 2, ((UBOT_PAIR_OPPOSED_MASK >> 2) & 1), UBOT_COIL4_RPWM, UBOT_COIL4_LPWM, UBOT_COIL5_RPWM, UBOT_COIL5_LPWM

    in    r0, _SFR_IO_ADDR(GPIOR1)
    inc   r0
    out   _SFR_IO_ADDR(GPIOR1), r0

    pop   r31
    pop   r30
    pop   r25
    pop   r24
    pop   r23
    pop   r22
    pop   r21
    pop   r20
    pop   r19
    pop   r18
    pop   r1
    pop   r0
    out   _SFR_IO_ADDR(SREG), r0
    pop   r0
    reti

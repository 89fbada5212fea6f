/*
 * pins.c - the coil channel map of the emulator, taken from the firmware's own
 * pin map (firmware/ubot_fw/src/pins.h) and avr-libc's register map of the chip
 * (<avr/iom2560.h>, found through -idirafter so that the host's libc headers
 * win). This file includes no simavr header: avr-libc's register macros stay
 * out of the rest of the emulator.
 */
#include <stdint.h>

/* Data-space addresses, the way avr-libc's assembler mode sees them. */
#define _AVR_IO_H_ 1
#define _SFR_MEM8(a) (a)
#define _SFR_MEM16(a) (a)
#define _SFR_IO8(a) ((a) + 0x20)
#define _SFR_IO16(a) ((a) + 0x20)
#define _BV(b) (1u << (b))
#include <avr/iom2560.h>
#include "channels.h"
#include "pins.h"

#define EMU_X_CHANNEL(coil, side, timer, ch, port, bit) \
  {TCCR##timer##A, TCCR##timer##B, ICR##timer, OCR##timer##A, OCR##timer##ch, COM##timer##ch##0, PORT##port, bit},
const emu_channel_t emu_channels[] = {UBOT_PWM_TABLE(EMU_X_CHANNEL)};
_Static_assert(sizeof emu_channels / sizeof emu_channels[0] == 12, "12 coil inputs");

const uint16_t emu_en_r_port = UBOT_EN_R_PORT;
const uint16_t emu_en_l_port = UBOT_EN_L_PORT;
const uint8_t emu_en_mask = UBOT_EN_MASK;
#define EMU_STR_(x) #x
#define EMU_STR(x) EMU_STR_(x)
const char emu_en_letters[3] = EMU_STR(UBOT_EN_R) EMU_STR(UBOT_EN_L);
const uint16_t emu_ucsr0b = UCSR0B;
const int emu_rxen0_bit = RXEN0;
const int emu_synth_vector = UBOT_SYNTH_VECTOR_NUM;
const int emu_rx_vector = UBOT_RX_VECTOR_NUM;

/* channels.h - the emulator's coil channel map (pins.c), without simavr or
 * avr-libc headers, so that pins.c can include avr-libc's register map. */
#ifndef UBOT_EMU_CHANNELS_H
#define UBOT_EMU_CHANNELS_H
#include <stdint.h>

#define EMU_COILS 6
#define EMU_CHANNELS (2 * EMU_COILS)

/* One compare channel per coil input, data-space addresses. */
typedef struct {
  uint16_t tccra, tccrb, icr, ocra, ocr; /* ocra: TOP in modes 9, 11, 15 */
  int com_shift;  /* COMnx0 bit position in TCCRnA */
  uint16_t port;  /* PORTx of the pin */
  int bit;
} emu_channel_t;
extern const emu_channel_t emu_channels[EMU_CHANNELS]; /* coil c: 2c = RPWM, 2c + 1 = LPWM */
extern const uint16_t emu_en_r_port, emu_en_l_port;     /* enable ports (bit c = coil c) */
extern const uint8_t emu_en_mask;
extern const char emu_en_letters[3];                    /* their port letters, R then L */
extern const uint16_t emu_ucsr0b;
extern const int emu_rxen0_bit;
extern const int emu_synth_vector, emu_rx_vector;

#endif

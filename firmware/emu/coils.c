/*
 * coils.c - coil outputs decoded from the registers, never from pin waveforms
 * (simavr does not simulate the phase-correct PWM of analogWrite).
 *
 * Per compare channel: COM=0 or the timer stopped -> pin level from PORT;
 * COM=2 (non-inverting) -> min(OCR+1, TOP+1)/(TOP+1) in fast PWM,
 * OCR/TOP in phase-correct modes; COM=3 (inverting) -> (TOP-OCR)/(TOP+1),
 * 0 if OCR > TOP. A coil's drive is R - L when both its enables are high,
 * else 0 (bridge high impedance).
 */
#include "emu.h"

static double channel_duty(const emu_channel_t *ch)
{
  uint8_t a = avr->data[ch->tccra];
  uint8_t b = avr->data[ch->tccrb];
  int com = (a >> ch->com_shift) & 3;
  int wgm = (a & 3) | ((b >> 1) & 0xC);
  if (com == 0 || (b & 7) == 0) {
    return (avr->data[ch->port] >> ch->bit) & 1 ? 1.0 : 0.0;
  }
  uint32_t top;
  switch (wgm) {
    case 1: case 5: top = 0xFF; break;
    case 2: case 6: top = 0x1FF; break;
    case 3: case 7: top = 0x3FF; break;
    case 8: case 10: case 12: case 14: top = emu_rd16(ch->icr); break;
    case 9: case 11: case 15: top = emu_rd16(ch->ocra); break;
    default: top = 0xFFFF; break;
  }
  uint32_t ocr = emu_rd16(ch->ocr);
  if (com == 2) {
    if (wgm == 1 || wgm == 2 || wgm == 3 || wgm == 8 || wgm == 9 || wgm == 10 || wgm == 11) {
      return (double)(ocr < top ? ocr : top) / (double)top; /* phase correct */
    }
    return (double)((ocr + 1 < top + 1) ? ocr + 1 : top + 1) / (double)(top + 1);
  }
  if (com == 3) {
    return ocr > top ? 0.0 : (double)(top - ocr) / (double)(top + 1);
  }
  return 0.0; /* toggle mode: not used */
}

void coils_read(double drive[EMU_COILS], double r[EMU_COILS], double l[EMU_COILS], int en_r[EMU_COILS],
                int en_l[EMU_COILS])
{
  uint8_t pr = avr->data[emu_en_r_port], pl = avr->data[emu_en_l_port];
  for (int c = 0; c < EMU_COILS; c++) {
    r[c] = channel_duty(&emu_channels[2 * c]);
    l[c] = channel_duty(&emu_channels[2 * c + 1]);
    en_r[c] = (pr >> c) & 1;
    en_l[c] = (pl >> c) & 1;
    drive[c] = (en_r[c] && en_l[c]) ? r[c] - l[c] : 0.0;
  }
}

void coils_raw(uint16_t out[EMU_CHANNELS + 2])
{
  for (int i = 0; i < EMU_CHANNELS; i++) out[i] = emu_rd16(emu_channels[i].ocr);
  out[EMU_CHANNELS] = avr->data[emu_en_r_port] & emu_en_mask;
  out[EMU_CHANNELS + 1] = avr->data[emu_en_l_port] & emu_en_mask;
}

int coils_enabled(void)
{
  return (avr->data[emu_en_r_port] & avr->data[emu_en_l_port] & emu_en_mask) != 0;
}

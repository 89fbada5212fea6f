/* sine_table.h - Q15 sine table, 2^UBOT_SINE_TABLE_BITS entries (flash). */
#ifndef UBOT_SINE_TABLE_H
#define UBOT_SINE_TABLE_H
#include <stdint.h>
#include "config.h"
#include "hal_pgm.h"

#define UBOT_SINE_TABLE_ENTRIES (UBOT_SINE_TABLE_SIZE + UBOT_SINE_TABLE_SIZE / 4)
extern const int16_t sine_table[UBOT_SINE_TABLE_ENTRIES] HAL_PROGMEM;

#endif

/*
 * emu.h - ubot_emu: the real ubot firmware .elf on libsimavr (ATmega2560).
 * Shared state and the interface between its modules:
 *   main.c      options, set-up, the run loop (time, lockstep, resets)
 *   pins.c      the coil channel map (channels.h), from firmware/ubot_fw/src/pins.h + avr-libc
 *   coils.c     coil outputs decoded from the timer and port registers
 *   bridge.c    UART0 <-> pty (and the unplugged line)
 *   probes.c    interrupt timing, latency, trace and drive stream recording
 *   side.c      the JSON-lines side channel on stdin/stdout (docs/firmware.md)
 */
#ifndef UBOT_EMU_H
#define UBOT_EMU_H
#include <stdint.h>
#include <stdio.h>
#include <sim_avr.h>

extern avr_t *avr;
extern FILE *emu_side;   /* the side channel (JSON lines) */

#include "channels.h"

/* ---- coils.c ---- */
static inline uint16_t emu_rd16(uint16_t a) { return (uint16_t)(avr->data[a] | (avr->data[a + 1] << 8)); }
/* Per coil: duty of each input, enables, drive (= r - l if both enables are high, else 0). */
void coils_read(double drive[EMU_COILS], double r[EMU_COILS], double l[EMU_COILS], int en_r[EMU_COILS],
                int en_l[EMU_COILS]);
/* The 12 compare registers and the two enable ports (masked). */
void coils_raw(uint16_t out[EMU_CHANNELS + 2]);
/* True while any coil has both enables high. */
int coils_enabled(void);

/* ---- bridge.c ---- */
extern char bridge_pty_name[128];
extern int bridge_unplugged;
void bridge_open(void);
void bridge_attach(void);   /* UART0 irqs */
void bridge_service(void);  /* move bytes both ways */

/* ---- probes.c ---- */
#define EMU_HIST_MAX 16384
typedef struct {
  uint64_t count, sum, min, max;
  uint32_t hist[EMU_HIST_MAX];
  uint64_t overflow;
} emu_stat_t;
typedef struct {
  emu_stat_t isr, probe;
  uint64_t since, rx_bytes, tx_bytes, last_rx_cycle, last_rx_isr_cycle, last_tx_cycle, coils_on_cycle,
      coils_off_cycle, resets;
  double max_channel_duty, max_abs_drive;
  int isr_running;
} emu_probes_t;
extern emu_probes_t probes;
void probes_attach(int isr_vector, int rx_vector, char probe_port, int probe_bit);
void probes_reset_stats(void);
uint64_t probes_median(const emu_stat_t *s);
void probes_uart_byte(uint8_t b); /* a byte went into UART0 */
void probes_uart_out(void);       /* a byte came out of UART0 */
/* latency_arm, trace N K [ADDR LEN], stream K: 0 on success. */
void probes_latency_arm(void);
int probes_trace_start(int n, int k, unsigned addr, unsigned len);
int probes_stream(int k);
void probes_print_latency(void);
void probes_print_trace(void);
void probes_print_drain(void); /* and clears the stream */

/* ---- side.c ---- */
extern int side_lockstep, side_run_pending;
extern uint64_t side_run_target;
extern int side_hang_pending, side_hang_active;
/* Read and answer side-channel commands; 1 when asked to quit or stdin closed. */
int side_service(void);
void side_hang_service(void);  /* install a pending hang (between instructions) */
void side_on_reset(void);      /* the chip reset: undo the hang */

#endif

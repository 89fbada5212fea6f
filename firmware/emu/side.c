/*
 * side.c - the side channel: one command per line on stdin, one JSON reply
 * line each on the private stdout (docs/firmware.md lists the commands).
 */
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "emu.h"

int side_lockstep, side_run_pending;
uint64_t side_run_target;
int side_hang_pending, side_hang_active;
static avr_flashaddr_t hang_pc;
static uint8_t hang_saved[2];

/* The hang hook: the next main-program instruction becomes a jump to itself
 * (rjmp .-2), restored when the chip resets. */
void side_hang_service(void)
{
  if (side_hang_pending && !probes.isr_running && avr->pc >= 0x100) {
    hang_pc = avr->pc;
    hang_saved[0] = avr->flash[hang_pc];
    hang_saved[1] = avr->flash[hang_pc + 1];
    avr->flash[hang_pc] = 0xFF;
    avr->flash[hang_pc + 1] = 0xCF;
    side_hang_pending = 0;
    side_hang_active = 1;
  }
}

void side_on_reset(void)
{
  if (side_hang_active) {
    avr->flash[hang_pc] = hang_saved[0];
    avr->flash[hang_pc + 1] = hang_saved[1];
    side_hang_active = 0;
  }
}

static void print_stat(const char *name, const emu_stat_t *s)
{
  fprintf(emu_side, "\"%s\": {\"count\": %llu, \"min\": %llu, \"median\": %llu, \"max\": %llu, \"sum\": %llu}",
          name, (unsigned long long)s->count, (unsigned long long)(s->count ? s->min : 0),
          (unsigned long long)probes_median(s), (unsigned long long)s->max, (unsigned long long)s->sum);
}

static void cmd_coils(void)
{
  double drive[EMU_COILS], r[EMU_COILS], l[EMU_COILS];
  int er[EMU_COILS], el[EMU_COILS];
  coils_read(drive, r, l, er, el);
  fprintf(emu_side, "{\"cycle\": %llu, \"t_s\": %.9f, \"coils\": [", (unsigned long long)avr->cycle,
          (double)avr->cycle / avr->frequency);
  for (int c = 0; c < EMU_COILS; c++) {
    fprintf(emu_side, "%s{\"r\": %.6f, \"l\": %.6f, \"en_r\": %d, \"en_l\": %d, \"drive\": %.6f}", c ? ", " : "",
            r[c], l[c], er[c], el[c], drive[c]);
  }
  fprintf(emu_side, "], \"ocr\": [");
  for (int i = 0; i < EMU_CHANNELS; i++) fprintf(emu_side, "%s%u", i ? ", " : "", emu_rd16(emu_channels[i].ocr));
  fprintf(emu_side, "]}\n");
}

static void cmd_stats(void)
{
  uint64_t elapsed = avr->cycle - probes.since;
  fprintf(emu_side, "{\"cycle\": %llu, \"elapsed_cycles\": %llu, ", (unsigned long long)avr->cycle,
          (unsigned long long)elapsed);
  print_stat("isr", &probes.isr);
  fprintf(emu_side, ", ");
  print_stat("probe", &probes.probe);
  fprintf(emu_side,
          ", \"isr_cpu\": %.6f, \"max_channel_duty\": %.6f, \"max_abs_drive\": %.6f, \"rx_bytes\": %llu, "
          "\"tx_bytes\": %llu, \"last_rx_cycle\": %llu, \"last_rx_isr_cycle\": %llu, \"last_tx_cycle\": %llu, "
          "\"coils_on_cycle\": %llu, \"coils_off_cycle\": %llu, \"resets\": %llu, \"hang_active\": %s}\n",
          elapsed ? (double)probes.isr.sum / (double)elapsed : 0.0, probes.max_channel_duty, probes.max_abs_drive,
          (unsigned long long)probes.rx_bytes, (unsigned long long)probes.tx_bytes,
          (unsigned long long)probes.last_rx_cycle, (unsigned long long)probes.last_rx_isr_cycle,
          (unsigned long long)probes.last_tx_cycle, (unsigned long long)probes.coils_on_cycle,
          (unsigned long long)probes.coils_off_cycle, (unsigned long long)probes.resets,
          side_hang_active ? "true" : "false");
}

static void ok(void) { fprintf(emu_side, "{\"ok\": true}\n"); }

static int handle_line(const char *s)
{
  int n, k;
  unsigned addr = 0, len = 0;
  unsigned long long c;
  if (!strcmp(s, "coils")) cmd_coils();
  else if (!strcmp(s, "stats")) cmd_stats();
  else if (!strcmp(s, "reset_stats")) { probes_reset_stats(); ok(); }
  else if (sscanf(s, "trace %d %d %i %u", &n, &k, (int *)&addr, &len) >= 2) {
    if (probes_trace_start(n, k, addr, len) == 0) ok();
    else fprintf(emu_side, "{\"error\": \"bad trace arguments\"}\n");
  } else if (!strcmp(s, "trace_get")) probes_print_trace();
  else if (!strcmp(s, "latency_arm")) { probes_latency_arm(); ok(); }
  else if (!strcmp(s, "latency")) probes_print_latency();
  else if (sscanf(s, "stream %d", &k) == 1 && k >= 0) {
    if (probes_stream(k) == 0) ok();
    else fprintf(emu_side, "{\"error\": \"out of memory\"}\n");
  } else if (!strcmp(s, "drain")) probes_print_drain();
  else if (sscanf(s, "lockstep %d", &k) == 1 && (k == 0 || k == 1)) {
    side_lockstep = k;
    side_run_target = avr->cycle;
    side_run_pending = 0;
    fprintf(emu_side, "{\"ok\": true, \"cycle\": %llu}\n", (unsigned long long)avr->cycle);
  } else if (sscanf(s, "run_until %llu", &c) == 1 && side_lockstep) {
    if (side_run_pending) probes_print_drain(); /* one reply per command, even for a superseded run */
    side_run_target = c;
    if (avr->cycle >= side_run_target) probes_print_drain(); /* already there */
    else side_run_pending = 1;                                /* replies when it gets there */
  } else if (!strcmp(s, "unplug")) { bridge_unplugged = 1; ok(); }
  else if (!strcmp(s, "plug")) { bridge_unplugged = 0; ok(); }
  else if (!strcmp(s, "hang")) { side_hang_pending = 1; ok(); }
  else if (!strcmp(s, "quit")) { ok(); fflush(emu_side); return 1; }
  else fprintf(emu_side, "{\"error\": \"unknown command\"}\n");
  fflush(emu_side);
  return 0;
}

int side_service(void)
{
  static char line[256];
  static size_t line_len;
  struct pollfd p = {0, POLLIN, 0};
  while (poll(&p, 1, 0) > 0) {
    if (p.revents & (POLLERR | POLLNVAL)) return 1;
    char buf[256];
    ssize_t n = read(0, buf, sizeof buf);
    if (n <= 0) return 1;
    for (ssize_t i = 0; i < n; i++) {
      if (buf[i] == '\n') {
        line[line_len] = 0;
        if (line_len && line[line_len - 1] == '\r') line[line_len - 1] = 0;
        line_len = 0;
        if (handle_line(line)) return 1;
      } else if (line_len + 1 < sizeof line) {
        line[line_len++] = buf[i];
      }
    }
  }
  return 0;
}

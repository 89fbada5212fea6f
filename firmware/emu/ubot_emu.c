/*
 * ubot_emu - runs the real ubot firmware .elf on libsimavr (ATmega2560).
 *
 * UART0 is bridged to a pseudo-terminal by a small single-threaded bridge in
 * this file (bytes go in only while the UART signals XON, so nothing is lost
 * however fast the host writes; simavr's threaded uart_pty part stalled
 * under a byte storm). The side
 * channel is this process's stdin/stdout, one JSON object per line:
 *   first line (unprompted): {"pty": "/dev/pts/N", "freq_hz": ..., ...}
 *   then one reply line per command line read from stdin:
 *     coils               coil outputs decoded from TCCR/ICR/OCR/PORT registers
 *     stats               ISR and probe-pulse cycle statistics since reset_stats
 *     reset_stats         clear statistics
 *     trace N K [ADDR LEN] record the coil drives at every K-th ISR exit, N
 *                         samples, and optionally LEN <= 64 bytes of data space
 *     trace_get           {"done": bool, "samples": [[cycle, d0..d5], ...],
 *                         "ocr": [[12 compare registers], ...], "mem": [[bytes], ...]}
 *     latency_arm         the next 0x00 byte the firmware receives (its USART0_RX
 *                         interrupt; the last one if several arrive before the
 *                         outputs change) starts a timer
 *     latency             {"t0": c, "t1": c, "cycles": n} (t1 = first ISR exit
 *                         at which a compare register or an enable pin differs
 *                         from its value at arming time)
 *     hang                make the main program hang (test hook): the next
 *                         non-interrupt instruction is replaced by a jump to
 *                         itself, restored when the chip resets
 *     stream K            keep the coil drives at every K-th ISR exit (0 = stop)
 *                         in a buffer that `drain` and `run_until` empty
 *     drain               {"cycle": c, "samples": [[cycle, d0..d5], ...], ...}
 *     lockstep 1|0        1: stop executing now and run only when told to (the
 *                         digital twin's clock); 0: run freely again
 *     run_until C         (lockstep) execute until cycle C, then reply as `drain`
 *     unplug / plug       cut / restore the serial line (bytes the host writes
 *                         are dropped, nothing reaches it): a pulled cable
 *     quit
 * simavr's own messages go to stderr. See docs/firmware.md.
 *
 * Duty decoding (per compare channel): COM=0 -> pin level from PORT; COM=2
 * (non-inverting fast PWM) -> min(OCR+1, TOP+1)/(TOP+1); COM=3 (inverting) ->
 * (TOP-OCR)/(TOP+1), 0 if OCR > TOP. A coil's drive is R - L when both its
 * enables are high, else 0 (bridge high impedance).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <pty.h>
#include <termios.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_interrupts.h>
#include <sim_irq.h>
#include <avr_ioport.h>
#include <avr_uart.h>

#define HIST_MAX 16384
#define COILS 6

typedef struct {
  uint16_t tccra, tccrb, icr, ocr; /* data-space addresses */
  int com_shift;                   /* COMnx bit position in TCCRnA */
  uint16_t port;                   /* PORTx address of the pin */
  int bit;
} channel_t;

/* Same map as firmware/src/pins.h: coil c = channels 2c (RPWM), 2c+1 (LPWM). */
static const channel_t channels[12] = {
  {0x80, 0x81, 0x86, 0x88, 6, 0x25, 5},    /* OC1A PB5 */
  {0x80, 0x81, 0x86, 0x8A, 4, 0x25, 6},    /* OC1B PB6 */
  {0x80, 0x81, 0x86, 0x8C, 2, 0x25, 7},    /* OC1C PB7 */
  {0x90, 0x91, 0x96, 0x98, 6, 0x2E, 3},    /* OC3A PE3 */
  {0x90, 0x91, 0x96, 0x9A, 4, 0x2E, 4},    /* OC3B PE4 */
  {0x90, 0x91, 0x96, 0x9C, 2, 0x2E, 5},    /* OC3C PE5 */
  {0xA0, 0xA1, 0xA6, 0xA8, 6, 0x102, 3},   /* OC4A PH3 */
  {0xA0, 0xA1, 0xA6, 0xAA, 4, 0x102, 4},   /* OC4B PH4 */
  {0xA0, 0xA1, 0xA6, 0xAC, 2, 0x102, 5},   /* OC4C PH5 */
  {0x120, 0x121, 0x126, 0x128, 6, 0x10B, 3}, /* OC5A PL3 */
  {0x120, 0x121, 0x126, 0x12A, 4, 0x10B, 4}, /* OC5B PL4 */
  {0x120, 0x121, 0x126, 0x12C, 2, 0x10B, 5}, /* OC5C PL5 */
};
#define ADDR_PORTA 0x22
#define ADDR_PORTC 0x28

typedef struct {
  uint64_t count, sum, min, max;
  uint32_t hist[HIST_MAX];
  uint64_t overflow;
} stat_t;

static avr_t *avr;
static avr_irq_t *uart_in;
static FILE *side;
static stat_t isr_stat, probe_stat;
static uint64_t isr_start, probe_start, stats_since;
static int isr_running, probe_high;
static double max_channel_duty, max_abs_drive;
static uint64_t rx_bytes, isr_exits;

#define TRACE_MEM_MAX 64
typedef struct {
  double cycle;
  double drive[COILS];
  uint16_t ocr[12];
  uint8_t mem[TRACE_MEM_MAX];
} trace_sample_t;
static int trace_n, trace_k, trace_len, trace_skip;
static unsigned trace_addr, trace_mem_len;
static trace_sample_t *trace_buf;

#define RXQ 8192
static uint8_t rxq[RXQ];
static unsigned rxq_head, rxq_tail;
static int lat_armed, lat_waiting;
static uint64_t lat_t0, lat_t1;
static uint16_t lat_ref[14];   /* 12 OCR values, PORTA, PORTC at arming time */

/* Continuous drive stream (digital twin), lockstep clock, unplugged line. */
#define STREAM_MAX (1u << 18) /* samples: 105 s at K = 4 */
static int stream_k, stream_skip;
static double (*stream_buf)[1 + COILS];
static size_t stream_len;
static unsigned long long stream_dropped;
static int lockstep, run_pending, unplugged;
static uint64_t run_target, last_rx_cycle;

static uint16_t rd16(uint16_t a) { return (uint16_t)(avr->data[a] | (avr->data[a + 1] << 8)); }

static double channel_duty(const channel_t *ch)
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
    case 8: case 10: case 12: case 14: top = rd16(ch->tccra + 6); break;
    case 9: case 11: case 15: top = rd16(ch->tccra + 8); break;
    default: top = 0xFFFF; break;
  }
  uint32_t ocr = rd16(ch->ocr);
  double d;
  if (com == 2) {
    d = (double)((ocr + 1 < top + 1) ? ocr + 1 : top + 1) / (double)(top + 1);
    if (wgm == 1 || wgm == 2 || wgm == 3 || wgm == 8 || wgm == 9 || wgm == 10 || wgm == 11) {
      d = (double)(ocr < top ? ocr : top) / (double)top; /* phase correct */
    }
  } else if (com == 3) {
    d = ocr > top ? 0.0 : (double)(top - ocr) / (double)(top + 1);
  } else {
    d = 0.0; /* toggle mode: not used */
  }
  return d;
}

static void coil_read(double drive[COILS], double r[COILS], double l[COILS], int en_r[COILS], int en_l[COILS])
{
  uint8_t pa = avr->data[ADDR_PORTA], pc = avr->data[ADDR_PORTC];
  for (int c = 0; c < COILS; c++) {
    r[c] = channel_duty(&channels[2 * c]);
    l[c] = channel_duty(&channels[2 * c + 1]);
    en_r[c] = (pa >> c) & 1;
    en_l[c] = (pc >> c) & 1;
    drive[c] = (en_r[c] && en_l[c]) ? r[c] - l[c] : 0.0;
  }
}

/* ---- pty bridge ---------------------------------------------------------- */
static uint64_t resets;
static int pty_master = -1, pty_slave = -1;
static char pty_name[128];
static int uart_xon = 1;
static uint8_t in_buf[4096];
static size_t in_len, in_pos;
static uint8_t out_buf[65536];
static size_t out_len;

static void pty_open(void)
{
  struct termios t;
  if (openpty(&pty_master, &pty_slave, pty_name, NULL, NULL) != 0) {
    perror("ubot_emu: openpty");
    exit(1);
  }
  /* Raw, no echo, until the client sets its own mode. The slave stays open
   * here so that the master never sees a hangup between clients. */
  tcgetattr(pty_slave, &t);
  cfmakeraw(&t);
  tcsetattr(pty_slave, TCSANOW, &t);
  fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
}

#define ADDR_UCSR0B 0xC1
#define RXEN0_BIT 4

static void pty_push(void)
{
  while (uart_xon && in_pos < in_len && ((avr->data[ADDR_UCSR0B] >> RXEN0_BIT) & 1)) {
    uint8_t b = in_buf[in_pos++];
    avr_raise_irq(uart_in, b);
  }
}

static void pty_service(void)
{
  /* Hold input in the pty until the firmware has enabled its receiver: the
   * pty exists before the chip has run a cycle, and a host that writes at
   * once should not lose its first frame to the emulator's start-up (or to
   * a watchdog reset). */
  if (unplugged) { /* a cut line: what the host writes is lost, nothing reaches it */
    uint8_t junk[4096];
    while (read(pty_master, junk, sizeof junk) > 0) {
    }
    in_len = in_pos = 0;
    out_len = 0;
    return;
  }
  int rx_enabled = (avr->data[ADDR_UCSR0B] >> RXEN0_BIT) & 1;
  if (rx_enabled && in_pos >= in_len && uart_xon) {
    ssize_t n = read(pty_master, in_buf, sizeof in_buf);
    if (n > 0) {
      in_len = (size_t)n;
      in_pos = 0;
    }
  }
  pty_push();
  if (out_len) {
    ssize_t n = write(pty_master, out_buf, out_len);
    if (n > 0) {
      memmove(out_buf, out_buf + n, out_len - (size_t)n);
      out_len -= (size_t)n;
    }
  }
}

static void uart_out_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  if (out_len == sizeof out_buf) { /* nobody reads: drop the oldest half */
    memmove(out_buf, out_buf + sizeof out_buf / 2, sizeof out_buf / 2);
    out_len = sizeof out_buf / 2;
  }
  out_buf[out_len++] = (uint8_t)value;
}

static void uart_xon_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)value; (void)param;
  uart_xon = 1;
  pty_push();
}

static void uart_xoff_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)value; (void)param;
  uart_xon = 0;
}

static void stat_add(stat_t *s, uint64_t v)
{
  s->count++;
  s->sum += v;
  if (s->count == 1 || v < s->min) s->min = v;
  if (v > s->max) s->max = v;
  if (v < HIST_MAX) s->hist[v]++;
  else s->overflow++;
}

static uint64_t stat_median(const stat_t *s)
{
  if (!s->count) return 0;
  uint64_t half = (s->count + 1) / 2, acc = 0;
  for (uint64_t i = 0; i < HIST_MAX; i++) {
    acc += s->hist[i];
    if (acc >= half) return i;
  }
  return s->max;
}

/* Raw output state: the 12 compare registers and the two enable ports. */
static void raw_outputs(uint16_t out[14])
{
  for (int i = 0; i < 12; i++) out[i] = rd16(channels[i].ocr);
  out[12] = avr->data[ADDR_PORTA] & 0x3F;
  out[13] = avr->data[ADDR_PORTC] & 0x3F;
}

static void snapshot_check(void)
{
  double drive[COILS], r[COILS], l[COILS];
  int er[COILS], el[COILS];
  coil_read(drive, r, l, er, el);
  for (int c = 0; c < COILS; c++) {
    if (r[c] > max_channel_duty) max_channel_duty = r[c];
    if (l[c] > max_channel_duty) max_channel_duty = l[c];
    double a = drive[c] < 0 ? -drive[c] : drive[c];
    if (a > max_abs_drive) max_abs_drive = a;
  }
  if (lat_waiting) {
    uint16_t now[14];
    raw_outputs(now);
    if (memcmp(now, lat_ref, sizeof now) != 0) {
      lat_t1 = avr->cycle;
      lat_waiting = 0;
    }
  }
  if (stream_k > 0) {
    if (stream_skip == 0) {
      if (stream_len < STREAM_MAX) {
        stream_buf[stream_len][0] = (double)avr->cycle;
        for (int c = 0; c < COILS; c++) stream_buf[stream_len][1 + c] = drive[c];
        stream_len++;
      } else {
        stream_dropped++;
      }
      stream_skip = stream_k - 1;
    } else {
      stream_skip--;
    }
  }
  if (trace_n > 0 && trace_len < trace_n) {
    if (trace_skip == 0) {
      trace_sample_t *t = &trace_buf[trace_len];
      t->cycle = (double)avr->cycle;
      for (int c = 0; c < COILS; c++) t->drive[c] = drive[c];
      for (int i = 0; i < 12; i++) t->ocr[i] = rd16(channels[i].ocr);
      for (unsigned i = 0; i < trace_mem_len; i++) t->mem[i] = avr->data[trace_addr + i];
      trace_len++;
      trace_skip = trace_k - 1;
    } else {
      trace_skip--;
    }
  }
}

static void isr_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  if (value) {
    isr_start = avr->cycle;
    isr_running = 1;
  } else if (isr_running) {
    isr_running = 0;
    stat_add(&isr_stat, avr->cycle - isr_start);
    isr_exits++;
    snapshot_check();
  }
}

static void probe_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  if (value && !probe_high) {
    probe_high = 1;
    probe_start = avr->cycle;
  } else if (!value && probe_high) {
    probe_high = 0;
    stat_add(&probe_stat, avr->cycle - probe_start);
  }
}

static void uart_in_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  rx_bytes++;
  last_rx_cycle = avr->cycle;
  /* Queue the byte: the UART hands bytes to the firmware in order, one per
   * receive interrupt, so rx_vector_notify() knows which byte it is. */
  if (((rxq_head + 1) & (RXQ - 1)) != rxq_tail) {
    rxq[rxq_head] = (uint8_t)value;
    rxq_head = (rxq_head + 1) & (RXQ - 1);
  }
}

static void rx_vector_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  if (!value || rxq_head == rxq_tail) return;
  uint8_t b = rxq[rxq_tail];
  rxq_tail = (rxq_tail + 1) & (RXQ - 1);
  /* Every 0x00 the firmware receives while armed or waiting restarts the
   * clock: t0 is the delimiter that ended the frame (a host may also send
   * one before the frame). */
  if (b == 0 && (lat_armed || lat_waiting)) {
    lat_armed = 0;
    lat_t0 = avr->cycle;
    lat_t1 = 0;
    lat_waiting = 1;
  }
}

static void print_stat(const char *name, const stat_t *s)
{
  fprintf(side, "\"%s\": {\"count\": %llu, \"min\": %llu, \"median\": %llu, \"max\": %llu, \"sum\": %llu}", name,
          (unsigned long long)s->count, (unsigned long long)(s->count ? s->min : 0),
          (unsigned long long)stat_median(s), (unsigned long long)s->max, (unsigned long long)s->sum);
}

/* hang test hook */
static int hang_pending, hang_active;
static avr_flashaddr_t hang_pc;
static uint8_t hang_saved[2];

static void hang_service(void)
{
  if (hang_pending && !isr_running && avr->pc >= 0x100) {
    hang_pc = avr->pc;
    hang_saved[0] = avr->flash[hang_pc];
    hang_saved[1] = avr->flash[hang_pc + 1];
    avr->flash[hang_pc] = 0xFF; /* 0xCFFF: rjmp .-2 */
    avr->flash[hang_pc + 1] = 0xCF;
    hang_pending = 0;
    hang_active = 1;
  }
}

static void cmd_coils(void)
{
  double drive[COILS], r[COILS], l[COILS];
  int er[COILS], el[COILS];
  coil_read(drive, r, l, er, el);
  fprintf(side, "{\"cycle\": %llu, \"t_s\": %.9f, \"coils\": [", (unsigned long long)avr->cycle,
          (double)avr->cycle / avr->frequency);
  for (int c = 0; c < COILS; c++) {
    fprintf(side, "%s{\"r\": %.6f, \"l\": %.6f, \"en_r\": %d, \"en_l\": %d, \"drive\": %.6f}", c ? ", " : "", r[c],
            l[c], er[c], el[c], drive[c]);
  }
  fprintf(side, "], \"ocr\": [");
  for (int i = 0; i < 12; i++) fprintf(side, "%s%u", i ? ", " : "", rd16(channels[i].ocr));
  fprintf(side, "]}\n");
}

static void cmd_stats(void)
{
  uint64_t elapsed = avr->cycle - stats_since;
  fprintf(side, "{\"cycle\": %llu, \"elapsed_cycles\": %llu, ", (unsigned long long)avr->cycle,
          (unsigned long long)elapsed);
  print_stat("isr", &isr_stat);
  fprintf(side, ", ");
  print_stat("probe", &probe_stat);
  fprintf(side, ", \"isr_cpu\": %.6f, \"max_channel_duty\": %.6f, \"max_abs_drive\": %.6f, \"rx_bytes\": %llu, "
          "\"resets\": %llu, \"hang_active\": %s}\n",
          elapsed ? (double)isr_stat.sum / (double)elapsed : 0.0, max_channel_duty, max_abs_drive,
          (unsigned long long)rx_bytes, (unsigned long long)resets, hang_active ? "true" : "false");
}

static void reset_stats(void)
{
  memset(&isr_stat, 0, sizeof isr_stat);
  memset(&probe_stat, 0, sizeof probe_stat);
  stats_since = avr->cycle;
  max_channel_duty = 0;
  max_abs_drive = 0;
}

static void cmd_trace_get(void)
{
  int done = trace_n > 0 && trace_len >= trace_n;
  fprintf(side, "{\"done\": %s, \"freq_hz\": %u, \"samples\": [", done ? "true" : "false", avr->frequency);
  if (done) {
    for (int i = 0; i < trace_len; i++) {
      fprintf(side, "%s[%.0f", i ? ", " : "", trace_buf[i].cycle);
      for (int c = 0; c < COILS; c++) fprintf(side, ", %.6f", trace_buf[i].drive[c]);
      fprintf(side, "]");
    }
  }
  fprintf(side, "], \"ocr\": [");
  if (done) {
    for (int i = 0; i < trace_len; i++) {
      fprintf(side, "%s[", i ? ", " : "");
      for (int k = 0; k < 12; k++) fprintf(side, "%s%u", k ? ", " : "", trace_buf[i].ocr[k]);
      fprintf(side, "]");
    }
  }
  fprintf(side, "], \"mem\": [");
  if (done && trace_mem_len) {
    for (int i = 0; i < trace_len; i++) {
      fprintf(side, "%s[", i ? ", " : "");
      for (unsigned k = 0; k < trace_mem_len; k++) fprintf(side, "%s%u", k ? ", " : "", trace_buf[i].mem[k]);
      fprintf(side, "]");
    }
  }
  fprintf(side, "]}\n");
}

static void cmd_drain(void)
{
  fprintf(side, "{\"cycle\": %llu, \"freq_hz\": %u, \"last_rx_cycle\": %llu, \"resets\": %llu, "
          "\"dropped\": %llu, \"samples\": [", (unsigned long long)avr->cycle, avr->frequency,
          (unsigned long long)last_rx_cycle, (unsigned long long)resets, stream_dropped);
  for (size_t i = 0; i < stream_len; i++) {
    fprintf(side, "%s[%.0f", i ? ", " : "", stream_buf[i][0]);
    for (int c = 0; c < COILS; c++) fprintf(side, ",%.6f", stream_buf[i][1 + c]);
    fputc(']', side);
  }
  fprintf(side, "]}\n");
  stream_len = 0;
  stream_dropped = 0;
}

static char line[256];
static size_t line_len;

static int handle_line(const char *s)
{
  int n, k;
  unsigned addr = 0, len = 0;
  unsigned long long c;
  if (!strcmp(s, "coils")) cmd_coils();
  else if (!strcmp(s, "stats")) cmd_stats();
  else if (!strcmp(s, "reset_stats")) { reset_stats(); fprintf(side, "{\"ok\": true}\n"); }
  else if (sscanf(s, "trace %d %d %i %u", &n, &k, (int *)&addr, &len) >= 2 && n > 0 && n <= 200000 && k > 0 &&
           len <= TRACE_MEM_MAX && addr + len <= (unsigned)avr->ramend + 1) {
    free(trace_buf);
    trace_buf = calloc((size_t)n, sizeof *trace_buf);
    trace_n = n; trace_k = k; trace_len = 0; trace_skip = 0;
    trace_addr = addr; trace_mem_len = len;
    fprintf(side, "{\"ok\": true}\n");
  } else if (!strcmp(s, "trace_get")) cmd_trace_get();
  else if (!strcmp(s, "latency_arm")) {
    raw_outputs(lat_ref);
    lat_armed = 1; lat_waiting = 0; lat_t0 = lat_t1 = 0;
    fprintf(side, "{\"ok\": true}\n");
  } else if (!strcmp(s, "latency")) {
    fprintf(side, "{\"t0\": %llu, \"t1\": %llu, \"cycles\": %lld, \"done\": %s}\n", (unsigned long long)lat_t0,
            (unsigned long long)lat_t1, lat_t1 ? (long long)(lat_t1 - lat_t0) : -1LL,
            (lat_t1 && !lat_waiting) ? "true" : "false");
  } else if (sscanf(s, "stream %d", &k) == 1 && k >= 0) {
    if (k && !stream_buf) stream_buf = calloc(STREAM_MAX, sizeof *stream_buf);
    stream_k = stream_buf ? k : 0;
    stream_skip = 0;
    stream_len = 0;
    fprintf(side, stream_k == k ? "{\"ok\": true}\n" : "{\"error\": \"out of memory\"}\n");
  } else if (!strcmp(s, "drain")) cmd_drain();
  else if (sscanf(s, "lockstep %d", &k) == 1 && (k == 0 || k == 1)) {
    lockstep = k;
    run_target = avr->cycle;
    run_pending = 0;
    fprintf(side, "{\"ok\": true, \"cycle\": %llu}\n", (unsigned long long)avr->cycle);
  } else if (sscanf(s, "run_until %llu", &c) == 1 && lockstep) {
    if (run_pending) cmd_drain(); /* one reply per command, even for a superseded run */
    run_target = c;
    if (avr->cycle >= run_target) cmd_drain(); /* already there */
    else run_pending = 1;                       /* replies when it gets there */
  } else if (!strcmp(s, "unplug")) { unplugged = 1; fprintf(side, "{\"ok\": true}\n"); }
  else if (!strcmp(s, "plug")) { unplugged = 0; fprintf(side, "{\"ok\": true}\n"); }
  else if (!strcmp(s, "hang")) {
    hang_pending = 1;
    fprintf(side, "{\"ok\": true}\n");
  } else if (!strcmp(s, "quit")) { fprintf(side, "{\"ok\": true}\n"); fflush(side); return 1; }
  else fprintf(side, "{\"error\": \"unknown command\"}\n");
  fflush(side);
  return 0;
}

/* Returns 1 when asked to quit or stdin closed. */
static int service_stdin(void)
{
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

static double now_s(void)
{
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + t.tv_nsec * 1e-9;
}

static void usage(FILE *f)
{
  fprintf(f,
          "usage: ubot_emu --elf FILE [--mcu atmega2560] [--freq 16000000] [--speed 1.0]\n"
          "                [--isr-vector 13] [--rx-vector 25] [--probe B0] [--max-seconds S]\n"
          "Runs FILE on simavr, UART0 on a pty; JSON side channel on stdin/stdout.\n"
          "--speed: emulated/wall time ratio limit (0 = unthrottled).\n"
          "--probe: port letter and bit whose high pulses are timed (stats.probe).\n"
          "--max-seconds: stop after this much emulated time.\n");
}

int main(int argc, char **argv)
{
  const char *elf = NULL, *mcu = "atmega2560";
  unsigned long freq = 16000000UL;
  double speed = 1.0, max_seconds = 0;
  int isr_vector = 13, rx_vector = 25;
  char probe_port = 0;
  int probe_bit = 0;
  static struct option opts[] = {{"elf", 1, 0, 'e'},        {"mcu", 1, 0, 'm'},   {"freq", 1, 0, 'f'},
                                 {"speed", 1, 0, 's'},      {"isr-vector", 1, 0, 'v'}, {"probe", 1, 0, 'p'}, {"rx-vector", 1, 0, 'r'},
                                 {"max-seconds", 1, 0, 't'}, {"help", 0, 0, 'h'},  {0, 0, 0, 0}};
  int o;
  while ((o = getopt_long(argc, argv, "e:m:f:s:v:p:t:r:h", opts, NULL)) != -1) {
    switch (o) {
      case 'e': elf = optarg; break;
      case 'm': mcu = optarg; break;
      case 'f': freq = strtoul(optarg, NULL, 0); break;
      case 's': speed = atof(optarg); break;
      case 'v': isr_vector = atoi(optarg); break;
      case 'r': rx_vector = atoi(optarg); break;
      case 'p':
        if (strlen(optarg) != 2 || optarg[0] < 'A' || optarg[0] > 'L' || optarg[1] < '0' || optarg[1] > '7') {
          fprintf(stderr, "ubot_emu: bad --probe '%s' (want e.g. B0)\n", optarg);
          return 2;
        }
        probe_port = optarg[0];
        probe_bit = optarg[1] - '0';
        break;
      case 't': max_seconds = atof(optarg); break;
      case 'h': usage(stdout); return 0;
      default: usage(stderr); return 2;
    }
  }
  if (!elf) {
    fprintf(stderr, "ubot_emu: --elf is required\n");
    return 2;
  }
  prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (getppid() == 1) return 1;

  /* Private side channel; fd 1 -> stderr so library prints cannot corrupt it. */
  int side_fd = dup(1);
  dup2(2, 1);
  side = fdopen(side_fd, "w");

  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(elf, &fw) != 0) {
    fprintf(stderr, "ubot_emu: cannot read %s\n", elf);
    return 1;
  }
  avr = avr_make_mcu_by_name(fw.mmcu[0] ? fw.mmcu : mcu);
  if (!avr) {
    fprintf(stderr, "ubot_emu: unknown mcu %s\n", fw.mmcu[0] ? fw.mmcu : mcu);
    return 1;
  }
  avr_init(avr);
  avr->log = LOG_ERROR;
  fw.frequency = (uint32_t)freq;
  avr_load_firmware(avr, &fw);
  avr->frequency = (uint32_t)freq;

  pty_open();
  uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_notify, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon_notify, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff_notify, NULL);

  avr_irq_t *vec = avr_get_interrupt_irq(avr, (uint8_t)isr_vector);
  if (vec) avr_irq_register_notify(vec + AVR_INT_IRQ_RUNNING, isr_notify, NULL);
  if (probe_port) {
    avr_irq_t *pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(probe_port), probe_bit);
    if (pin) avr_irq_register_notify(pin, probe_notify, NULL);
  }
  avr_irq_register_notify(uart_in, uart_in_notify, NULL);
  avr_irq_t *rxv = avr_get_interrupt_irq(avr, (uint8_t)rx_vector);
  if (rxv) avr_irq_register_notify(rxv + AVR_INT_IRQ_RUNNING, rx_vector_notify, NULL);

  fprintf(side, "{\"pty\": \"%s\", \"freq_hz\": %u, \"mcu\": \"%s\", \"elf\": \"%s\", \"isr_vector\": %d, \"speed\": %g}\n",
          pty_name, avr->frequency, avr->mmcu, elf, isr_vector, speed);
  fflush(side);

  double wall0 = now_s();
  uint64_t cyc0 = avr->cycle;
  uint64_t next_check = 0;
  const uint64_t check_every = avr->frequency / 1000; /* 1 ms of emulated time */
  const uint64_t pty_every = avr->frequency / 4000;   /* 250 us: ~3 bytes */
  uint64_t next_pty = 0;
  uint64_t max_cycles = max_seconds > 0 ? (uint64_t)(max_seconds * avr->frequency) : 0;
  int rc = 0;
  for (;;) {
    if (lockstep && avr->cycle >= run_target) {
      /* The twin's clock stops here until the next run_until. */
      pty_service(); /* bytes the firmware sent reach the pty before the host hears the clock stopped */
      if (run_pending) {
        run_pending = 0;
        cmd_drain();
        fflush(side);
      }
      struct pollfd p = {0, POLLIN, 0};
      poll(&p, 1, 100);
      if (service_stdin()) break;
      if (getppid() == 1) break;
      wall0 = now_s() - (double)(avr->cycle - cyc0) / avr->frequency / (speed > 0 ? speed : 1.0);
      continue;
    }
    int state = avr_run(avr);
    if (state == cpu_Done || state == cpu_Crashed) {
      fprintf(stderr, "ubot_emu: cpu stopped (state %d) at cycle %llu\n", state, (unsigned long long)avr->cycle);
      rc = state == cpu_Crashed ? 3 : 0;
      break;
    }
    if (avr->pc == 0 && avr->cycle > 16) { /* reset vector: the chip was reset */
      resets++;
      if (hang_active) {
        avr->flash[hang_pc] = hang_saved[0];
        avr->flash[hang_pc + 1] = hang_saved[1];
        hang_active = 0;
      }
    }
    if (hang_pending) hang_service();
    if (avr->cycle >= next_pty) {
      next_pty = avr->cycle + pty_every;
      pty_service();
    }
    if (avr->cycle >= next_check) {
      next_check = avr->cycle + check_every;
      if (service_stdin()) break;
      if (max_cycles && avr->cycle >= max_cycles) break;
      if (getppid() == 1) break;
      if (speed > 0 && !lockstep) {
        double emu_s = (double)(avr->cycle - cyc0) / avr->frequency / speed;
        double ahead = emu_s - (now_s() - wall0);
        if (ahead > 0.002) {
          struct timespec ts = {0, (long)(ahead * 1e9)};
          nanosleep(&ts, NULL);
        } else if (ahead < -0.5) {
          /* Far behind (loaded machine): do not try to catch up in a burst. */
          wall0 = now_s() - (double)(avr->cycle - cyc0) / avr->frequency / speed;
        }
      }
    }
  }
  pty_service();
  fflush(side);
  return rc;
}

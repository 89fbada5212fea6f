/*
 * probes.c - what the emulator measures on the running firmware, in emulated
 * cycles: synthesis-interrupt and probe-pin timing (histograms), the largest
 * duties, command-to-output latency, when the coils went on and off, the last
 * byte into UART0 and its receive interrupt; and two recorders, a fixed-length
 * trace and the continuous drive stream of the digital twin.
 */
#include <stdlib.h>
#include <string.h>

#include <avr_ioport.h>
#include <sim_interrupts.h>
#include <sim_irq.h>
#include "emu.h"

emu_probes_t probes;
static uint64_t isr_start, probe_start;
static int probe_high;

/* latency: the next 0x00 the firmware receives (its receive interrupt; the
 * last one if several arrive before the outputs change) starts the clock, the
 * first ISR exit with other compare registers or enables stops it. */
#define RXQ 8192
static uint8_t rxq[RXQ];
static unsigned rxq_head, rxq_tail;
static int lat_armed, lat_waiting;
static uint64_t lat_t0, lat_t1;
static uint16_t lat_ref[EMU_CHANNELS + 2];

#define TRACE_MEM_MAX 64
typedef struct {
  double cycle;
  double drive[EMU_COILS];
  uint16_t ocr[EMU_CHANNELS];
  uint8_t mem[TRACE_MEM_MAX];
} trace_sample_t;
static int trace_n, trace_k, trace_len, trace_skip;
static unsigned trace_addr, trace_mem_len;
static trace_sample_t *trace_buf;

#define STREAM_MAX (1u << 18) /* samples: 105 s at K = 4 */
static int stream_k, stream_skip;
static double (*stream_buf)[1 + EMU_COILS];
static size_t stream_len;
static unsigned long long stream_dropped;

static void stat_add(emu_stat_t *s, uint64_t v)
{
  s->count++;
  s->sum += v;
  if (s->count == 1 || v < s->min) s->min = v;
  if (v > s->max) s->max = v;
  if (v < EMU_HIST_MAX) s->hist[v]++;
  else s->overflow++;
}

uint64_t probes_median(const emu_stat_t *s)
{
  if (!s->count) return 0;
  uint64_t half = (s->count + 1) / 2, acc = 0;
  for (uint64_t i = 0; i < EMU_HIST_MAX; i++) {
    acc += s->hist[i];
    if (acc >= half) return i;
  }
  return s->max;
}

void probes_reset_stats(void)
{
  memset(&probes.isr, 0, sizeof probes.isr);
  memset(&probes.probe, 0, sizeof probes.probe);
  probes.since = avr->cycle;
  probes.max_channel_duty = 0;
  probes.max_abs_drive = 0;
}

static void record(const double drive[EMU_COILS])
{
  if (stream_k > 0) {
    if (stream_skip == 0) {
      if (stream_len < STREAM_MAX) {
        stream_buf[stream_len][0] = (double)avr->cycle;
        for (int c = 0; c < EMU_COILS; c++) stream_buf[stream_len][1 + c] = drive[c];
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
      for (int c = 0; c < EMU_COILS; c++) t->drive[c] = drive[c];
      for (int i = 0; i < EMU_CHANNELS; i++) t->ocr[i] = emu_rd16(emu_channels[i].ocr);
      for (unsigned i = 0; i < trace_mem_len; i++) t->mem[i] = avr->data[trace_addr + i];
      trace_len++;
      trace_skip = trace_k - 1;
    } else {
      trace_skip--;
    }
  }
}

/* At every synthesis-ISR exit. */
static void snapshot(void)
{
  double drive[EMU_COILS], r[EMU_COILS], l[EMU_COILS];
  int er[EMU_COILS], el[EMU_COILS];
  coils_read(drive, r, l, er, el);
  for (int c = 0; c < EMU_COILS; c++) {
    if (r[c] > probes.max_channel_duty) probes.max_channel_duty = r[c];
    if (l[c] > probes.max_channel_duty) probes.max_channel_duty = l[c];
    double a = drive[c] < 0 ? -drive[c] : drive[c];
    if (a > probes.max_abs_drive) probes.max_abs_drive = a;
  }
  if (lat_waiting) {
    uint16_t now[EMU_CHANNELS + 2];
    coils_raw(now);
    if (memcmp(now, lat_ref, sizeof now) != 0) {
      lat_t1 = avr->cycle;
      lat_waiting = 0;
    }
  }
  record(drive);
}

static void isr_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  if (value) {
    isr_start = avr->cycle;
    probes.isr_running = 1;
  } else if (probes.isr_running) {
    probes.isr_running = 0;
    stat_add(&probes.isr, avr->cycle - isr_start);
    snapshot();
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
    stat_add(&probes.probe, avr->cycle - probe_start);
  }
}

void probes_uart_byte(uint8_t b)
{
  probes.rx_bytes++;
  probes.last_rx_cycle = avr->cycle;
  /* The UART hands bytes to the firmware in order, one per receive
   * interrupt, so rx_vector_notify() knows which byte it is. */
  if (((rxq_head + 1) & (RXQ - 1)) != rxq_tail) {
    rxq[rxq_head] = b;
    rxq_head = (rxq_head + 1) & (RXQ - 1);
  }
}

void probes_uart_out(void)
{
  probes.tx_bytes++;
  probes.last_tx_cycle = avr->cycle;
}

static void rx_vector_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  if (!value || rxq_head == rxq_tail) return;
  probes.last_rx_isr_cycle = avr->cycle;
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

/* Any write to an enable port: note the cycle the coils went on or off. */
static void enable_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)value; (void)param;
  static int was_on;
  int on = coils_enabled();
  if (on && !was_on) probes.coils_on_cycle = avr->cycle;
  if (!on && was_on) probes.coils_off_cycle = avr->cycle;
  was_on = on;
}

void probes_attach(int isr_vector, int rx_vector, char probe_port, int probe_bit)
{
  avr_irq_t *vec = avr_get_interrupt_irq(avr, (uint8_t)isr_vector);
  if (vec) avr_irq_register_notify(vec + AVR_INT_IRQ_RUNNING, isr_notify, NULL);
  avr_irq_t *rxv = avr_get_interrupt_irq(avr, (uint8_t)rx_vector);
  if (rxv) avr_irq_register_notify(rxv + AVR_INT_IRQ_RUNNING, rx_vector_notify, NULL);
  if (probe_port) {
    avr_irq_t *pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(probe_port), probe_bit);
    if (pin) avr_irq_register_notify(pin, probe_notify, NULL);
  }
  for (int k = 0; k < 2; k++) {
    avr_irq_t *port = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(emu_en_letters[k]), IOPORT_IRQ_PIN_ALL);
    if (port) avr_irq_register_notify(port, enable_notify, NULL);
  }
}

void probes_latency_arm(void)
{
  coils_raw(lat_ref);
  lat_armed = 1;
  lat_waiting = 0;
  lat_t0 = lat_t1 = 0;
}

int probes_trace_start(int n, int k, unsigned addr, unsigned len)
{
  if (n <= 0 || n > 200000 || k <= 0 || len > TRACE_MEM_MAX || addr + len > (unsigned)avr->ramend + 1) return -1;
  free(trace_buf);
  trace_buf = calloc((size_t)n, sizeof *trace_buf);
  if (!trace_buf) return -1;
  trace_n = n;
  trace_k = k;
  trace_len = 0;
  trace_skip = 0;
  trace_addr = addr;
  trace_mem_len = len;
  return 0;
}

int probes_stream(int k)
{
  if (k < 0) return -1;
  if (k && !stream_buf) stream_buf = calloc(STREAM_MAX, sizeof *stream_buf);
  stream_k = stream_buf ? k : 0;
  stream_skip = 0;
  stream_len = 0;
  return stream_k == k ? 0 : -1;
}

void probes_print_latency(void)
{
  fprintf(emu_side, "{\"t0\": %llu, \"t1\": %llu, \"cycles\": %lld, \"done\": %s}\n", (unsigned long long)lat_t0,
          (unsigned long long)lat_t1, lat_t1 ? (long long)(lat_t1 - lat_t0) : -1LL,
          (lat_t1 && !lat_waiting) ? "true" : "false");
}

void probes_print_trace(void)
{
  int done = trace_n > 0 && trace_len >= trace_n;
  fprintf(emu_side, "{\"done\": %s, \"freq_hz\": %u, \"samples\": [", done ? "true" : "false", avr->frequency);
  for (int i = 0; done && i < trace_len; i++) {
    fprintf(emu_side, "%s[%.0f", i ? ", " : "", trace_buf[i].cycle);
    for (int c = 0; c < EMU_COILS; c++) fprintf(emu_side, ", %.6f", trace_buf[i].drive[c]);
    fputc(']', emu_side);
  }
  fprintf(emu_side, "], \"ocr\": [");
  for (int i = 0; done && i < trace_len; i++) {
    fprintf(emu_side, "%s[", i ? ", " : "");
    for (int k = 0; k < EMU_CHANNELS; k++) fprintf(emu_side, "%s%u", k ? ", " : "", trace_buf[i].ocr[k]);
    fputc(']', emu_side);
  }
  fprintf(emu_side, "], \"mem\": [");
  for (int i = 0; done && trace_mem_len && i < trace_len; i++) {
    fprintf(emu_side, "%s[", i ? ", " : "");
    for (unsigned k = 0; k < trace_mem_len; k++) fprintf(emu_side, "%s%u", k ? ", " : "", trace_buf[i].mem[k]);
    fputc(']', emu_side);
  }
  fprintf(emu_side, "]}\n");
}

void probes_print_drain(void)
{
  fprintf(emu_side, "{\"cycle\": %llu, \"freq_hz\": %u, \"last_rx_cycle\": %llu, \"resets\": %llu, "
          "\"dropped\": %llu, \"samples\": [", (unsigned long long)avr->cycle, avr->frequency,
          (unsigned long long)probes.last_rx_cycle, (unsigned long long)probes.resets, stream_dropped);
  for (size_t i = 0; i < stream_len; i++) {
    fprintf(emu_side, "%s[%.0f", i ? ", " : "", stream_buf[i][0]);
    for (int c = 0; c < EMU_COILS; c++) fprintf(emu_side, ",%.6f", stream_buf[i][1 + c]);
    fputc(']', emu_side);
  }
  fprintf(emu_side, "]}\n");
  stream_len = 0;
  stream_dropped = 0;
}

/*
 * main.c - ubot_emu: runs the real ubot firmware .elf on libsimavr
 * (ATmega2560), UART0 on a pty, a JSON-lines side channel on stdin/stdout
 * (first line, unprompted: {"pty": "/dev/pts/N", "freq_hz": ..., ...}).
 * simavr's own messages go to stderr. See docs/firmware.md and emu.h.
 */
#define _GNU_SOURCE
#include <getopt.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include "emu.h"

avr_t *avr;
FILE *emu_side;

typedef struct {
  const char *elf, *mcu;
  unsigned long freq;
  double speed, max_seconds;
  int isr_vector, rx_vector;
  char probe_port;
  int probe_bit;
} options_t;

static void usage(FILE *f)
{
  fprintf(f,
          "usage: ubot_emu --elf FILE [--mcu atmega2560] [--freq 16000000] [--speed 1.0]\n"
          "                [--isr-vector %d] [--rx-vector %d] [--probe B0] [--max-seconds S]\n"
          "Runs FILE on simavr, UART0 on a pty; JSON side channel on stdin/stdout.\n"
          "--speed: emulated/wall time ratio limit (0 = unthrottled).\n"
          "--probe: port letter and bit whose high pulses are timed (stats.probe).\n"
          "--max-seconds: stop after this much emulated time.\n",
          emu_synth_vector, emu_rx_vector);
}

/* Returns -1 to go on, else the exit status. */
static int parse_options(int argc, char **argv, options_t *o)
{
  static struct option opts[] = {{"elf", 1, 0, 'e'},        {"mcu", 1, 0, 'm'},        {"freq", 1, 0, 'f'},
                                 {"speed", 1, 0, 's'},      {"isr-vector", 1, 0, 'v'}, {"probe", 1, 0, 'p'},
                                 {"rx-vector", 1, 0, 'r'},  {"max-seconds", 1, 0, 't'}, {"help", 0, 0, 'h'},
                                 {0, 0, 0, 0}};
  *o = (options_t){NULL, "atmega2560", 16000000UL, 1.0, 0.0, emu_synth_vector, emu_rx_vector, 0, 0};
  int c;
  while ((c = getopt_long(argc, argv, "e:m:f:s:v:p:t:r:h", opts, NULL)) != -1) {
    switch (c) {
      case 'e': o->elf = optarg; break;
      case 'm': o->mcu = optarg; break;
      case 'f': o->freq = strtoul(optarg, NULL, 0); break;
      case 's': o->speed = atof(optarg); break;
      case 'v': o->isr_vector = atoi(optarg); break;
      case 'r': o->rx_vector = atoi(optarg); break;
      case 'p':
        if (strlen(optarg) != 2 || optarg[0] < 'A' || optarg[0] > 'L' || optarg[1] < '0' || optarg[1] > '7') {
          fprintf(stderr, "ubot_emu: bad --probe '%s' (want e.g. B0)\n", optarg);
          return 2;
        }
        o->probe_port = optarg[0];
        o->probe_bit = optarg[1] - '0';
        break;
      case 't': o->max_seconds = atof(optarg); break;
      case 'h': usage(stdout); return 0;
      default: usage(stderr); return 2;
    }
  }
  if (!o->elf) {
    fprintf(stderr, "ubot_emu: --elf is required\n");
    return 2;
  }
  return -1;
}

/* Load the firmware, open the pty, hook the probes, announce the pty. */
static int setup(const options_t *o)
{
  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(o->elf, &fw) != 0) {
    fprintf(stderr, "ubot_emu: cannot read %s\n", o->elf);
    return 1;
  }
  avr = avr_make_mcu_by_name(fw.mmcu[0] ? fw.mmcu : o->mcu);
  if (!avr) {
    fprintf(stderr, "ubot_emu: unknown mcu %s\n", fw.mmcu[0] ? fw.mmcu : o->mcu);
    return 1;
  }
  avr_init(avr);
  avr->log = LOG_ERROR;
  fw.frequency = (uint32_t)o->freq;
  avr_load_firmware(avr, &fw);
  avr->frequency = (uint32_t)o->freq;
  bridge_open();
  bridge_attach();
  probes_attach(o->isr_vector, o->rx_vector, o->probe_port, o->probe_bit);
  fprintf(emu_side, "{\"pty\": \"%s\", \"freq_hz\": %u, \"mcu\": \"%s\", \"elf\": \"%s\", \"isr_vector\": %d, \"speed\": %g}\n",
          bridge_pty_name, avr->frequency, avr->mmcu, o->elf, o->isr_vector, o->speed);
  fflush(emu_side);
  return 0;
}

static double now_s(void)
{
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + t.tv_nsec * 1e-9;
}

/* Emulated time at most `speed` x wall time; far behind (loaded machine):
 * do not try to catch up in a burst. */
static void pace(double speed, double *wall0, uint64_t cyc0)
{
  if (speed <= 0 || side_lockstep) return;
  double emu_s = (double)(avr->cycle - cyc0) / avr->frequency / speed;
  double ahead = emu_s - (now_s() - *wall0);
  if (ahead > 0.002) {
    struct timespec ts = {0, (long)(ahead * 1e9)};
    nanosleep(&ts, NULL);
  } else if (ahead < -0.5) {
    *wall0 = now_s() - emu_s;
  }
}

/* Lockstep: the twin's clock stops here until the next run_until. Returns 1 to stop. */
static int lockstep_wait(double speed, double *wall0, uint64_t cyc0)
{
  bridge_service(); /* bytes the firmware sent reach the pty before the host hears the clock stopped */
  if (side_run_pending) {
    side_run_pending = 0;
    probes_print_drain();
    fflush(emu_side);
  }
  struct pollfd p = {0, POLLIN, 0};
  poll(&p, 1, 100);
  if (side_service() || getppid() == 1) return 1;
  *wall0 = now_s() - (double)(avr->cycle - cyc0) / avr->frequency / (speed > 0 ? speed : 1.0);
  return 0;
}

static int run(const options_t *o)
{
  double wall0 = now_s();
  const uint64_t cyc0 = avr->cycle;
  const uint64_t check_every = avr->frequency / 1000; /* 1 ms of emulated time */
  const uint64_t pty_every = avr->frequency / 4000;   /* 250 us: ~3 bytes */
  const uint64_t max_cycles = o->max_seconds > 0 ? (uint64_t)(o->max_seconds * avr->frequency) : 0;
  uint64_t next_check = 0, next_pty = 0;
  for (;;) {
    if (side_lockstep && avr->cycle >= side_run_target) {
      if (lockstep_wait(o->speed, &wall0, cyc0)) return 0;
      continue;
    }
    int state = avr_run(avr);
    if (state == cpu_Done || state == cpu_Crashed) {
      fprintf(stderr, "ubot_emu: cpu stopped (state %d) at cycle %llu\n", state, (unsigned long long)avr->cycle);
      return state == cpu_Crashed ? 3 : 0;
    }
    if (avr->pc == 0 && avr->cycle > 16) { /* reset vector: the chip was reset */
      probes.resets++;
      side_on_reset();
    }
    if (side_hang_pending) side_hang_service();
    if (avr->cycle >= next_pty) {
      next_pty = avr->cycle + pty_every;
      bridge_service();
    }
    if (avr->cycle >= next_check) {
      next_check = avr->cycle + check_every;
      if (side_service() || (max_cycles && avr->cycle >= max_cycles) || getppid() == 1) return 0;
      pace(o->speed, &wall0, cyc0);
    }
  }
}

int main(int argc, char **argv)
{
  options_t o;
  int rc = parse_options(argc, argv, &o);
  if (rc >= 0) return rc;
  prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (getppid() == 1) return 1;
  /* Private side channel; fd 1 -> stderr so library prints cannot corrupt it. */
  int side_fd = dup(1);
  dup2(2, 1);
  emu_side = fdopen(side_fd, "w");
  rc = setup(&o);
  if (rc) return rc;
  rc = run(&o);
  bridge_service();
  fflush(emu_side);
  return rc;
}

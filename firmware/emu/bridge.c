/*
 * bridge.c - UART0 <-> a pseudo-terminal, single-threaded: bytes go into the
 * UART only while it signals XON, so nothing is lost however fast the host
 * writes (simavr's threaded uart_pty part stalled under a byte storm). Input
 * is held in the pty until the firmware has enabled its receiver: the pty
 * exists before the chip has run a cycle, and a host that writes at once
 * should not lose its first frame to the start-up (or to a watchdog reset).
 * While "unplugged", what the host writes is lost and nothing reaches it.
 */
#define _GNU_SOURCE
#include <fcntl.h>
#include <pty.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include <avr_uart.h>
#include <sim_irq.h>
#include "emu.h"

char bridge_pty_name[128];
int bridge_unplugged;

static int pty_master = -1, pty_slave = -1;
static avr_irq_t *uart_in;
static int uart_xon = 1;
static uint8_t in_buf[4096];
static size_t in_len, in_pos;
static uint8_t out_buf[65536];
static size_t out_len;

void bridge_open(void)
{
  struct termios t;
  if (openpty(&pty_master, &pty_slave, bridge_pty_name, NULL, NULL) != 0) {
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

static int rx_enabled(void) { return (avr->data[emu_ucsr0b] >> emu_rxen0_bit) & 1; }

static void push(void)
{
  while (uart_xon && in_pos < in_len && rx_enabled()) {
    avr_raise_irq(uart_in, in_buf[in_pos++]);
  }
}

void bridge_service(void)
{
  if (bridge_unplugged) {
    uint8_t junk[4096];
    while (read(pty_master, junk, sizeof junk) > 0) {
    }
    in_len = in_pos = 0;
    out_len = 0;
    return;
  }
  if (rx_enabled() && in_pos >= in_len && uart_xon) {
    ssize_t n = read(pty_master, in_buf, sizeof in_buf);
    if (n > 0) {
      in_len = (size_t)n;
      in_pos = 0;
    }
  }
  push();
  if (out_len) {
    ssize_t n = write(pty_master, out_buf, out_len);
    if (n > 0) {
      memmove(out_buf, out_buf + n, out_len - (size_t)n);
      out_len -= (size_t)n;
    }
  }
}

static void out_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  if (out_len == sizeof out_buf) { /* nobody reads: drop the oldest half */
    memmove(out_buf, out_buf + sizeof out_buf / 2, sizeof out_buf / 2);
    out_len = sizeof out_buf / 2;
  }
  out_buf[out_len++] = (uint8_t)value;
  probes_uart_out();
}

static void in_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)param;
  probes_uart_byte((uint8_t)value);
}

static void xon_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)value; (void)param;
  uart_xon = 1;
  push();
}

static void xoff_notify(avr_irq_t *irq, uint32_t value, void *param)
{
  (void)irq; (void)value; (void)param;
  uart_xon = 0;
}

void bridge_attach(void)
{
  uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_register_notify(uart_in, in_notify, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), out_notify, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), xon_notify, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), xoff_notify, NULL);
}

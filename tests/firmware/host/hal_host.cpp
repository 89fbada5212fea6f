/* hal_host.cpp - see hal_host.h. */
#include <string.h>
#include "config.h"
#include "hal.h"
#include "hal_host.h"
#include "pins.h"
#include "protocol_defs.h"
#include "synth.h"

/* Fixed buffers (no allocation: keeps the fuzzer fast under ASan). */
static uint8_t rx[1 << 16];
static uint8_t rx_tick[1 << 16];
static size_t rx_head, rx_tail;
static uint16_t overruns;
static uint8_t tx[1 << 18];
static size_t tx_len;
static size_t tx_pending;
static uint32_t baud_acc; /* line bytes owed, in units of 1/UBOT_SYNTH_RATE_HZ */
static uint8_t eeprom[4096];
static bool eeprom_fail;
static bool enabled;
static bool started;
static uint16_t ticks;
static uint8_t cause;
static int16_t axis_out[3];
static int16_t max_enabled;

void hal_host_reset(bool keep_eeprom, uint8_t reset_cause)
{
  rx_head = rx_tail = 0;
  overruns = 0;
  tx_len = 0;
  tx_pending = 0;
  baud_acc = 0;
  if (!keep_eeprom) memset(eeprom, 0xFF, sizeof eeprom);
  eeprom_fail = false;
  enabled = false;
  started = false;
  ticks = 0;
  cause = reset_cause;
  axis_out[0] = axis_out[1] = axis_out[2] = 0;
  max_enabled = 0;
}

void hal_host_rx(const uint8_t *data, size_t n)
{
  for (size_t i = 0; i < n; i++) {
    size_t h = (rx_head + 1) & (sizeof rx - 1);
    if (h == rx_tail) {
      overruns++;
      continue;
    }
    rx[rx_head] = data[i];
    rx_tick[rx_head] = (uint8_t)ticks;
    rx_head = h;
  }
}
size_t hal_host_rx_pending(void) { return (rx_head - rx_tail) & (sizeof rx - 1); }

size_t hal_host_tx_take(uint8_t *dst, size_t max)
{
  size_t n = tx_len < max ? tx_len : max;
  if (n) memcpy(dst, tx, n);
  memmove(tx, tx + n, tx_len - n);
  tx_len -= n;
  return n;
}
size_t hal_host_tx_size(void) { return tx_len; }
const uint8_t *hal_host_tx_data(void) { return tx; }

/* One tick of line time: the UART sends UBOT_BAUD / 10 bytes per second. */
static void line_tick(void)
{
  baud_acc += UBOT_BAUD / 10;
  while (baud_acc >= UBOT_SYNTH_RATE_HZ) {
    baud_acc -= UBOT_SYNTH_RATE_HZ;
    if (tx_pending) tx_pending--;
  }
}

void hal_host_ticks(uint32_t n)
{
  for (uint32_t i = 0; i < n; i++) {
    if (started) {
      synth_tick(axis_out);
      for (int a = 0; a < 3; a++) {
        int16_t m = axis_out[a] < 0 ? (int16_t)-axis_out[a] : axis_out[a];
        if (enabled && m > max_enabled) max_enabled = m;
      }
    }
    line_tick();
    ticks++;
  }
}

void hal_host_skip(uint32_t n)
{
  ticks = (uint16_t)(ticks + n);
  tx_pending = 0;
}
int16_t hal_host_axis(uint8_t axis) { return axis_out[axis]; }
int16_t hal_host_max_enabled(void) { return max_enabled; }
uint8_t *hal_host_eeprom(void) { return eeprom; }
void hal_host_eeprom_fail(bool fail) { eeprom_fail = fail; }

void hal_init(void) { enabled = false; }
void hal_coils_enable(bool on) { enabled = on; }
bool hal_coils_enabled(void) { return enabled; }
void hal_synth_start(void) { started = true; }

int16_t hal_uart_read(uint8_t *tick)
{
  if (rx_head == rx_tail) return -1;
  uint8_t b = rx[rx_tail];
  *tick = rx_tick[rx_tail];
  rx_tail = (rx_tail + 1) & (sizeof rx - 1);
  return b;
}

void hal_uart_write(const uint8_t *data, uint8_t n)
{
  size_t room = sizeof tx - tx_len;
  size_t m = n < room ? n : room;
  memcpy(tx + tx_len, data, m);
  tx_len += m;
  /* A full queue waits on the chip until the line has taken enough. */
  tx_pending += n;
  if (tx_pending > UBOT_TX_BUFFER_SIZE - 1) tx_pending = UBOT_TX_BUFFER_SIZE - 1;
}
uint8_t hal_uart_tx_pending(void) { return (uint8_t)tx_pending; }
uint16_t hal_uart_overruns(void) { return overruns; }
void hal_uart_clear_overruns(void) { overruns = 0; }
uint16_t hal_ticks(void) { return ticks; }

int16_t hal_coil_duty_q15(uint8_t coil)
{
  if (!enabled) return 0;
  int16_t v = axis_out[UBOT_COIL_AXIS(coil)];
  if ((coil & 1) && ((UBOT_PAIR_OPPOSED_MASK >> UBOT_COIL_AXIS(coil)) & 1)) v = (int16_t)-v;
  return (int16_t)(v * (32768 / UBOT_PWM_PERIOD_COUNTS));
}

void hal_eeprom_read(uint16_t addr, void *dst, uint8_t n)
{
  for (uint8_t i = 0; i < n; i++) ((uint8_t *)dst)[i] = eeprom[(addr + i) % sizeof eeprom];
}

void hal_eeprom_write(uint16_t addr, const void *src, uint8_t n)
{
  for (uint8_t i = 0; i < n; i++) {
    uint8_t b = ((const uint8_t *)src)[i];
    eeprom[(addr + i) % sizeof eeprom] = eeprom_fail ? (uint8_t)(b ^ 0x5A) : b;
  }
}

void hal_watchdog_kick(void) {}
uint8_t hal_reset_cause(void) { return cause; }
uint8_t hal_irq_save(void) { return 0; }
void hal_irq_restore(uint8_t state) { (void)state; }

/*
 * hal_avr.cpp - the ATmega2560 side of hal.h. With synth_isr.S (the synthesis
 * interrupt) the only code that touches registers (through pins.h).
 */
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include "config.h"
#include "hal.h"
#include "pins.h"
#include "wire/protocol_defs.h"

static uint16_t ticks_ext;
static uint8_t ticks_last;
static volatile uint8_t rx_buf[UBOT_RX_BUFFER_SIZE];
static volatile uint8_t rx_tick[UBOT_RX_BUFFER_SIZE]; /* GPIOR1 at arrival */
static volatile uint8_t rx_head;
static volatile uint8_t rx_tail;
static volatile uint16_t rx_overruns;
static volatile uint8_t tx_buf[UBOT_TX_BUFFER_SIZE];
static volatile uint8_t tx_head; /* written by the main loop */
static volatile uint8_t tx_tail; /* written by the UDRE interrupt */
static uint8_t reset_flags __attribute__((section(".noinit")));

/* Runs before main and before .data init: save and clear the reset cause
 * and stop a watchdog left running by a watchdog reset. */
extern "C" void hal_early(void) __attribute__((naked, used, section(".init3")));
extern "C" void hal_early(void)
{
  reset_flags = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

#define PWM_OFF ((uint16_t)UBOT_PWM_PERIOD_COUNTS)

/* Fast PWM mode 14 (TOP = ICRn), inverted outputs A, B, C, clk/1. */
#define HAL_TIMER_SETUP(n)                                                   \
  do {                                                                       \
    TCCR##n##B = 0;                                                          \
    TCCR##n##A = 0;                                                          \
    ICR##n = UBOT_PWM_TOP;                                                   \
    OCR##n##A = PWM_OFF;                                                     \
    OCR##n##B = PWM_OFF;                                                     \
    OCR##n##C = PWM_OFF;                                                     \
    TCNT##n = 0;                                                             \
    TCCR##n##A = (1 << COM##n##A1) | (1 << COM##n##A0) | (1 << COM##n##B1) | \
                 (1 << COM##n##B0) | (1 << COM##n##C1) | (1 << COM##n##C0) | \
                 (1 << WGM##n##1);                                           \
  } while (0)
#define HAL_TIMER_START(n) (TCCR##n##B = (1 << WGM##n##3) | (1 << WGM##n##2) | (1 << CS##n##0))

void hal_init(void)
{
  cli();
  /* Bridges disabled first. */
  UBOT_EN_R_PORT &= (uint8_t)~UBOT_EN_MASK;
  UBOT_EN_L_PORT &= (uint8_t)~UBOT_EN_MASK;
  UBOT_EN_R_DDR |= UBOT_EN_MASK;
  UBOT_EN_L_DDR |= UBOT_EN_MASK;
  /* PWM pins low, outputs. */
  PORTB &= (uint8_t)~UBOT_PWM_DDRB_MASK;
  PORTE &= (uint8_t)~UBOT_PWM_DDRE_MASK;
  PORTH &= (uint8_t)~UBOT_PWM_DDRH_MASK;
  PORTL &= (uint8_t)~UBOT_PWM_DDRL_MASK;
  DDRB |= UBOT_PWM_DDRB_MASK;
  DDRE |= UBOT_PWM_DDRE_MASK;
  DDRH |= UBOT_PWM_DDRH_MASK;
  DDRL |= UBOT_PWM_DDRL_MASK;
  HAL_TIMER_SETUP(1);
  HAL_TIMER_SETUP(3);
  HAL_TIMER_SETUP(4);
  HAL_TIMER_SETUP(5);
  /* Started back to back: the four PWMs stay within a few clocks. */
  HAL_TIMER_START(1);
  HAL_TIMER_START(3);
  HAL_TIMER_START(4);
  HAL_TIMER_START(5);
  /* Timer 0 is not used. Built as an Arduino sketch, the core's init() has
   * started its millis() overflow interrupt before setup(): stop it, so that
   * the same three interrupts run in both builds (synthesis, UART RX and TX). */
  TIMSK0 = 0;
  /* Synthesis tick: timer 2 CTC, clk/8; interrupt enabled by hal_synth_start. */
  TCCR2A = (1 << WGM21);
  TCCR2B = 0;
  OCR2A = (uint8_t)UBOT_SYNTH_TIMER_COMPARE;
  TCNT2 = 0;
  TIMSK2 = 0;
  /* UART0 8N1, double speed, receive interrupt. */
  const uint16_t ubrr = (uint16_t)((UBOT_F_CPU_HZ + 4UL * UBOT_BAUD) / (8UL * UBOT_BAUD) - 1UL);
  UBRR0 = ubrr;
  UCSR0A = (1 << U2X0);
  UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
  UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);
  rx_head = rx_tail = 0;
  rx_overruns = 0;
  tx_head = tx_tail = 0;
  GPIOR0 = 0; /* last sign per axis, owned by synth_isr.S */
  GPIOR1 = 0; /* tick counter, incremented by synth_isr.S */
  ticks_ext = 0;
  ticks_last = 0;
  wdt_enable(UBOT_HW_WATCHDOG_WDTO);
  sei();
}

void hal_synth_start(void)
{
  TCNT2 = 0;
  TIFR2 = (1 << OCF2A);
  TIMSK2 = (1 << OCIE2A);
  TCCR2B = (1 << CS21);
}

void hal_coils_enable(bool on)
{
  if (on) {
    UBOT_EN_R_PORT |= UBOT_EN_MASK;
    UBOT_EN_L_PORT |= UBOT_EN_MASK;
  } else {
    UBOT_EN_R_PORT &= (uint8_t)~UBOT_EN_MASK;
    UBOT_EN_L_PORT &= (uint8_t)~UBOT_EN_MASK;
  }
}

bool hal_coils_enabled(void) { return (UBOT_EN_R_PORT & UBOT_EN_MASK) != 0; }

int16_t hal_uart_read(uint8_t *tick)
{
  uint8_t t = rx_tail;
  if (t == rx_head) return -1;
  uint8_t b = rx_buf[t];
  *tick = rx_tick[t];
  rx_tail = (uint8_t)((t + 1) & (UBOT_RX_BUFFER_SIZE - 1));
  return b;
}

void hal_uart_write(const uint8_t *data, uint8_t n)
{
  for (uint8_t i = 0; i < n; i++) {
    uint8_t h = tx_head;
    uint8_t next = (uint8_t)((h + 1) & (UBOT_TX_BUFFER_SIZE - 1));
    while (next == tx_tail) {
      /* full: the UDRE interrupt makes room within a byte time */
    }
    tx_buf[h] = data[i];
    tx_head = next;
    /* Only the interrupt clears UDRIE0, and only when the buffer is empty, so
     * setting it after the byte is in cannot lose the byte. */
    UCSR0B |= (1 << UDRIE0);
  }
}

uint8_t hal_uart_tx_pending(void)
{
  return (uint8_t)((tx_head - tx_tail) & (UBOT_TX_BUFFER_SIZE - 1));
}

ISR(USART0_UDRE_vect)
{
  uint8_t t = tx_tail;
  if (t == tx_head) {
    UCSR0B &= (uint8_t)~(1 << UDRIE0);
    return;
  }
  UDR0 = tx_buf[t];
  t = (uint8_t)((t + 1) & (UBOT_TX_BUFFER_SIZE - 1));
  tx_tail = t;
  if (t == tx_head) UCSR0B &= (uint8_t)~(1 << UDRIE0);
}

uint16_t hal_uart_overruns(void)
{
  uint8_t s = hal_irq_save();
  uint16_t v = rx_overruns;
  hal_irq_restore(s);
  return v;
}

void hal_uart_clear_overruns(void)
{
  uint8_t s = hal_irq_save();
  rx_overruns = 0;
  hal_irq_restore(s);
}

ISR(USART0_RX_vect)
{
  uint8_t status = UCSR0A;
  uint8_t b = UDR0;
  if (status & (1 << DOR0)) rx_overruns++;
  uint8_t h = (uint8_t)((rx_head + 1) & (UBOT_RX_BUFFER_SIZE - 1));
  if (h == rx_tail) {
    rx_overruns++;
  } else {
    rx_buf[rx_head] = b;
    rx_tick[rx_head] = GPIOR1;
    rx_head = h;
  }
}

uint16_t hal_ticks(void)
{
  /* The ISR keeps an 8-bit count in GPIOR1 (3 cycles); extend it here. Must
   * be called at least every 255 ticks (25 ms): main loop, EEPROM writes. */
  uint8_t t = GPIOR1;
  ticks_ext = (uint16_t)(ticks_ext + (uint8_t)(t - ticks_last));
  ticks_last = t;
  return ticks_ext;
}

void hal_eeprom_read(uint16_t addr, void *dst, uint8_t n)
{
  eeprom_read_block(dst, (const void *)(uintptr_t)addr, n);
}

void hal_eeprom_write(uint16_t addr, const void *src, uint8_t n)
{
  for (uint8_t i = 0; i < n; i++) {
    eeprom_update_byte((uint8_t *)(uintptr_t)(addr + i), ((const uint8_t *)src)[i]);
    wdt_reset();
    (void)hal_ticks(); /* 3.4 ms per byte: keep the tick extension current */
  }
}

void hal_watchdog_kick(void) { wdt_reset(); }

uint8_t hal_reset_cause(void)
{
  if (reset_flags & (1 << WDRF)) return UBOT_RESET_WATCHDOG;
  if (reset_flags & (1 << BORF)) return UBOT_RESET_BROWN_OUT;
  if (reset_flags & (1 << EXTRF)) return UBOT_RESET_EXTERNAL;
  if (reset_flags & (1 << PORF)) return UBOT_RESET_POWER_ON;
  return UBOT_RESET_UNKNOWN;
}

uint8_t hal_irq_save(void)
{
  uint8_t s = SREG;
  cli();
  return s;
}

void hal_irq_restore(uint8_t state) { SREG = state; }

/* Signed duty of one coil from its compare registers (Q15, + = RPWM). */
static int16_t coil_duty(volatile uint16_t *r, volatile uint16_t *l)
{
  uint8_t st = hal_irq_save();
  uint16_t ro = *r, lo = *l;
  hal_irq_restore(st);
  int16_t rc = ro >= PWM_OFF ? 0 : (int16_t)(PWM_OFF - ro);
  int16_t lc = lo >= PWM_OFF ? 0 : (int16_t)(PWM_OFF - lo);
  return (int16_t)((rc - lc) * (32768 / UBOT_PWM_PERIOD_COUNTS));
}

int16_t hal_coil_duty_q15(uint8_t coil)
{
  if (!hal_coils_enabled()) return 0;
  switch (coil) {
    case 0: return coil_duty(&UBOT_COIL0_RPWM, &UBOT_COIL0_LPWM);
    case 1: return coil_duty(&UBOT_COIL1_RPWM, &UBOT_COIL1_LPWM);
    case 2: return coil_duty(&UBOT_COIL2_RPWM, &UBOT_COIL2_LPWM);
    case 3: return coil_duty(&UBOT_COIL3_RPWM, &UBOT_COIL3_LPWM);
    case 4: return coil_duty(&UBOT_COIL4_RPWM, &UBOT_COIL4_LPWM);
    case 5: return coil_duty(&UBOT_COIL5_RPWM, &UBOT_COIL5_LPWM);
    default: return 0;
  }
}

/* The synthesis interrupt itself is synth_isr.S (TIMER2_COMPA_vect). */

// ubot coil-driver firmware for the Arduino Mega 2560 (docs/firmware.md).
//
// Arduino IDE 2: open this file, pick Tools > Board > Arduino Mega or Mega 2560
// (processor ATmega2560) and upload. All sources are in src/, which the IDE
// compiles with the sketch. The firmware drives the timers, the UART and the
// watchdog itself: do not use Serial, analogWrite, millis() or delay() here.
// The host speaks a binary protocol (docs/protocol.md), so the Serial Monitor
// shows nothing useful: use `ubot firmware ping PORT`.
#include "src/app.h"
#include "src/hal.h"
#include "src/static_checks.h"

void setup() {
  hal_init();  // bridges off first, then timers, UART, watchdog
  app_init();
}

void loop() {
  app_poll();
}

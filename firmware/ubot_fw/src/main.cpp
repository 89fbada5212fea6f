/* main.cpp - entry point of the bare avr-libc build (CMake, PlatformIO). The
 * Arduino IDE build has the core's main() and calls the same two functions
 * from ubot_fw.ino instead. */
#ifndef ARDUINO
#include "app.h"
#include "hal.h"
#include "static_checks.h"

int main(void)
{
  hal_init();
  app_init();
  for (;;) {
    app_poll();
  }
}
#endif

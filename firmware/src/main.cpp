/* main.cpp - ubot coil driver firmware entry point (ATmega2560). */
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

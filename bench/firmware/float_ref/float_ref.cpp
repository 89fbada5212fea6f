/*
 * float_ref.cpp - benchmark reference only, never flashed on the rig.
 *
 * What the published lab firmware does per field update, for comparison
 * with ubot's fixed-point interrupt: in loop(), take the time, evaluate
 * eq. 1 with float sin/cos (six calls: wt, alpha, gamma), and write each coil with analogWrite() on the
 * active side and digitalWrite(LOW) on the other. Pin PB0 (D53) is high
 * during one update so the emulator can time it (ubot_emu --probe B0).
 * Same coil pins as firmware/ubot_fw/src/pins.h.
 */
#include <Arduino.h>
#include <math.h>

static const uint8_t RPWM[6] = {11, 13, 2, 6, 8, 45};
static const uint8_t LPWM[6] = {12, 5, 3, 7, 46, 44};
static const uint8_t R_EN[6] = {22, 23, 24, 25, 26, 27};
static const uint8_t L_EN[6] = {37, 36, 35, 34, 33, 32};

/* A fixed command: alpha 0.6 rad, gamma 0.3 rad, 5 Hz, amplitude 0.5. */
static float alpha = 0.6f, gamma_ = 0.3f, f_hz = 5.0f, amplitude = 0.5f;
static const float gain[3] = {1.0f, 1.0f, 1.0f};

void setup()
{
  DDRB |= 1;
  for (uint8_t c = 0; c < 6; c++) {
    pinMode(RPWM[c], OUTPUT);
    pinMode(LPWM[c], OUTPUT);
    pinMode(R_EN[c], OUTPUT);
    pinMode(L_EN[c], OUTPUT);
    digitalWrite(R_EN[c], HIGH);
    digitalWrite(L_EN[c], HIGH);
  }
}

void loop()
{
  PORTB |= 1;
  float t = micros() * 1e-6f;
  float wt = 2.0f * (float)M_PI * f_hz * t;
  float c = cosf(wt), s = sinf(wt);
  /* The lab firmware re-evaluates the attitude terms every update too. */
  float ca = cosf(alpha), sa = sinf(alpha), cg = cosf(gamma_), sg = sinf(gamma_);
  float b[3];
  b[0] = cg * ca * c + sa * s;
  b[1] = -cg * sa * c + ca * s;
  b[2] = sg * c;
  for (uint8_t coil = 0; coil < 6; coil++) {
    float v = amplitude * gain[coil >> 1] * b[coil >> 1];
    int duty = (int)(fabsf(v) * 255.0f);
    if (v >= 0) {
      analogWrite(RPWM[coil], duty);
      digitalWrite(LPWM[coil], LOW);
    } else {
      digitalWrite(RPWM[coil], LOW);
      analogWrite(LPWM[coil], duty);
    }
  }
  PORTB &= (uint8_t)~1;
}

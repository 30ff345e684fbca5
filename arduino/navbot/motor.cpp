// motor.cpp - see motor.h.
#include "motor.h"

#include <Arduino.h>

#include "config.h"

static const uint8_t kPwmPin[WHEEL_COUNT] = {PIN_LEFT_PWM, PIN_RIGHT_PWM};
static const uint8_t kDirPin[WHEEL_COUNT] = {PIN_LEFT_DIR, PIN_RIGHT_DIR};
static int16_t applied[WHEEL_COUNT];

void motor_init() {
  for (uint8_t w = 0; w < WHEEL_COUNT; ++w) {
    // Drive the pins low before making them outputs: no start-up twitch.
    digitalWrite(kPwmPin[w], LOW);
    pinMode(kPwmPin[w], OUTPUT);
    digitalWrite(kDirPin[w], DIR_FORWARD_LEVEL);
    pinMode(kDirPin[w], OUTPUT);
  }
}

void motor_set(uint8_t wheel, int16_t duty) {
  if (wheel >= WHEEL_COUNT) return;
  if (duty > PWM_MAX) duty = PWM_MAX;
  if (duty < -PWM_MAX) duty = -PWM_MAX;
  // DIR changes only with a non-zero duty, so a stop never flips it.
  if (duty != 0) {
    digitalWrite(kDirPin[wheel], duty > 0 ? DIR_FORWARD_LEVEL : !DIR_FORWARD_LEVEL);
  }
  analogWrite(kPwmPin[wheel], duty < 0 ? -duty : duty);
  applied[wheel] = duty;
}

int16_t motor_duty(uint8_t wheel) { return wheel < WHEEL_COUNT ? applied[wheel] : 0; }

void motor_stop_all() {
  for (uint8_t w = 0; w < WHEEL_COUNT; ++w) motor_set(w, 0);
}

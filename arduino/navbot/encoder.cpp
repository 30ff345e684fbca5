// encoder.cpp - see encoder.h.
//
// Every edge of both channels is counted (x4 decoding), so one tick is one
// edge; TICKS_PER_M is in those units. All four encoder pins sit on real
// external interrupts (D18..D21): the paper's pins 5, 6, 12 and 13 cannot
// take attachInterrupt on a Mega 2560.
#include "encoder.h"

#include <Arduino.h>

#include "config.h"

// Index: (previous AB << 2) | current AB, with AB = (A << 1) | B.
// Forward (A leads B) runs 00 -> 10 -> 11 -> 01; a double step (both bits
// changed, a missed edge) counts 0 rather than guessing a direction.
static const int8_t kStep[16] = {0, -1, 1, 0, 1, 0, 0, -1, -1, 0, 0, 1, 0, 1, -1, 0};

struct Channel {
  volatile uint8_t* in_a;
  volatile uint8_t* in_b;
  uint8_t mask_a;
  uint8_t mask_b;
};

static Channel channel[WHEEL_COUNT];
static volatile int32_t count[WHEEL_COUNT];
static volatile uint8_t last_ab[WHEEL_COUNT];

static inline uint8_t read_ab(const Channel& c) {
  // Direct port reads: digitalRead costs ~4x as much, at up to ~8000 edges/s.
  return static_cast<uint8_t>(((*c.in_a & c.mask_a) ? 2 : 0) | ((*c.in_b & c.mask_b) ? 1 : 0));
}

static inline void on_edge(uint8_t wheel) {
  const uint8_t ab = read_ab(channel[wheel]);
  count[wheel] += kStep[(last_ab[wheel] << 2) | ab];
  last_ab[wheel] = ab;
}

static void isr_left() { on_edge(WHEEL_LEFT); }
static void isr_right() { on_edge(WHEEL_RIGHT); }

static void setup_channel(uint8_t wheel, uint8_t pin_a, uint8_t pin_b, void (*isr)()) {
  // Pull-ups: Hall encoders usually have open-collector outputs.
  pinMode(pin_a, INPUT_PULLUP);
  pinMode(pin_b, INPUT_PULLUP);
  Channel& c = channel[wheel];
  c.in_a = portInputRegister(digitalPinToPort(pin_a));
  c.in_b = portInputRegister(digitalPinToPort(pin_b));
  c.mask_a = digitalPinToBitMask(pin_a);
  c.mask_b = digitalPinToBitMask(pin_b);
  last_ab[wheel] = read_ab(c);
  attachInterrupt(digitalPinToInterrupt(pin_a), isr, CHANGE);
  attachInterrupt(digitalPinToInterrupt(pin_b), isr, CHANGE);
}

void encoder_init() {
  setup_channel(WHEEL_LEFT, PIN_LEFT_ENC_A, PIN_LEFT_ENC_B, isr_left);
  setup_channel(WHEEL_RIGHT, PIN_RIGHT_ENC_A, PIN_RIGHT_ENC_B, isr_right);
}

int32_t encoder_read(uint8_t wheel) {
  // A 32-bit read is four byte loads on the AVR: keep the ISR out of it.
  noInterrupts();
  const int32_t n = count[wheel];
  interrupts();
  return n;
}

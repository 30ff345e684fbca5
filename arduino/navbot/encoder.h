// encoder.h - quadrature wheel encoders, counted in interrupts (pins in config.h).
#ifndef NAVBOT_ENCODER_H
#define NAVBOT_ENCODER_H

#include <stdint.h>

void encoder_init();
// Signed edge count since start, forward positive (TICKS_PER_M per metre).
int32_t encoder_read(uint8_t wheel);

#endif  // NAVBOT_ENCODER_H

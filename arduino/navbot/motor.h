// motor.h - Cytron PWM + DIR drivers, one per wheel (pins in config.h).
#ifndef NAVBOT_MOTOR_H
#define NAVBOT_MOTOR_H

#include <stdint.h>

void motor_init();
// duty in -PWM_MAX..PWM_MAX, positive drives the wheel forward; clamped.
void motor_set(uint8_t wheel, int16_t duty);
void motor_stop_all();

#endif  // NAVBOT_MOTOR_H

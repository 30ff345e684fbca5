// motor.h - Cytron PWM + DIR drivers, one per wheel (pins in config.h).
#ifndef NAVBOT_MOTOR_H
#define NAVBOT_MOTOR_H

#include <stdint.h>

void motor_init();
// duty in -PWM_MAX..PWM_MAX, positive drives the wheel forward; clamped.
void motor_set(uint8_t wheel, int16_t duty);
void motor_stop_all();
// The duty last applied to wheel (after clamping), for the wheel_diag topic.
int16_t motor_duty(uint8_t wheel);

#endif  // NAVBOT_MOTOR_H

// pid.h - per-wheel speed controller: feed-forward + PI(D), gains in config.h.
// No Arduino header: plain arithmetic, testable on the host.
#ifndef NAVBOT_PID_H
#define NAVBOT_PID_H

#include <stdint.h>

struct Pid {
  float integral;      // duty counts
  float prev_error;    // m/s
};

void pid_reset(Pid* pid);
// Returns the duty (-PWM_MAX..PWM_MAX) for target/measured speeds in m/s
// over a step of dt_s seconds.
int16_t pid_update(Pid* pid, float target_mps, float measured_mps, float dt_s);

#endif  // NAVBOT_PID_H

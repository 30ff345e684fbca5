// pid.cpp - see pid.h.
#include "pid.h"

#include "config.h"

#include <math.h>

void pid_reset(Pid* pid) {
  pid->integral = 0.0f;
  pid->prev_error = 0.0f;
}

int16_t pid_update(Pid* pid, float target_mps, float measured_mps, float dt_s) {
  const float error = target_mps - measured_mps;
  const float derivative = dt_s > 0.0f ? (error - pid->prev_error) / dt_s : 0.0f;
  pid->prev_error = error;
  const float base = PID_KF * target_mps + PID_KP * error + PID_KD * derivative;
  const float candidate = pid->integral + PID_KI * error * dt_s;
  float out = base + candidate;
  // Anti-windup: integrate only near the target (PID_I_BAND, not during a
  // step's rise), and only while the output is not saturated, or when the
  // step brings it back; otherwise a stalled wheel winds up for seconds.
  const bool near = fabsf(error) <= PID_I_BAND * fabsf(target_mps);
  if (near && ((out <= PWM_MAX && out >= -PWM_MAX) || (out > PWM_MAX && error < 0.0f) ||
               (out < -PWM_MAX && error > 0.0f))) {
    pid->integral = candidate;
  }
  out = base + pid->integral;
  if (out > PWM_MAX) out = PWM_MAX;
  if (out < -PWM_MAX) out = -PWM_MAX;
  return static_cast<int16_t>(out >= 0.0f ? out + 0.5f : out - 0.5f);
}

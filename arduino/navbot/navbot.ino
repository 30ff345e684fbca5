// navbot.ino - Arduino Mega 2560 motor firmware of the person-following robot.
//
// A rosserial (rev 1) device: subscribes to cmd_vel (geometry_msgs/Twist),
// runs a speed PID per wheel every CONTROL_PERIOD_MS from the encoders, and
// publishes the measured wheel speeds on "speed" (Vector3Stamped: x left m/s,
// y right m/s, z control period s). rosserial has no motor watchdog, so this
// sketch is where the robot stops on its own: see the safety rules below.
//
// Link states: kUnsynced (silent, ignores everything but the handshake) ->
// host's empty topic-0 request -> kAwaitTime (topics announced, cmd_vel
// accepted) -> first time reply -> kSynced (also publishes "speed", whose
// stamps need the host's clock).
//
// Safety rules:
//  - no valid cmd_vel for CMD_TIMEOUT_MS -> PWM 0 and PID integrators reset;
//  - a NaN/inf or out-of-float-range Twist, or one with a component beyond
//    TWIST_CORRUPT_FACTOR times its limit (corruption that passed the 8-bit
//    checksum) -> dropped, stop at once; it never refreshes the watchdog;
//  - a Twist of the wrong length, any frame with bad framing, an unknown
//    topic -> dropped; none of them refreshes the watchdog;
//  - handshake, tx-stop (topic 11) and host silence (no time reply for
//    HOST_TIMEOUT_MS) -> stop; tx-stop and silence also -> kUnsynced;
//  - commands are clamped to MAX_LINEAR_MPS / MAX_ANGULAR_RADPS and then
//    scaled so no wheel exceeds MAX_WHEEL_SPEED_MPS (keeps the curvature).
#include <Arduino.h>
#include <avr/sleep.h>

#include "config.h"
#include "encoder.h"
#include "motor.h"
#include "pid.h"
#include "wire.h"

enum LinkState : uint8_t { kUnsynced, kAwaitTime, kSynced };

static void on_frame(void* ctx, uint16_t topic, const uint8_t* payload, uint16_t len);

static wire::Parser parser(on_frame, nullptr);
static uint8_t tx[WIRE_TX_BUFFER];

static LinkState link_state = kUnsynced;
static uint32_t last_time_request_ms;
static uint32_t time_request_sent_ms;
static uint32_t last_time_reply_ms;
// Host time at millis() == sync_ms.
static uint32_t sync_sec, sync_nsec, sync_ms;

static bool cmd_valid = false;
static uint32_t last_cmd_ms;
static float target_mps[WHEEL_COUNT];

static Pid pid[WHEEL_COUNT];
static int32_t last_ticks[WHEEL_COUNT];
static float speed_mps[WHEEL_COUNT];
static uint32_t last_control_ms;
static uint32_t last_control_us;
static float control_period_s = CONTROL_PERIOD_MS / 1000.0f;
static uint32_t last_publish_ms;
static uint32_t speed_seq;

// ---- Output ----------------------------------------------------------------

static void send(uint16_t topic, uint16_t payload_len) {
  const uint16_t n = wire::finish_frame(tx, sizeof tx, topic, payload_len);
  if (n) Serial.write(tx, n);
}

static void request_time(uint32_t now_ms) {
  // The device's request is an all-zero std_msgs/Time; the host answers with its clock.
  memset(tx + wire::kHeaderSize, 0, 8);
  send(wire::kTopicTime, 8);
  last_time_request_ms = now_ms;
  time_request_sent_ms = now_ms;
}

static void announce_topics() {
  uint8_t* p = tx + wire::kHeaderSize;
  const uint16_t room = sizeof tx - wire::kOverhead;
  // buffer_size tells the host the largest message each side can take.
  send(wire::kTopicPublisher,
       wire::encode_topic_info(p, room, TOPIC_ID_SPEED, SPEED_TOPIC_NAME, SPEED_MSG_TYPE,
                               SPEED_MSG_MD5, WIRE_TX_BUFFER - wire::kOverhead));
  send(wire::kTopicPublisher,
       wire::encode_topic_info(p, room, TOPIC_ID_WHEEL_DIAG, WHEEL_DIAG_TOPIC_NAME,
                               WHEEL_DIAG_MSG_TYPE, WHEEL_DIAG_MSG_MD5,
                               WIRE_TX_BUFFER - wire::kOverhead));
  send(wire::kTopicSubscriber,
       wire::encode_topic_info(p, room, TOPIC_ID_CMD_VEL, CMD_VEL_TOPIC_NAME, CMD_VEL_MSG_TYPE,
                               CMD_VEL_MSG_MD5, WIRE_MAX_PAYLOAD));
}

static void publish_speed(uint32_t now_ms) {
  const uint32_t elapsed_ms = now_ms - sync_ms;
  uint32_t sec = sync_sec + elapsed_ms / 1000;
  uint32_t nsec = sync_nsec + (elapsed_ms % 1000) * 1000000UL;
  if (nsec >= 1000000000UL) {
    nsec -= 1000000000UL;
    ++sec;
  }
  uint8_t* p = tx + wire::kHeaderSize;
  send(TOPIC_ID_SPEED,
       wire::encode_vector3_stamped(p, sizeof tx - wire::kOverhead, speed_seq++, sec, nsec,
                                    SPEED_FRAME_ID, speed_mps[WHEEL_LEFT],
                                    speed_mps[WHEEL_RIGHT], control_period_s));
  const int32_t diag[4] = {encoder_read(WHEEL_LEFT), encoder_read(WHEEL_RIGHT),
                           motor_duty(WHEEL_LEFT), motor_duty(WHEEL_RIGHT)};
  send(TOPIC_ID_WHEEL_DIAG, wire::encode_int32_array(p, sizeof tx - wire::kOverhead, diag, 4));
}

// ---- Motion ----------------------------------------------------------------

static void stop_motors() {
  cmd_valid = false;
  for (uint8_t w = 0; w < WHEEL_COUNT; ++w) {
    target_mps[w] = 0.0f;
    pid_reset(&pid[w]);
  }
  motor_stop_all();
}

static float clampf(float v, float limit) { return v > limit ? limit : (v < -limit ? -limit : v); }

// Every component, not just the two a differential drive uses: a host only ever
// sends values near the limits, so a wild one anywhere marks the frame corrupt.
static bool plausible_twist(const wire::Twist& twist) {
  for (uint8_t i = 0; i < 3; ++i) {
    if (fabs(twist.linear[i]) > TWIST_CORRUPT_FACTOR * MAX_LINEAR_MPS) return false;
    if (fabs(twist.angular[i]) > TWIST_CORRUPT_FACTOR * MAX_ANGULAR_RADPS) return false;
  }
  return true;
}

static void accept_twist(const wire::Twist& twist, uint32_t now_ms) {
  const float linear = clampf(twist.linear[0], MAX_LINEAR_MPS);
  const float angular = clampf(twist.angular[2], MAX_ANGULAR_RADPS);
  float left = linear - angular * WHEEL_OFFSET_M;
  float right = linear + angular * WHEEL_OFFSET_M;
  const float biggest = fabs(left) > fabs(right) ? fabs(left) : fabs(right);
  if (biggest > MAX_WHEEL_SPEED_MPS) {
    left *= MAX_WHEEL_SPEED_MPS / biggest;
    right *= MAX_WHEEL_SPEED_MPS / biggest;
  }
  target_mps[WHEEL_LEFT] = left;
  target_mps[WHEEL_RIGHT] = right;
  cmd_valid = true;
  last_cmd_ms = now_ms;
}

static void control_step() {
  const uint32_t now_us = micros();
  const float dt_s = (now_us - last_control_us) * 1e-6f;
  last_control_us = now_us;
  if (dt_s <= 0.0f) return;
  control_period_s = dt_s;
  for (uint8_t w = 0; w < WHEEL_COUNT; ++w) {
    const int32_t ticks = encoder_read(w);
    const float raw_mps = (ticks - last_ticks[w]) / TICKS_PER_M / dt_s;
    last_ticks[w] = ticks;
    speed_mps[w] += SPEED_FILTER_ALPHA * (raw_mps - speed_mps[w]);
    if (!cmd_valid || target_mps[w] == 0.0f) {
      // A zero target means stop, not "servo to zero": no hunting at rest.
      pid_reset(&pid[w]);
      motor_set(w, 0);
    } else {
      motor_set(w, pid_update(&pid[w], target_mps[w], speed_mps[w], dt_s));
    }
  }
}

// ---- Input -----------------------------------------------------------------

static void on_frame(void*, uint16_t topic, const uint8_t* payload, uint16_t len) {
  const uint32_t now_ms = millis();
  switch (topic) {
    case wire::kTopicPublisher:
      if (len != 0) return;
      // A (re)connecting host starts a new session: old commands do not carry over.
      stop_motors();
      request_time(now_ms);
      announce_topics();
      link_state = kAwaitTime;
      last_time_reply_ms = now_ms;
      return;
    case wire::kTopicTxStop:
      if (len != 0) return;
      stop_motors();
      link_state = kUnsynced;
      return;
    case wire::kTopicTime: {
      uint32_t sec, nsec;
      if (link_state == kUnsynced || !wire::decode_time(payload, len, &sec, &nsec)) return;
      // The reply is about half a round trip old by now.
      const uint32_t half_rtt_ms = (now_ms - time_request_sent_ms) / 2;
      sync_ms = now_ms;
      sync_sec = sec + half_rtt_ms / 1000;
      sync_nsec = nsec + (half_rtt_ms % 1000) * 1000000UL;
      if (sync_nsec >= 1000000000UL) {
        sync_nsec -= 1000000000UL;
        ++sync_sec;
      }
      last_time_reply_ms = now_ms;
      link_state = kSynced;
      return;
    }
    case TOPIC_ID_CMD_VEL: {
      if (link_state == kUnsynced) return;
      wire::Twist twist;
      switch (wire::decode_twist(payload, len, &twist)) {
        case wire::kTwistOk:
          if (plausible_twist(twist)) {
            accept_twist(twist, now_ms);
          } else {
            stop_motors();
          }
          return;
        case wire::kTwistNotFinite:
          stop_motors();
          return;
        case wire::kTwistBadLength:
          return;  // not a Twist: ignore, and let the watchdog run on
      }
      return;
    }
    default:
      return;  // unknown topic (parameter/log replies included): ignore
  }
}

// ---- Arduino entry points --------------------------------------------------

void setup() {
  // The core's init() starts every timer for analogWrite; only timer 0 (millis), 2 (D9) and
  // 3 (D3) have a use here. Stopped, timers 1, 4 and 5 cost the simulated Mega most of its
  // host CPU (simavr steps each compare match) and change nothing on the board.
  TCCR1B = 0;
  TCCR4B = 0;
  TCCR5B = 0;
  motor_init();
  encoder_init();
  stop_motors();
  Serial.begin(SERIAL_BAUD);
  last_control_ms = millis();
  last_control_us = micros();
  for (uint8_t w = 0; w < WHEEL_COUNT; ++w) last_ticks[w] = encoder_read(w);
}

void loop() {
  for (uint8_t i = 0; i < SERIAL_RX_BYTES_PER_PASS && Serial.available() > 0; ++i) {
    parser.feed(static_cast<uint8_t>(Serial.read()));
  }
  const uint32_t now_ms = millis();

  if (cmd_valid && (uint32_t)(now_ms - last_cmd_ms) >= CMD_TIMEOUT_MS) stop_motors();

  if (link_state != kUnsynced && (uint32_t)(now_ms - last_time_reply_ms) >= HOST_TIMEOUT_MS) {
    stop_motors();
    link_state = kUnsynced;
  }

  if ((uint32_t)(now_ms - last_control_ms) >= CONTROL_PERIOD_MS) {
    // Keep the cadence, but after a long stall (blocking writes) start afresh
    // instead of running a burst of catch-up steps.
    last_control_ms += CONTROL_PERIOD_MS;
    if ((uint32_t)(now_ms - last_control_ms) >= CONTROL_PERIOD_MS) last_control_ms = now_ms;
    control_step();
  }

  if (link_state != kUnsynced &&
      (uint32_t)(now_ms - last_time_request_ms) >= TIME_SYNC_PERIOD_MS) {
    request_time(now_ms);
  }

  if (link_state == kSynced && (uint32_t)(now_ms - last_publish_ms) >= PUBLISH_PERIOD_MS) {
    last_publish_ms = now_ms;
    publish_speed(now_ms);
  }

  // Idle until the next interrupt: a serial byte, an encoder edge or timer 0's millis tick
  // (1.024 ms), so a pass runs at least that often. Timers, UART and external interrupts run
  // on in idle mode.
  if (Serial.available() == 0) {
    set_sleep_mode(SLEEP_MODE_IDLE);
    sleep_mode();
  }
}

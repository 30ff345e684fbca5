/*
 * config.h - every constant of the navbot motor firmware, in one place.
 *
 * Plain #defines on purpose: this header is included by the AVR sketch, by the
 * host-compiled wire test (g++) and by the simavr harness (C), so the pins,
 * the buffer limits and the encoder resolution exist exactly once. It must not
 * include any Arduino header.
 */
#ifndef NAVBOT_CONFIG_H
#define NAVBOT_CONFIG_H

/* ---- Serial link -------------------------------------------------------- */
#define SERIAL_BAUD 57600UL /* rosserial's default; the host must match */

/* Largest payload the device accepts in one incoming frame. Twist (48 bytes)
 * is the biggest message we subscribe to; 64 leaves headroom without wasting
 * the Mega's 8 KB RAM. tests/data/rosserial_vectors.txt repeats this number
 * in its "# max_payload" line and test_wire asserts that the two agree. */
#define WIRE_MAX_PAYLOAD 64
/* Largest outgoing frame (the TopicInfo announcements are the biggest). */
#define WIRE_TX_BUFFER 128
/* Bytes parsed per loop() pass at most, so a flood of input cannot starve
 * the 10 ms control loop (the core's RX ring holds 64 more). */
#define SERIAL_RX_BYTES_PER_PASS 32

/* ---- Topic ids (rosserial: 0..99 are reserved, device topics from 100) --- */
#define TOPIC_ID_SPEED 100   /* publisher  "speed"   geometry_msgs/Vector3Stamped */
#define TOPIC_ID_CMD_VEL 101 /* subscriber "cmd_vel" geometry_msgs/Twist */
#define SPEED_TOPIC_NAME "speed"
#define SPEED_MSG_TYPE "geometry_msgs/Vector3Stamped"
#define SPEED_MSG_MD5 "7b324c7325e683bf02a9b14b01090ec7"
#define SPEED_FRAME_ID "base_link"
#define CMD_VEL_TOPIC_NAME "cmd_vel"
#define CMD_VEL_MSG_TYPE "geometry_msgs/Twist"
#define CMD_VEL_MSG_MD5 "9f195f881246fdfa2798d1d3eebca84a"
/* Bring-up diagnostic (rosrun navbot selftest): what "speed" cannot show, the
 * raw encoder counts and the duty the PID applies, so a dead encoder (duty
 * high, no counts) and a runaway loop (duty saturating) are seen from the
 * host. data = [left ticks, right ticks, left duty, right duty], duty signed
 * -PWM_MAX..PWM_MAX, positive = forward; published with "speed". */
#define TOPIC_ID_WHEEL_DIAG 102 /* publisher "wheel_diag" std_msgs/Int32MultiArray */
#define WHEEL_DIAG_TOPIC_NAME "wheel_diag"
#define WHEEL_DIAG_MSG_TYPE "std_msgs/Int32MultiArray"
#define WHEEL_DIAG_MSG_MD5 "1d99f79f8b325b44fee908053e9c945b"

/* ---- Timing (all compared wrap-safe: (uint32_t)(now - last) >= period) --- */
#define CONTROL_PERIOD_MS 10UL       /* PID loop, as the paper */
#define PUBLISH_PERIOD_MS 50UL       /* "speed" at 20 Hz */
/* No valid cmd_vel for this long -> stop. navbot sends a fresh command at the follower's
 * rate, and zero every 0.1 s once none is fresh (its own 0.25 s expiry), so a live host
 * never leaves the line quiet this long; a cut one stops the wheels within 0.3 s. */
#define CMD_TIMEOUT_MS 300UL
#define TIME_SYNC_PERIOD_MS 5000UL   /* ask the host for its time this often */
/* No time reply for this long means the host is gone: stop and wait for a new
 * handshake. 2.5 sync periods tolerates one lost reply. */
#define HOST_TIMEOUT_MS 12500UL

/* ---- Pins (Arduino Mega 2560 digital pin numbers) ------------------------ */
/* Cytron drivers take PWM (speed) + DIR. D3 = PE5 = OC3C (timer 3),
 * D9 = PH6 = OC2B (timer 2); both are 490 Hz phase-correct PWM in the core. */
#define PIN_RIGHT_PWM 3
#define PIN_RIGHT_DIR 4
#define PIN_LEFT_PWM 9
#define PIN_LEFT_DIR 10
/* Encoders need external interrupts, which a Mega has only on D2, D3, D18,
 * D19, D20 and D21. The paper's encoder pins 5, 6, 12 and 13 have none (they
 * would need pin-change interrupts), and D3 is the right PWM. D20/D21 are
 * also the I2C pins, so this wiring gives up I2C. */
#define PIN_LEFT_ENC_A 18  /* PD3 INT3 */
#define PIN_LEFT_ENC_B 19  /* PD2 INT2 */
#define PIN_RIGHT_ENC_A 20 /* PD1 INT1 */
#define PIN_RIGHT_ENC_B 21 /* PD0 INT0 */

/* Polarity, the same for both wheels so that "forward" means one thing:
 * DIR at this level drives the wheel forward, and channel A leads channel B
 * when the wheel turns forward. The mirrored (left) motor gets this by
 * swapping its motor leads and its A/B wires at the connectors. */
#define DIR_FORWARD_LEVEL 1

/* Wheel indices shared by motor, encoder and PID code. */
enum { WHEEL_LEFT = 0, WHEEL_RIGHT = 1, WHEEL_COUNT = 2 };

/* ---- Geometry and limits ------------------------------------------------- */
#define TICKS_PER_M 3965.0f   /* counted quadrature edges per metre of travel */
#define WHEEL_OFFSET_M 0.1075f /* wheel to robot centre (half the track) */
#define MAX_WHEEL_SPEED_MPS 0.8f /* below the motors' ~1 m/s so PID has headroom */
#define MAX_LINEAR_MPS 0.6f
#define MAX_ANGULAR_RADPS 2.0f
/* A Twist component beyond this many times its limit (MAX_LINEAR_MPS for the
 * linear ones, MAX_ANGULAR_RADPS for the angular ones) is not an order to go at
 * full speed but evidence of corruption that passed the 8-bit checksum: it is
 * dropped, never refreshes the watchdog, and stops the motors as a NaN does.
 * Within it the limits clamp (the paper's 2 m/s, 4 rad/s still just clamp). */
#define TWIST_CORRUPT_FACTOR 4.0f
#define PWM_MAX 255

/* ---- Wheel speed PID (duty counts out, m/s in) --------------------------- */
/* Feed-forward: duty per m/s of target, the nominal motor (255 duty ~ 1 m/s).
 * It does most of the work; PI removes the per-motor gain error. */
#define PID_KF 255.0f
#define PID_KP 300.0f /* duty per m/s: the rise (10-90 %) in ~0.1 s */
#define PID_KI 1500.0f /* duty per (m/s * s) */
/* The integrator runs only while |error| <= this fraction of |target|. During
 * a step's rise the error is the whole step: integrating it then stored ~30
 * duty that became 15-20 % overshoot once the wheel got there. Feed-forward
 * plus P bring any motor within the self-test's +-35 % rating tolerance to
 * within 30 % of its target, where the integrator takes over. */
#define PID_I_BAND 0.3f
#define PID_KD 0.0f    /* encoder quantisation makes D pure noise at 10 ms */
/* Speed estimate smoothing (first-order, 0..1 weight of the new sample):
 * one tick per 10 ms is 0.025 m/s, so raw samples are coarse. */
#define SPEED_FILTER_ALPHA 0.5f

#endif /* NAVBOT_CONFIG_H */

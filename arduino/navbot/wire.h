/*
 * wire.h - the rosserial (protocol rev 1) device side: frame parser, frame
 * writer and the ROS1 serialisation of the few messages the firmware uses.
 *
 * No Arduino header on purpose: the same wire.cpp is compiled for the AVR and,
 * with g++, into arduino/test/test_wire, which replays
 * tests/data/rosserial_vectors.txt through it.
 *
 * Frame: FF FE lenL lenH lenChk topicL topicH payload... chk
 *   lenChk = 255 - ((lenL + lenH) % 256)
 *   chk    = 255 - ((topicL + topicH + sum(payload)) % 256)
 */
#ifndef NAVBOT_WIRE_H
#define NAVBOT_WIRE_H

#include <stddef.h>
#include <stdint.h>

#include "config.h"

namespace wire {

// Reserved rosserial topic ids (device topics start at 100, see config.h).
enum : uint16_t {
  kTopicPublisher = 0,   // host -> device: empty = "announce your topics"
  kTopicSubscriber = 1,
  kTopicParameterRequest = 6,
  kTopicLog = 7,
  kTopicTime = 10,       // both ways: std_msgs/Time
  kTopicTxStop = 11,     // host -> device: host is shutting down
};

enum : uint16_t {
  kHeaderSize = 7,  // FF FE lenL lenH lenChk topicL topicH
  kOverhead = 8,    // header + trailing checksum
  kMaxFrame = kOverhead + WIRE_MAX_PAYLOAD,
};

uint8_t length_checksum(uint16_t len);
uint8_t checksum(uint16_t topic, const uint8_t* payload, uint16_t len);

// Called once per frame that passes framing checks. payload points into the
// parser's buffer and is valid only during the call; the handler must not
// feed the same parser.
typedef void (*FrameHandler)(void* ctx, uint16_t topic, const uint8_t* payload, uint16_t len);

// Byte-at-a-time parser. Framing-level acceptance only: which topics exist
// and what length each expects is the caller's business.
//
// Resync rule (the same rule the vectors file states for every parser): when
// a candidate frame is rejected (bad protocol byte, bad length checksum,
// length over WIRE_MAX_PAYLOAD, bad checksum) scanning resumes at the byte
// after that candidate's FF, so a good frame hidden inside a broken one's
// declared length is still found. The bytes of the candidate are kept in a
// fixed buffer of kMaxFrame bytes for that replay.
class Parser {
 public:
  enum State : uint8_t {
    kWaitSync,       // want FF
    kWaitProtocol,   // want FE (rev 1)
    kWaitLenLow,
    kWaitLenHigh,
    kWaitLenChecksum,
    kWaitTopicLow,
    kWaitTopicHigh,
    kWaitPayload,
    kWaitChecksum,
  };

  Parser(FrameHandler handler, void* ctx);
  void feed(uint8_t byte);
  void reset();  // forget any partial frame
  State state() const { return state_; }
  uint32_t frames() const { return frames_; }      // accepted
  uint32_t rejected() const { return rejected_; }  // candidates dropped

 private:
  enum Step : uint8_t { kMore, kSkip, kReject, kFrame };
  Step step(uint8_t byte);
  void drop(uint16_t count);

  FrameHandler handler_;
  void* ctx_;
  uint8_t buf_[kMaxFrame];
  uint16_t held_;     // bytes in buf_
  uint16_t scanned_;  // bytes of buf_ the state machine has consumed
  State state_;
  uint8_t len_low_;
  uint16_t len_;
  uint16_t topic_;
  uint16_t got_;
  uint8_t sum_;
  uint32_t frames_;
  uint32_t rejected_;
};

// The one frame writer. The payload must already sit at frame + kHeaderSize
// (encoders write there directly, so there is one buffer); this fills in the
// header and checksum. Returns the frame length, or 0 if it does not fit cap.
uint16_t finish_frame(uint8_t* frame, uint16_t cap, uint16_t topic, uint16_t len);

// Convenience for callers with a separate payload (tests, host tools).
uint16_t write_frame(uint8_t* out, uint16_t cap, uint16_t topic, const uint8_t* payload,
                     uint16_t len);

// ---- ROS1 serialisation (little-endian) ----------------------------------
// AVR doubles are 32-bit, so float64 fields are converted bit by bit
// (IEEE-754 binary64 <-> binary32, round to nearest even, overflow -> inf).
float f64_to_f32(const uint8_t* le8);
void f32_to_f64(float value, uint8_t* le8);

// Bounded append-only writer; ok() turns false on overflow and stays false.
class Writer {
 public:
  Writer(uint8_t* out, uint16_t cap) : out_(out), cap_(cap), n_(0), ok_(true) {}
  void u8(uint8_t v);
  void u16(uint16_t v);
  void u32(uint32_t v);
  void i32(int32_t v) { u32(static_cast<uint32_t>(v)); }
  void f64(float v);
  void str(const char* s);  // uint32 length + bytes, no terminator
  uint16_t size() const { return n_; }
  bool ok() const { return ok_; }

 private:
  uint8_t* out_;
  uint16_t cap_;
  uint16_t n_;
  bool ok_;
};

struct Twist {
  float linear[3];   // m/s
  float angular[3];  // rad/s
};
enum TwistStatus : uint8_t { kTwistOk, kTwistBadLength, kTwistNotFinite };
// geometry_msgs/Twist is exactly 6 float64 = 48 bytes.
TwistStatus decode_twist(const uint8_t* payload, uint16_t len, Twist* out);

// std_msgs/Time: uint32 sec, uint32 nsec = 8 bytes. False on any other length.
bool decode_time(const uint8_t* payload, uint16_t len, uint32_t* sec, uint32_t* nsec);

// rosserial_msgs/TopicInfo {uint16 topic_id, string topic_name,
// string message_type, string md5sum, int32 buffer_size}. Returns payload
// length or 0 if it does not fit.
uint16_t encode_topic_info(uint8_t* out, uint16_t cap, uint16_t topic_id, const char* name,
                           const char* type, const char* md5, int32_t buffer_size);

// geometry_msgs/Vector3Stamped {Header{uint32 seq, time stamp, string
// frame_id}, Vector3{float64 x, y, z}}.
uint16_t encode_vector3_stamped(uint8_t* out, uint16_t cap, uint32_t seq, uint32_t sec,
                                uint32_t nsec, const char* frame_id, float x, float y, float z);

// std_msgs/Int32MultiArray with an empty layout {dim: [], data_offset: 0} and
// data = values[0..count).
uint16_t encode_int32_array(uint8_t* out, uint16_t cap, const int32_t* values, uint8_t count);

}  // namespace wire

#endif  // NAVBOT_WIRE_H

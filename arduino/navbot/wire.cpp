// wire.cpp - see wire.h. Compiled for the AVR and, unchanged, for the host test.
#include "wire.h"

#include <string.h>

namespace wire {

uint8_t length_checksum(uint16_t len) {
  return static_cast<uint8_t>(255 - (((len & 0xFF) + (len >> 8)) % 256));
}

uint8_t checksum(uint16_t topic, const uint8_t* payload, uint16_t len) {
  uint8_t sum = static_cast<uint8_t>((topic & 0xFF) + (topic >> 8));
  for (uint16_t i = 0; i < len; ++i) sum = static_cast<uint8_t>(sum + payload[i]);
  return static_cast<uint8_t>(255 - sum);
}

// ---- Parser ---------------------------------------------------------------

Parser::Parser(FrameHandler handler, void* ctx)
    : handler_(handler), ctx_(ctx), frames_(0), rejected_(0) {
  reset();
}

void Parser::reset() {
  held_ = 0;
  scanned_ = 0;
  state_ = kWaitSync;
}

void Parser::drop(uint16_t count) {
  // Candidate frames are at most kMaxFrame bytes, so this memmove is bounded.
  memmove(buf_, buf_ + count, held_ - count);
  held_ = static_cast<uint16_t>(held_ - count);
  scanned_ = 0;
  state_ = kWaitSync;
}

Parser::Step Parser::step(uint8_t b) {
  switch (state_) {
    case kWaitSync:
      if (b != 0xFF) return kSkip;
      state_ = kWaitProtocol;
      return kMore;
    case kWaitProtocol:
      if (b != 0xFE) return kReject;
      state_ = kWaitLenLow;
      return kMore;
    case kWaitLenLow:
      len_low_ = b;
      state_ = kWaitLenHigh;
      return kMore;
    case kWaitLenHigh:
      len_ = static_cast<uint16_t>(len_low_ | (b << 8));
      state_ = kWaitLenChecksum;
      return kMore;
    case kWaitLenChecksum:
      // Checking the size here, before any payload byte, is what keeps the
      // buffer fixed: an oversize frame is never stored.
      if (b != length_checksum(len_) || len_ > WIRE_MAX_PAYLOAD) return kReject;
      state_ = kWaitTopicLow;
      return kMore;
    case kWaitTopicLow:
      topic_ = b;
      sum_ = b;
      state_ = kWaitTopicHigh;
      return kMore;
    case kWaitTopicHigh:
      topic_ = static_cast<uint16_t>(topic_ | (b << 8));
      sum_ = static_cast<uint8_t>(sum_ + b);
      got_ = 0;
      state_ = len_ == 0 ? kWaitChecksum : kWaitPayload;
      return kMore;
    case kWaitPayload:
      sum_ = static_cast<uint8_t>(sum_ + b);
      if (++got_ == len_) state_ = kWaitChecksum;
      return kMore;
    case kWaitChecksum:
      return static_cast<uint8_t>(sum_ + b) == 0xFF ? kFrame : kReject;
  }
  return kReject;
}

void Parser::feed(uint8_t byte) {
  if (held_ >= sizeof(buf_)) reset();  // cannot happen (see drop); never overrun
  buf_[held_++] = byte;
  // Usually one step; after a rejection the held bytes are replayed, and
  // each pass of this loop drops at least one byte, so it terminates.
  while (scanned_ < held_) {
    switch (step(buf_[scanned_++])) {
      case kMore:
        break;
      case kSkip:
        drop(1);
        break;
      case kReject:
        ++rejected_;
        drop(1);  // resume at the byte after this candidate's FF
        break;
      case kFrame: {
        ++frames_;
        const uint16_t frame_len = scanned_;
        handler_(ctx_, topic_, buf_ + kHeaderSize, len_);
        drop(frame_len);
        break;
      }
    }
  }
}

// ---- Writer ---------------------------------------------------------------

uint16_t finish_frame(uint8_t* frame, uint16_t cap, uint16_t topic, uint16_t len) {
  if (cap < kOverhead || len > cap - kOverhead) return 0;
  frame[0] = 0xFF;
  frame[1] = 0xFE;
  frame[2] = static_cast<uint8_t>(len & 0xFF);
  frame[3] = static_cast<uint8_t>(len >> 8);
  frame[4] = length_checksum(len);
  frame[5] = static_cast<uint8_t>(topic & 0xFF);
  frame[6] = static_cast<uint8_t>(topic >> 8);
  frame[kHeaderSize + len] = checksum(topic, frame + kHeaderSize, len);
  return static_cast<uint16_t>(len + kOverhead);
}

uint16_t write_frame(uint8_t* out, uint16_t cap, uint16_t topic, const uint8_t* payload,
                     uint16_t len) {
  if (cap < kOverhead || len > cap - kOverhead) return 0;
  if (len) memmove(out + kHeaderSize, payload, len);  // an empty payload may be null
  return finish_frame(out, cap, topic, len);
}

// ---- Float conversion -----------------------------------------------------

static uint32_t get_u32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) |
         (static_cast<uint32_t>(p[2]) << 16) | (static_cast<uint32_t>(p[3]) << 24);
}

static void put_u32(uint8_t* p, uint32_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
  p[2] = static_cast<uint8_t>(v >> 16);
  p[3] = static_cast<uint8_t>(v >> 24);
}

static float bits_to_float(uint32_t bits) {
  float f;
  memcpy(&f, &bits, sizeof f);
  return f;
}

// Done on two 32-bit halves rather than uint64_t: far less AVR code.
float f64_to_f32(const uint8_t* le8) {
  const uint32_t lo = get_u32(le8);
  const uint32_t hi = get_u32(le8 + 4);
  const uint32_t sign = hi & 0x80000000UL;
  const int32_t exp64 = static_cast<int32_t>((hi >> 20) & 0x7FF);
  const uint32_t mant_hi = hi & 0xFFFFFUL;  // top 20 of 52 mantissa bits
  if (exp64 == 0x7FF) {
    return bits_to_float(sign | ((mant_hi | lo) ? 0x7FC00000UL : 0x7F800000UL));
  }
  if (exp64 == 0) return bits_to_float(sign);  // zero or binary64 subnormal: far below float
  uint32_t mant = (mant_hi << 3) | (lo >> 29);  // 23 bits kept
  const uint32_t rest = lo & 0x1FFFFFFFUL;       // 29 bits dropped
  const uint32_t half = 0x10000000UL;
  int32_t e = exp64 - 1023 + 127;
  if (e >= 255) return bits_to_float(sign | 0x7F800000UL);
  if (e <= 0) {  // result is a float subnormal (or rounds to zero)
    if (e < -23) return bits_to_float(sign);
    const uint32_t sig = (1UL << 23) | mant;
    const uint8_t shift = static_cast<uint8_t>(1 - e);  // 1..24
    const uint32_t dropped = sig & ((1UL << shift) - 1);
    const uint32_t halfway = 1UL << (shift - 1);
    uint32_t m = sig >> shift;
    if (dropped > halfway || (dropped == halfway && (rest != 0 || (m & 1)))) ++m;
    return bits_to_float(sign | m);  // m == 1<<23 is correctly the smallest normal
  }
  if (rest > half || (rest == half && (mant & 1))) {
    if (++mant == (1UL << 23)) {
      mant = 0;
      if (++e >= 255) return bits_to_float(sign | 0x7F800000UL);
    }
  }
  return bits_to_float(sign | (static_cast<uint32_t>(e) << 23) | mant);
}

void f32_to_f64(float value, uint8_t* le8) {
  uint32_t bits;
  memcpy(&bits, &value, sizeof bits);
  const uint32_t sign = bits & 0x80000000UL;
  int32_t e = static_cast<int32_t>((bits >> 23) & 0xFF);
  uint32_t mant = bits & 0x7FFFFFUL;
  uint32_t hi;
  if (e == 0xFF) {
    hi = sign | 0x7FF00000UL | (mant >> 3);
    if (mant && !(hi & 0xFFFFFUL)) hi |= 0x80000UL;  // keep a NaN a NaN
  } else if (e == 0 && mant == 0) {
    hi = sign;
  } else {
    if (e == 0) {  // float subnormal: normalise, binary64 has the range
      e = 1;
      while (!(mant & 0x800000UL)) {
        mant <<= 1;
        --e;
      }
      mant &= 0x7FFFFFUL;
    }
    hi = sign | (static_cast<uint32_t>(e - 127 + 1023) << 20) | (mant >> 3);
  }
  put_u32(le8, mant << 29);
  put_u32(le8 + 4, hi);
}

// ---- Serialisation --------------------------------------------------------

void Writer::u8(uint8_t v) {
  if (!ok_ || n_ >= cap_) {
    ok_ = false;
    return;
  }
  out_[n_++] = v;
}

void Writer::u16(uint16_t v) {
  u8(static_cast<uint8_t>(v));
  u8(static_cast<uint8_t>(v >> 8));
}

void Writer::u32(uint32_t v) {
  u16(static_cast<uint16_t>(v));
  u16(static_cast<uint16_t>(v >> 16));
}

void Writer::f64(float v) {
  uint8_t b[8];
  f32_to_f64(v, b);
  for (uint8_t i = 0; i < 8; ++i) u8(b[i]);
}

void Writer::str(const char* s) {
  const uint32_t len = static_cast<uint32_t>(strlen(s));
  u32(len);
  for (uint32_t i = 0; i < len; ++i) u8(static_cast<uint8_t>(s[i]));
}

static bool is_finite(float f) {
  uint32_t bits;
  memcpy(&bits, &f, sizeof bits);
  return (bits & 0x7F800000UL) != 0x7F800000UL;
}

TwistStatus decode_twist(const uint8_t* payload, uint16_t len, Twist* out) {
  if (len != 48) return kTwistBadLength;
  bool finite = true;
  for (uint8_t i = 0; i < 3; ++i) {
    out->linear[i] = f64_to_f32(payload + 8 * i);
    out->angular[i] = f64_to_f32(payload + 24 + 8 * i);
    finite = finite && is_finite(out->linear[i]) && is_finite(out->angular[i]);
  }
  // A finite binary64 beyond float range also lands here (as inf): still a stop.
  return finite ? kTwistOk : kTwistNotFinite;
}

bool decode_time(const uint8_t* payload, uint16_t len, uint32_t* sec, uint32_t* nsec) {
  if (len != 8) return false;
  *sec = get_u32(payload);
  *nsec = get_u32(payload + 4);
  return true;
}

uint16_t encode_topic_info(uint8_t* out, uint16_t cap, uint16_t topic_id, const char* name,
                           const char* type, const char* md5, int32_t buffer_size) {
  Writer w(out, cap);
  w.u16(topic_id);
  w.str(name);
  w.str(type);
  w.str(md5);
  w.i32(buffer_size);
  return w.ok() ? w.size() : 0;
}

uint16_t encode_vector3_stamped(uint8_t* out, uint16_t cap, uint32_t seq, uint32_t sec,
                                uint32_t nsec, const char* frame_id, float x, float y, float z) {
  Writer w(out, cap);
  w.u32(seq);
  w.u32(sec);
  w.u32(nsec);
  w.str(frame_id);
  w.f64(x);
  w.f64(y);
  w.f64(z);
  return w.ok() ? w.size() : 0;
}

uint16_t encode_int32_array(uint8_t* out, uint16_t cap, const int32_t* values, uint8_t count) {
  Writer w(out, cap);
  w.u32(0);  // layout.dim: no dimensions
  w.u32(0);  // layout.data_offset
  w.u32(count);
  for (uint8_t i = 0; i < count; ++i) w.i32(values[i]);
  return w.ok() ? w.size() : 0;
}

}  // namespace wire

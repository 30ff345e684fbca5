// test_wire.cpp - host test of the firmware's wire.cpp (the same source the AVR runs).
//
//   build/test_wire tests/data/rosserial_vectors.txt
//
// 1. every vector of the shared file: the frames the parser accepts, in order;
// 2. the file's "# max_payload" equals WIRE_MAX_PAYLOAD;
// 3. the frame writer reproduces the good vectors byte for byte;
// 4. Twist/Time decoding and the binary64 <-> binary32 conversion against the
//    host compiler's own casts;
// 5. random streams: the byte-at-a-time parser agrees with a whole-buffer
//    reference implementation of the file's acceptance rule.
// Prints "N passed, M failed"; exits 1 on any failure.
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "config.h"
#include "wire.h"

typedef std::vector<uint8_t> Bytes;

static int passed = 0;
static int failed = 0;

static void check(bool ok, const std::string& what) {
  if (ok) {
    ++passed;
  } else {
    ++failed;
    printf("FAIL %s\n", what.c_str());
  }
}

static std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

struct Vector {
  std::string name;
  std::string expect;
  Bytes bytes;
  int line;
};

static Bytes parse_hex(const std::string& text, bool* ok) {
  Bytes out;
  std::istringstream in(text);
  std::string tok;
  *ok = true;
  while (in >> tok) {
    char* end = nullptr;
    const long v = strtol(tok.c_str(), &end, 16);
    if (tok.size() != 2 || *end != '\0' || v < 0 || v > 255) {
      *ok = false;
      return out;
    }
    out.push_back(static_cast<uint8_t>(v));
  }
  return out;
}

// Collects accepted frames as "topic:len" plus their payloads.
struct Collector {
  std::vector<std::string> frames;
  std::vector<Bytes> payloads;
  std::vector<uint16_t> topics;
};

static void collect(void* ctx, uint16_t topic, const uint8_t* payload, uint16_t len) {
  Collector* c = static_cast<Collector*>(ctx);
  c->frames.push_back(std::to_string(topic) + ":" + std::to_string(len));
  c->payloads.push_back(Bytes(payload, payload + len));
  c->topics.push_back(topic);
}

static std::string join(const std::vector<std::string>& v) {
  if (v.empty()) return "-";
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + v[i];
  return s;
}

static Collector run(const Bytes& bytes) {
  Collector c;
  wire::Parser parser(collect, &c);
  for (uint8_t b : bytes) parser.feed(b);
  return c;
}

// The acceptance rule of the vectors file, written independently of the
// state machine: whole buffer, greedy, resume after a rejected FF.
static std::vector<std::string> reference_decode(const Bytes& d) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i < d.size()) {
    if (d[i] != 0xFF) {
      ++i;
      continue;
    }
    const size_t left = d.size() - i;
    if (left < 2) break;
    if (d[i + 1] != 0xFE) {
      ++i;
      continue;
    }
    if (left < 5) break;
    const unsigned len = d[i + 2] | (d[i + 3] << 8);
    if ((d[i + 2] + d[i + 3] + d[i + 4]) % 256 != 255 || len > WIRE_MAX_PAYLOAD) {
      ++i;
      continue;
    }
    if (left < 8 + len) break;
    unsigned sum = 0;
    for (size_t k = i + 5; k < i + 7 + len; ++k) sum += d[k];
    if ((sum + d[i + 7 + len]) % 256 != 255) {
      ++i;
      continue;
    }
    out.push_back(std::to_string(d[i + 5] | (d[i + 6] << 8)) + ":" + std::to_string(len));
    i += 8 + len;
  }
  return out;
}

static bool load(const char* path, std::vector<Vector>* vectors, long* max_payload) {
  std::ifstream in(path);
  if (!in) return false;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const std::string t = trim(line);
    if (t.empty()) continue;
    if (t[0] == '#') {
      const std::string key = "# max_payload ";
      if (t.compare(0, key.size(), key) == 0) *max_payload = strtol(t.c_str() + key.size(), 0, 10);
      continue;
    }
    const size_t a = t.find(" | ");
    const size_t b = a == std::string::npos ? a : t.find(" | ", a + 3);
    bool ok = b != std::string::npos;
    Vector v;
    v.line = n;
    if (ok) {
      v.name = trim(t.substr(0, a));
      v.expect = trim(t.substr(a + 3, b - a - 3));
      v.bytes = parse_hex(t.substr(b + 3), &ok);
    }
    check(ok, std::string(path) + ":" + std::to_string(n) + ": malformed vector line");
    if (ok) vectors->push_back(v);
  }
  return true;
}

static const Vector* find(const std::vector<Vector>& vs, const char* name) {
  for (const Vector& v : vs)
    if (v.name == name) return &v;
  return nullptr;
}

static uint32_t rng_state = 12345u;
static uint32_t rnd() {  // xorshift32: deterministic, so a failure reproduces
  rng_state ^= rng_state << 13;
  rng_state ^= rng_state >> 17;
  rng_state ^= rng_state << 5;
  return rng_state;
}

static void test_vectors(const std::vector<Vector>& vectors) {
  for (const Vector& v : vectors) {
    const std::string got = join(run(v.bytes).frames);
    check(got == v.expect, v.name + ": expected " + v.expect + ", accepted " + got);
    // The file's rule, as the reference reads it, must agree too (guards the file).
    check(join(reference_decode(v.bytes)) == v.expect, v.name + ": reference decoder disagrees");
  }
}

static void test_writer(const std::vector<Vector>& vectors) {
  // Every vector that is exactly one good frame must be reproduced by the writer.
  int reproduced = 0;
  for (const Vector& v : vectors) {
    Collector c = run(v.bytes);
    if (c.frames.size() != 1 || v.expect.find(',') != std::string::npos) continue;
    if (v.bytes.size() != c.payloads[0].size() + wire::kOverhead) continue;
    uint8_t out[wire::kOverhead + 256];
    const uint16_t n = wire::write_frame(out, sizeof out, c.topics[0], c.payloads[0].data(),
                                         static_cast<uint16_t>(c.payloads[0].size()));
    check(n == v.bytes.size() && memcmp(out, v.bytes.data(), n) == 0,
          v.name + ": write_frame does not reproduce the vector");
    ++reproduced;
  }
  check(reproduced >= 5, "writer: too few single-frame vectors to compare");
  uint8_t small[10];
  uint8_t payload[3] = {1, 2, 3};
  check(wire::write_frame(small, sizeof small, 101, payload, 3) == 0, "writer: overflow refused");
  check(wire::write_frame(small, sizeof small, 101, payload, 2) == 10, "writer: exact fit");
}

static void test_messages(const std::vector<Vector>& vectors) {
  const Vector* v = find(vectors, "cmd_vel_twist");
  check(v != nullptr, "vector cmd_vel_twist present");
  if (v) {
    wire::Twist tw;
    const Bytes p = run(v->bytes).payloads.at(0);
    check(wire::decode_twist(p.data(), static_cast<uint16_t>(p.size()), &tw) == wire::kTwistOk &&
              tw.linear[0] == 0.3f && tw.angular[2] == 0.5f && tw.linear[1] == 0.0f,
          "cmd_vel_twist decodes to linear.x 0.3, angular.z 0.5");
  }
  const char* not_finite[] = {"twist_nan", "twist_inf"};
  for (const char* name : not_finite) {
    v = find(vectors, name);
    check(v != nullptr, std::string("vector ") + name + " present");
    if (!v) continue;
    wire::Twist tw;
    const Bytes p = run(v->bytes).payloads.at(0);
    check(wire::decode_twist(p.data(), static_cast<uint16_t>(p.size()), &tw) ==
              wire::kTwistNotFinite,
          std::string(name) + " is rejected as not finite");
  }
  const char* bad_len[] = {"twist_wrong_length_40", "at_max_payload_64"};
  for (const char* name : bad_len) {
    v = find(vectors, name);
    check(v != nullptr, std::string("vector ") + name + " present");
    if (!v) continue;
    wire::Twist tw;
    const Bytes p = run(v->bytes).payloads.at(0);
    check(wire::decode_twist(p.data(), static_cast<uint16_t>(p.size()), &tw) ==
              wire::kTwistBadLength,
          std::string(name) + " is rejected as a wrong length");
  }
  v = find(vectors, "time_reply");
  check(v != nullptr, "vector time_reply present");
  if (v) {
    uint32_t sec = 0, nsec = 0;
    const Bytes p = run(v->bytes).payloads.at(0);
    check(wire::decode_time(p.data(), static_cast<uint16_t>(p.size()), &sec, &nsec) &&
              sec == 1700000000u && nsec == 250000000u,
          "time_reply decodes to 1700000000.25");
  }
  // Outgoing messages: sizes the host will check against the md5'd types.
  uint8_t buf[WIRE_TX_BUFFER];
  const uint16_t info = wire::encode_topic_info(buf, sizeof buf, TOPIC_ID_CMD_VEL, CMD_VEL_TOPIC_NAME,
                                                CMD_VEL_MSG_TYPE, CMD_VEL_MSG_MD5, WIRE_MAX_PAYLOAD);
  check(info == 2 + 4 + 7 + 4 + 19 + 4 + 32 + 4, "TopicInfo(cmd_vel) length");
  const uint16_t spd = wire::encode_vector3_stamped(buf, sizeof buf, 7, 1, 2, SPEED_FRAME_ID, 0.25f,
                                                    -0.5f, 0.01f);
  double x, y;
  memcpy(&x, buf + 16 + strlen(SPEED_FRAME_ID), 8);  // host is little-endian like the wire
  memcpy(&y, buf + 24 + strlen(SPEED_FRAME_ID), 8);
  check(spd == 12 + 4 + strlen(SPEED_FRAME_ID) + 24 && x == 0.25 && y == -0.5,
        "Vector3Stamped layout");
  check(wire::encode_topic_info(buf, 20, 1, "a", "b", "c", 1) == 0, "TopicInfo overflow refused");
  // Both TopicInfo frames must fit the device's transmit buffer.
  const uint16_t pub = wire::encode_topic_info(buf, sizeof buf - wire::kOverhead, TOPIC_ID_SPEED,
                                               SPEED_TOPIC_NAME, SPEED_MSG_TYPE, SPEED_MSG_MD5, 1);
  check(pub > 0 && info > 0, "TopicInfo frames fit WIRE_TX_BUFFER");
}

static bool same_float(float a, float b) {
  if (isnan(a) || isnan(b)) return isnan(a) && isnan(b);
  uint32_t x, y;
  memcpy(&x, &a, 4);
  memcpy(&y, &b, 4);
  return x == y;  // also tells -0 from +0
}

static void test_float_conversion() {
  int bad = 0;
  // Random binary64 bit patterns spread over all exponents, plus edge cases.
  std::vector<double> values = {0.0, -0.0, 1.0, -1.0, 0.1, 1e-40, -1e-45, 1.4e-45, 7e-46,
                                3.4028235e38, 3.4028236e38, 1e39, -1e300, 1e-300,
                                INFINITY, -INFINITY, NAN, 0.3, 0.5, 1.0000000596046448};
  for (int i = 0; i < 200000; ++i) {
    const uint64_t bits = (static_cast<uint64_t>(rnd()) << 32) | rnd();
    double d;
    memcpy(&d, &bits, 8);
    values.push_back(d);
    // Doubles near float range and halfway cases: exponent in [-160, 130].
    const double scaled = ldexp(1.0 + (rnd() & 0xFFFFFF) / 16777216.0, static_cast<int>(rnd() % 291) - 160);
    values.push_back((rnd() & 1) ? scaled : -scaled);
  }
  for (double d : values) {
    uint8_t le[8];
    memcpy(le, &d, 8);
    if (!same_float(wire::f64_to_f32(le), static_cast<float>(d))) {
      if (++bad <= 5) printf("  f64_to_f32(%.17g) = %.9g, want %.9g\n", d, wire::f64_to_f32(le),
                             static_cast<float>(d));
    }
  }
  check(bad == 0, "f64_to_f32 matches the host cast (" + std::to_string(bad) + " differ)");
  bad = 0;
  for (int i = 0; i < 200000; ++i) {
    const uint32_t bits = rnd();
    float f;
    memcpy(&f, &bits, 4);
    uint8_t le[8];
    wire::f32_to_f64(f, le);
    double got;
    memcpy(&got, le, 8);
    const double want = static_cast<double>(f);
    const bool ok = isnan(want) ? isnan(got) : memcmp(&got, &want, 8) == 0;
    if (!ok && ++bad <= 5) printf("  f32_to_f64(%.9g) = %.17g\n", f, got);
  }
  check(bad == 0, "f32_to_f64 matches the host cast (" + std::to_string(bad) + " differ)");
}

static void test_random_streams(const std::vector<Vector>& vectors) {
  // Streams made of good frames, pieces of frames and noise rich in FF/FE.
  std::vector<Bytes> pieces;
  for (const Vector& v : vectors) pieces.push_back(v.bytes);
  int bad = 0;
  for (int round = 0; round < 3000; ++round) {
    Bytes s;
    const int parts = 1 + rnd() % 8;
    for (int p = 0; p < parts; ++p) {
      const Bytes& src = pieces[rnd() % pieces.size()];
      switch (rnd() % 4) {
        case 0:
          s.insert(s.end(), src.begin(), src.end());
          break;
        case 1: {  // a prefix: a truncated frame
          const size_t n = rnd() % (src.size() + 1);
          s.insert(s.end(), src.begin(), src.begin() + n);
          break;
        }
        case 2: {  // a frame with one byte changed
          Bytes c = src;
          c[rnd() % c.size()] = static_cast<uint8_t>(rnd());
          s.insert(s.end(), c.begin(), c.end());
          break;
        }
        default: {
          const int n = rnd() % 20;
          static const uint8_t likely[] = {0xFF, 0xFE, 0x00, 0x30, 0xCF, 0x65};
          for (int k = 0; k < n; ++k)
            s.push_back((rnd() & 1) ? likely[rnd() % sizeof likely] : static_cast<uint8_t>(rnd()));
        }
      }
    }
    const std::string got = join(run(s).frames);
    const std::string want = join(reference_decode(s));
    if (got != want && ++bad <= 3) printf("  stream %d: parser %s, reference %s\n", round,
                                          got.c_str(), want.c_str());
  }
  check(bad == 0, "random streams: parser agrees with the reference (" + std::to_string(bad) +
                      " of 3000 differ)");

  // After any garbage, a good frame followed by enough filler to settle any
  // pending candidate is always found: the parser cannot get stuck.
  const Vector* hs = find(vectors, "handshake_request");
  bad = 0;
  for (int round = 0; hs && round < 2000; ++round) {
    Bytes s;
    const int n = rnd() % 200;
    for (int k = 0; k < n; ++k) s.push_back((rnd() & 1) ? 0xFF : static_cast<uint8_t>(rnd()));
    const size_t good_at = s.size();
    s.insert(s.end(), hs->bytes.begin(), hs->bytes.end());
    s.insert(s.end(), wire::kMaxFrame, 0x00);
    Collector c = run(s);
    bool found = false;
    for (size_t i = 0; i < c.frames.size(); ++i) found = found || c.frames[i] == "0:0";
    if (!found && ++bad <= 3) printf("  garbage round %d (%zu bytes): handshake lost\n", round,
                                     good_at);
  }
  check(bad == 0, "resync after random garbage (" + std::to_string(bad) + " lost)");
}

int main(int argc, char** argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: %s tests/data/rosserial_vectors.txt\n", argv[0]);
    return 2;
  }
  std::vector<Vector> vectors;
  long max_payload = -1;
  if (!load(argv[1], &vectors, &max_payload)) {
    fprintf(stderr, "cannot read %s\n", argv[1]);
    return 2;
  }
  check(max_payload == WIRE_MAX_PAYLOAD,
        "vectors '# max_payload " + std::to_string(max_payload) + "' != WIRE_MAX_PAYLOAD " +
            std::to_string(WIRE_MAX_PAYLOAD) + " in config.h");
  check(vectors.size() >= 12, "vectors file has the expected cases");
  test_vectors(vectors);
  test_writer(vectors);
  test_messages(vectors);
  test_float_conversion();
  test_random_streams(vectors);
  printf("%d passed, %d failed\n", passed, failed);
  return failed ? 1 : 0;
}

"""navbot.protocol: rosserial rev-1 framing, the shared vectors file, constants vs firmware."""

from __future__ import annotations

import math
import re
import struct
from pathlib import Path

import pytest
import yaml
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from navbot import protocol
from navbot.protocol import (
    FRAME_OVERHEAD,
    Frame,
    FrameParser,
    ParserState,
    RosserialError,
    TopicInfo,
    encode_frame,
    parse_all,
)
from robot_common import limits

ROOT = Path(__file__).resolve().parents[2]
VECTORS = ROOT / "tests" / "data" / "rosserial_vectors.txt"
CONFIG_H = ROOT / "arduino" / "navbot" / "config.h"
WIRE_H = ROOT / "arduino" / "navbot" / "wire.h"
NAVBOT_YAML = ROOT / "catkin_ws" / "src" / "navbot" / "config" / "navbot.yaml"


# --- an independent reference: brute force, straight from the frame definition ---


def _verified_frame_at(data: bytes, pos: int, max_payload: int) -> Frame | None:
    """The frame starting exactly at ``pos`` if the bytes there verify completely."""
    header = data[pos : pos + 7]
    if len(header) < 7 or header[0] != 0xFF or header[1] != 0xFE:
        return None
    length = header[2] | header[3] << 8
    if header[4] != 255 - ((header[2] + header[3]) % 256) or length > max_payload:
        return None
    end = pos + 7 + length
    if end >= len(data):
        return None
    body = data[pos + 5 : end]
    if data[end] != 255 - (sum(body) % 256):
        return None
    return Frame(header[5] | header[6] << 8, bytes(data[pos + 7 : end]))


def reference_parse(data: bytes, max_payload: int) -> list[tuple[int, int, Frame]]:
    """Leftmost-greedy parse: (start, end, frame) for every frame, scanning left to right."""
    out = []
    pos = 0
    while pos < len(data):
        frame = _verified_frame_at(data, pos, max_payload)
        if frame is None:
            pos += 1
        else:
            end = pos + FRAME_OVERHEAD + len(frame.payload)
            out.append((pos, end, frame))
            pos = end
    return out


# --- encoding ---


def test_handshake_and_tx_stop_frames_match_the_documented_bytes() -> None:
    # These two literals are the published rosserial bytes (PLATFORM.md), an independent
    # check of encode_frame; the library itself builds them with encode_frame.
    assert protocol.REQUEST_TOPICS_FRAME == bytes.fromhex("fffe0000ff0000ff")
    assert protocol.TX_STOP_FRAME == bytes.fromhex("fffe0000ff0b00f4")


def test_encode_frame_layout_and_checksums() -> None:
    payload = bytes(range(200, 250))
    frame = encode_frame(0x1234, payload)
    assert frame[:2] == b"\xff\xfe"
    assert struct.unpack("<H", frame[2:4])[0] == len(payload)
    assert (frame[2] + frame[3] + frame[4]) % 256 == 255
    assert struct.unpack("<H", frame[5:7])[0] == 0x1234
    assert frame[7:-1] == payload
    assert (sum(frame[5:]) % 256) == 255
    assert len(frame) == FRAME_OVERHEAD + len(payload)


@pytest.mark.parametrize("topic_id", [-1, 0x10000])
def test_encode_frame_refuses_bad_topic_ids(topic_id: int) -> None:
    with pytest.raises(RosserialError):
        encode_frame(topic_id, b"")


def test_encode_frame_refuses_payload_over_16_bits() -> None:
    with pytest.raises(RosserialError):
        encode_frame(100, bytes(0x10000))


@given(
    topic_id=st.integers(0, 0xFFFF),
    payload=st.binary(max_size=protocol.MAX_PAYLOAD_BYTES),
)
def test_round_trip_single_frame(topic_id: int, payload: bytes) -> None:
    parser = FrameParser()
    assert parser.feed(encode_frame(topic_id, payload)) == [Frame(topic_id, payload)]
    assert parser.state is ParserState.SYNC and not parser.busy
    assert parser.errors.total() == 0


@given(
    frames=st.lists(st.tuples(st.integers(0, 0xFFFF), st.binary(max_size=80)), max_size=8),
    cuts=st.lists(st.integers(0, 2000), max_size=10),
)
def test_round_trip_many_frames_in_any_chunking(frames: list, cuts: list) -> None:
    stream = b"".join(encode_frame(t, p) for t, p in frames)
    bounds = sorted({0, len(stream), *(c % (len(stream) + 1) for c in cuts)})
    parser = FrameParser()
    got = []
    for lo, hi in zip(bounds, bounds[1:], strict=False):
        got += parser.feed(stream[lo:hi])
    assert got == [Frame(t, p) for t, p in frames]


def test_oversize_length_is_rejected_and_counted() -> None:
    parser = FrameParser(max_payload=16)
    assert parser.feed(encode_frame(100, bytes(17))) == []
    assert parser.errors.oversize == 1
    assert parser.feed(encode_frame(100, bytes(16))) == [Frame(100, bytes(16))]


def test_error_kinds_are_counted() -> None:
    good = encode_frame(100, b"\x01\x02\x03")
    bad_len = bytearray(good)
    bad_len[4] ^= 0x01
    bad_sum = bytearray(good)
    bad_sum[-1] ^= 0x01
    parser = FrameParser()
    assert parser.feed(bytes(bad_len) + bytes(bad_sum) + good) == [Frame(100, b"\x01\x02\x03")]
    assert parser.errors.bad_length_checksum == 1
    assert parser.errors.bad_checksum == 1
    assert parser.feed(b"\xff\x00") == [] and parser.errors.bad_version == 1


def test_good_frame_inside_a_truncated_one_is_found_after_abandon() -> None:
    good = encode_frame(101, b"hello")
    # A header that verifies and claims 40 bytes, then the stream goes quiet mid-frame.
    truncated = encode_frame(100, bytes(40))[:12]
    parser = FrameParser()
    assert parser.feed(truncated + good) == []  # still inside the 40-byte candidate
    assert parser.busy
    assert parser.abandon() == [Frame(101, b"hello")]
    assert parser.errors.truncated == 1
    assert not parser.busy


# --- the shared byte-exact vectors (also replayed by the firmware's C++ parser) ---


def load_vectors() -> tuple[int, list[tuple[str, list[str], bytes]]]:
    assert VECTORS.exists(), f"{VECTORS} is missing (it is written with the firmware)"
    max_payload = None
    cases = []
    for raw in VECTORS.read_text().splitlines():
        line = raw.strip()
        match = re.match(r"#\s*max_payload\s+(\d+)", line)
        if match:
            max_payload = int(match.group(1))
            continue
        if not line or line.startswith("#"):
            continue
        name, expect, hex_bytes = (part.strip() for part in line.split("|"))
        wanted = [] if expect == "-" else [item.strip() for item in expect.split(",")]
        cases.append((name, wanted, bytes.fromhex(hex_bytes)))
    assert max_payload is not None, "vectors file lacks its '# max_payload N' header"
    return max_payload, cases


def test_vectors_file_is_substantial() -> None:
    _, cases = load_vectors()
    assert len(cases) >= 10
    assert any(expect for _, expect, _ in cases) and any(not e for _, e, _ in cases)


def test_every_vector_gives_the_expected_frames() -> None:
    max_payload, cases = load_vectors()
    failures = []
    for name, wanted, data in cases:
        # Byte at a time, exactly as a device parser sees it; no abandon at the end, since
        # the file states what a parser accepts from the bytes alone.
        parser = FrameParser(max_payload=max_payload)
        got = []
        for byte in data:
            got += parser.feed(bytes((byte,)))
        got_items = [f"{f.topic_id}:{len(f.payload)}" for f in got]
        if got_items != wanted:
            failures.append(f"{name}: expected {wanted}, parsed {got_items}")
        # Same verdict when fed in one chunk, and the frames verify against the reference.
        assert [f.topic_id for f in FrameParser(max_payload=max_payload).feed(data)] == [
            f.topic_id for f in got
        ], name
        assert got == [f for _, _, f in reference_parse(data, max_payload)][: len(got)], name
    assert not failures, "\n".join(failures)


# --- no constant retyped silently across languages ---


def _c_defines(path: Path) -> dict[str, str]:
    assert path.exists(), f"{path} is missing"
    defines = {}
    for match in re.finditer(r"^\s*#define\s+(\w+)\s+(\S+)", path.read_text(), re.MULTILINE):
        defines[match.group(1)] = match.group(2)
    return defines


def _c_number(text: str) -> float:
    return float(re.sub(r"(?i)(?<=\d)(ul|u|l|f)+$", "", text.strip('"')))


def _wire_enum(name: str) -> int:
    text = WIRE_H.read_text()
    match = re.search(rf"\b{name}\s*=\s*(\d+)", text)
    assert match, f"{name} not found in {WIRE_H}"
    return int(match.group(1))


def test_reserved_ids_and_frame_sizes_match_wire_h() -> None:
    assert _wire_enum("kTopicPublisher") == protocol.TOPIC_PUBLISHER
    assert _wire_enum("kTopicSubscriber") == protocol.TOPIC_SUBSCRIBER
    assert _wire_enum("kTopicParameterRequest") == protocol.TOPIC_PARAMETER_REQUEST
    assert _wire_enum("kTopicLog") == protocol.TOPIC_LOG
    assert _wire_enum("kTopicTime") == protocol.TOPIC_TIME
    assert _wire_enum("kTopicTxStop") == protocol.TOPIC_TX_STOP
    assert _wire_enum("kHeaderSize") == protocol.HEADER_SIZE
    assert _wire_enum("kOverhead") == protocol.FRAME_OVERHEAD


def test_payload_limits_agree_with_config_h_and_vectors() -> None:
    defines = _c_defines(CONFIG_H)
    device_max_payload = int(_c_number(defines["WIRE_MAX_PAYLOAD"]))
    vectors_max_payload, _ = load_vectors()
    # The vectors describe the device's parser: same limit as the firmware buffer.
    assert vectors_max_payload == device_max_payload
    # The host must accept every frame the device can send (its TX buffer)...
    device_tx_payload = int(_c_number(defines["WIRE_TX_BUFFER"])) - protocol.FRAME_OVERHEAD
    assert device_tx_payload <= protocol.MAX_PAYLOAD_BYTES
    # ...and the device must accept a Twist (6 float64), the largest thing the host sends.
    assert 6 * 8 <= device_max_payload


def test_device_topics_and_md5s_match_config_h() -> None:
    from geometry_msgs.msg import Twist, Vector3Stamped

    defines = _c_defines(CONFIG_H)
    for key in ("TOPIC_ID_SPEED", "TOPIC_ID_CMD_VEL"):
        assert int(_c_number(defines[key])) >= protocol.FIRST_DEVICE_TOPIC
    assert defines["SPEED_MSG_MD5"].strip('"') == Vector3Stamped._md5sum
    assert defines["CMD_VEL_MSG_MD5"].strip('"') == Twist._md5sum
    assert defines["SPEED_MSG_TYPE"].strip('"') == Vector3Stamped._type
    assert defines["CMD_VEL_MSG_TYPE"].strip('"') == Twist._type


def test_wheel_diag_topic_matches_config_h() -> None:
    from navbot.bringup import selftest
    from std_msgs.msg import Int32MultiArray

    defines = _c_defines(CONFIG_H)
    assert int(_c_number(defines["TOPIC_ID_WHEEL_DIAG"])) >= protocol.FIRST_DEVICE_TOPIC
    assert defines["WHEEL_DIAG_MSG_MD5"].strip('"') == Int32MultiArray._md5sum
    assert defines["WHEEL_DIAG_MSG_TYPE"].strip('"') == Int32MultiArray._type
    assert defines["WHEEL_DIAG_TOPIC_NAME"].strip('"') == selftest.DIAG_TOPIC


def test_node_defaults_match_config_h() -> None:
    defines = _c_defines(CONFIG_H)
    params = yaml.safe_load(NAVBOT_YAML.read_text())
    wheel_offset_m = _c_number(defines["WHEEL_OFFSET_M"])
    assert math.isclose(params["track_width_m"], 2 * wheel_offset_m, rel_tol=1e-6)
    assert math.isclose(params["max_linear_mps"], _c_number(defines["MAX_LINEAR_MPS"]))
    assert math.isclose(params["max_angular_rps"], _c_number(defines["MAX_ANGULAR_RADPS"]))
    assert params["baud"] == int(_c_number(defines["SERIAL_BAUD"]))
    assert math.isclose(params["max_wheel_speed_mps"], _c_number(defines["MAX_WHEEL_SPEED_MPS"]))
    # The follower's bound on the robot's speed is the same wheels' (robot_common's).
    assert math.isclose(limits.MAX_WHEEL_SPEED_MPS, _c_number(defines["MAX_WHEEL_SPEED_MPS"]))
    # The host's command timeout stops the wheels before the firmware's watchdog would.
    assert params["cmd_timeout_s"] * 1000 < _c_number(defines["CMD_TIMEOUT_MS"])
    # A quiet device only time-syncs; the host must wait longer than that before re-syncing.
    assert params["sync_timeout_s"] * 1000 > _c_number(defines["TIME_SYNC_PERIOD_MS"])


# --- fuzzing: never raise, never a false frame, always find the good one ---

frame_st = st.builds(
    encode_frame, st.integers(0, 0xFFFF), st.binary(max_size=protocol.MAX_PAYLOAD_BYTES // 8)
)
# Noise rich in the bytes that matter to a parser (sync and version bytes).
noise_st = st.lists(st.one_of(st.integers(0, 255), st.sampled_from([0xFF, 0xFE])), max_size=80)


@settings(max_examples=300)
@given(data=st.binary(max_size=600), max_payload=st.sampled_from([0, 8, 64, 512]))
def test_random_bytes_never_raise_and_only_yield_verified_frames(
    data: bytes, max_payload: int
) -> None:
    parser = FrameParser(max_payload=max_payload)
    frames = parser.feed(data) + parser.abandon()
    for frame in frames:
        assert len(frame.payload) <= max_payload
        # encode_frame computes correct checksums: finding its output in the input proves the
        # input's checksum bytes verified.
        assert encode_frame(frame.topic_id, frame.payload) in data
    assert frames == [f for _, _, f in reference_parse(data, max_payload)]
    assert not parser.busy


@settings(max_examples=300)
@given(
    parts=st.lists(st.one_of(frame_st, noise_st.map(bytes)), max_size=8),
    flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(1, 255)), max_size=4),
    cuts=st.lists(st.integers(0, 10_000), max_size=6),
)
def test_corrupted_and_truncated_streams_match_the_reference(
    parts: list, flips: list, cuts: list
) -> None:
    stream = bytearray(b"".join(parts))
    for pos, mask in flips:
        if stream:
            stream[pos % len(stream)] ^= mask
    # Truncation: drop spans of bytes at random cut points.
    for cut in cuts:
        if stream:
            del stream[cut % len(stream) : cut % len(stream) + 1 + cut % 7]
    data = bytes(stream)
    parser = FrameParser(max_payload=protocol.MAX_PAYLOAD_BYTES)
    frames = []
    for i in range(0, len(data), 13):  # in chunks, to cross frame boundaries
        frames += parser.feed(data[i : i + 13])
    frames += parser.abandon()
    assert frames == [f for _, _, f in reference_parse(data, protocol.MAX_PAYLOAD_BYTES)]


@settings(max_examples=300)
@given(before=noise_st.map(bytes), good=frame_st, after=noise_st.map(bytes))
def test_good_frame_embedded_in_garbage_is_found(before: bytes, good: bytes, after: bytes) -> None:
    data = before + good + after
    start = len(before)
    # Only a frame that verifies by chance and straddles the good one's start could hide it.
    assume(not any(s < start < e for s, e, _ in reference_parse(data, protocol.MAX_PAYLOAD_BYTES)))
    frames = parse_all(data)
    topic_id = struct.unpack("<H", good[5:7])[0]
    assert Frame(topic_id, good[7:-1]) in frames


# --- built-in message layouts ---


def test_topic_info_round_trip_and_layout() -> None:
    info = TopicInfo(100, "speed", "geometry_msgs/Vector3Stamped", "7b32" * 8, 512)
    payload = protocol.encode_topic_info(info)
    assert payload[:2] == b"\x64\x00"
    assert payload[2:6] == struct.pack("<I", 5) and payload[6:11] == b"speed"
    assert payload[-4:] == struct.pack("<i", 512)
    assert protocol.decode_topic_info(payload) == info


@given(st.binary(max_size=120))
def test_topic_info_decoder_raises_only_the_library_error(data: bytes) -> None:
    try:
        protocol.decode_topic_info(data)
    except RosserialError:
        pass


def test_topic_info_truncated_raises() -> None:
    payload = protocol.encode_topic_info(TopicInfo(101, "cmd_vel", "a/B", "0" * 32, 64))
    for cut in range(len(payload)):
        with pytest.raises(RosserialError):
            protocol.decode_topic_info(payload[:cut])


def test_time_round_trip_matches_genpy() -> None:
    import genpy
    from std_msgs.msg import Time as TimeMsg

    payload = protocol.encode_time(1_700_000_000, 123_456_789)
    msg = TimeMsg()
    msg.deserialize(payload)
    assert msg.data == genpy.Time(1_700_000_000, 123_456_789)
    assert protocol.decode_time(payload) == (1_700_000_000, 123_456_789)
    with pytest.raises(RosserialError):
        protocol.decode_time(payload[:7])
    with pytest.raises(RosserialError):
        protocol.encode_time(1, protocol.NSEC_PER_SEC)


def test_time_from_seconds_never_spills_nanoseconds() -> None:
    assert protocol.time_from_seconds(1.9999999999) == (2, 0)
    assert protocol.time_from_seconds(12.5) == (12, 500_000_000)


def test_log_and_param_payloads() -> None:
    log = struct.pack("<BI", protocol.LOG_WARN, 3) + b"low"
    assert protocol.decode_log(log) == (protocol.LOG_WARN, "low")
    request = struct.pack("<I", 4) + b"gain"
    assert protocol.decode_param_request(request) == "gain"
    response = protocol.encode_param_response((1, -2), (0.5,), ("a",))
    assert response == (
        struct.pack("<Iii", 2, 1, -2) + struct.pack("<If", 1, 0.5) + struct.pack("<II", 1, 1) + b"a"
    )

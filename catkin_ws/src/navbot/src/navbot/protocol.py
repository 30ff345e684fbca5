"""rosserial wire protocol, revision 1 (hydro to noetic): framing and the few built-in messages.

This module is the only place in Python where the frame layout is written down::

    FF FE lenL lenH lenChk topicL topicH data[len] chk

    lenChk = 255 - ((lenL + lenH) % 256)
    chk    = 255 - ((topicL + topicH + sum(data)) % 256)

Everything else (the handshake request, the tx-stop frame, the host's writer and reader, the
tests) is built from :func:`encode_frame` and :class:`FrameParser`. It imports neither rospy
nor genpy, so it runs and is tested without ROS.
"""

from __future__ import annotations

import enum
import math
import struct
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

# --- wire-level constants (mirrored by arduino/navbot/wire.h; a unit test checks they agree) ---

SYNC_FLAG = 0xFF
"""First byte of every frame."""

PROTOCOL_VERSION = 0xFE
"""Second byte: rosserial protocol revision 1 (0xFF was the groovy-era revision 0)."""

HEADER_SIZE = 7
"""Bytes before the payload: sync, version, lenL, lenH, lenChk, topicL, topicH."""

FRAME_OVERHEAD = HEADER_SIZE + 1
"""Header plus the trailing checksum byte: an empty frame is this long."""

MAX_PAYLOAD_BYTES = 512
"""Largest payload (bytes) the host accepts in one frame; the Mega firmware's buffer size."""

UINT16_MAX = 0xFFFF

# Reserved topic ids (rosserial_msgs/TopicInfo constants).
TOPIC_PUBLISHER = 0
"""Device -> host: TopicInfo of a device publisher. Host -> device, empty: request topics."""
TOPIC_SUBSCRIBER = 1
"""Device -> host: TopicInfo of a device subscriber."""
TOPIC_SERVICE_SERVER = 2
TOPIC_SERVICE_CLIENT = 4
TOPIC_PARAMETER_REQUEST = 6
"""Device -> host: rosserial_msgs/RequestParam request; host answers on the same id."""
TOPIC_LOG = 7
"""Device -> host: rosserial_msgs/Log (uint8 level, string msg)."""
TOPIC_TIME = 10
"""Device -> host: time request; host -> device: std_msgs/Time."""
TOPIC_TX_STOP = 11
"""Host -> device: the host is going away; stop transmitting."""
FIRST_DEVICE_TOPIC = 100
"""Device endpoints are numbered from here."""

# rosserial_msgs/Log levels.
LOG_ROSDEBUG, LOG_INFO, LOG_WARN, LOG_ERROR, LOG_FATAL = range(5)


class RosserialError(Exception):
    """The one exception type of the navbot rosserial library (bad data, lost link)."""


def checksum(data: bytes) -> int:
    """rosserial checksum of ``data``: 255 - (sum of the bytes mod 256), in 0..255."""
    return 255 - (sum(data) % 256)


def encode_frame(topic_id: int, payload: bytes = b"") -> bytes:
    """One complete frame carrying ``payload`` (serialized message bytes) on ``topic_id``.

    Raises RosserialError if the topic id is not a uint16 or the payload does not fit the
    16-bit length field.
    """
    if not 0 <= topic_id <= UINT16_MAX:
        raise RosserialError(f"topic id {topic_id} is not a uint16")
    if len(payload) > UINT16_MAX:
        raise RosserialError(f"payload of {len(payload)} bytes does not fit a rosserial frame")
    length = struct.pack("<H", len(payload))
    topic = struct.pack("<H", topic_id)
    return (
        bytes((SYNC_FLAG, PROTOCOL_VERSION))
        + length
        + bytes((checksum(length),))
        + topic
        + payload
        + bytes((checksum(topic + payload),))
    )


REQUEST_TOPICS_FRAME = encode_frame(TOPIC_PUBLISHER)
"""Host -> device handshake: an empty frame on topic 0 asks the device for its TopicInfos."""

TX_STOP_FRAME = encode_frame(TOPIC_TX_STOP)
"""Host -> device on shutdown."""


class Frame(NamedTuple):
    """A verified frame: its topic id and its payload bytes."""

    topic_id: int
    payload: bytes


class ParserState(enum.Enum):
    """Where the parser is inside a frame; each state names the byte it expects next."""

    SYNC = "sync"
    VERSION = "version"
    LENGTH_LOW = "length_low"
    LENGTH_HIGH = "length_high"
    LENGTH_CHECKSUM = "length_checksum"
    TOPIC_LOW = "topic_low"
    TOPIC_HIGH = "topic_high"
    PAYLOAD = "payload"
    CHECKSUM = "checksum"


@dataclass
class ParserErrors:
    """Counts of rejected candidate frames, by kind. Counters only grow; diff them to rate."""

    bad_version: int = 0
    """A sync byte followed by something other than the revision-1 version byte."""
    bad_length_checksum: int = 0
    oversize: int = 0
    """Length field verified but larger than the parser's max payload."""
    bad_checksum: int = 0
    truncated: int = 0
    """A frame abandoned half-way by :meth:`FrameParser.abandon` (the stream went quiet)."""

    def total(self) -> int:
        """All rejections (including bad_version, which plain noise produces)."""
        return (
            self.bad_version
            + self.bad_length_checksum
            + self.oversize
            + self.bad_checksum
            + self.truncated
        )


@dataclass
class FrameParser:
    """Incremental rosserial frame parser: feed any chunks of bytes, get verified frames.

    On a rejected candidate (bad version, bad length checksum, oversize, bad checksum) the
    parser rescans from the byte after that candidate's sync byte, so a good frame that
    starts inside a broken one (after noise, a truncated frame, or a line glitch) is still
    found. The result is the leftmost-greedy parse: scanning left to right, every position
    where a complete verified frame starts yields that frame, and scanning resumes after it.
    Memory is bounded by one frame (max_payload + 8 bytes). It never raises on any input.
    """

    max_payload: int = MAX_PAYLOAD_BYTES
    """Largest payload (bytes) accepted; a longer verified length counts as oversize."""
    errors: ParserErrors = field(default_factory=ParserErrors)
    frames_ok: int = 0
    state: ParserState = ParserState.SYNC
    _candidate: bytearray = field(default_factory=bytearray, repr=False)
    _length: int = 0
    _topic_id: int = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Consume ``data``; return the frames completed by it, in stream order."""
        frames: list[Frame] = []
        # Bytes handed back for a rescan are processed before the rest of the input.
        pending: deque[int] = deque()
        for byte in data:
            pending.append(byte)
            while pending:
                frame = self._step(pending.popleft(), pending)
                if frame is not None:
                    frames.append(frame)
        return frames

    def abandon(self) -> list[Frame]:
        """Give up on a half-received frame (call when the stream has been quiet too long).

        Counts it as truncated and rescans its bytes after the sync byte, which may hold
        complete frames; returns those. Afterwards the parser is idle or holds a fresh,
        shorter candidate, so repeated calls empty it.
        """
        frames: list[Frame] = []
        while self._candidate:
            self.errors.truncated += 1
            pending = deque(self._candidate[1:])
            self._reset()
            while pending:
                frame = self._step(pending.popleft(), pending)
                if frame is not None:
                    frames.append(frame)
        return frames

    @property
    def busy(self) -> bool:
        """True while a frame has been started but not finished."""
        return bool(self._candidate)

    def _reset(self) -> None:
        self.state = ParserState.SYNC
        self._candidate.clear()
        self._length = 0
        self._topic_id = 0

    def _reject(self, pending: deque[int]) -> None:
        """Drop the current candidate and queue its bytes after the sync byte for a rescan."""
        rescan = self._candidate[1:]
        self._reset()
        pending.extendleft(reversed(rescan))

    def _step(self, byte: int, pending: deque[int]) -> Frame | None:
        state = self.state
        if state is ParserState.SYNC:
            if byte == SYNC_FLAG:
                self._candidate.append(byte)
                self.state = ParserState.VERSION
            return None
        self._candidate.append(byte)
        if state is ParserState.VERSION:
            if byte == PROTOCOL_VERSION:
                self.state = ParserState.LENGTH_LOW
            else:
                self.errors.bad_version += 1
                self._reject(pending)
        elif state is ParserState.LENGTH_LOW:
            self._length = byte
            self.state = ParserState.LENGTH_HIGH
        elif state is ParserState.LENGTH_HIGH:
            self._length |= byte << 8
            self.state = ParserState.LENGTH_CHECKSUM
        elif state is ParserState.LENGTH_CHECKSUM:
            if byte != checksum(self._candidate[2:4]):
                self.errors.bad_length_checksum += 1
                self._reject(pending)
            elif self._length > self.max_payload:
                self.errors.oversize += 1
                self._reject(pending)
            else:
                self.state = ParserState.TOPIC_LOW
        elif state is ParserState.TOPIC_LOW:
            self._topic_id = byte
            self.state = ParserState.TOPIC_HIGH
        elif state is ParserState.TOPIC_HIGH:
            self._topic_id |= byte << 8
            self.state = ParserState.PAYLOAD if self._length else ParserState.CHECKSUM
        elif state is ParserState.PAYLOAD:
            if len(self._candidate) == HEADER_SIZE + self._length:
                self.state = ParserState.CHECKSUM
        elif state is ParserState.CHECKSUM:
            body = self._candidate[5:-1]  # topic id bytes and payload
            if byte != checksum(body):
                self.errors.bad_checksum += 1
                self._reject(pending)
            else:
                frame = Frame(self._topic_id, bytes(self._candidate[HEADER_SIZE:-1]))
                self.frames_ok += 1
                self._reset()
                return frame
        return None


def parse_all(data: bytes, max_payload: int = MAX_PAYLOAD_BYTES) -> list[Frame]:
    """Every frame in a finished byte string (a half frame at the end is abandoned)."""
    parser = FrameParser(max_payload=max_payload)
    return parser.feed(data) + parser.abandon()


# --- built-in message layouts (ROS 1 serialization: little-endian, uint32-prefixed strings) ---


@dataclass(frozen=True)
class TopicInfo:
    """rosserial_msgs/TopicInfo: one device endpoint, announced during the handshake."""

    topic_id: int
    topic_name: str
    message_type: str
    md5sum: str
    buffer_size: int
    """Device-side buffer for this endpoint (bytes); 0 when the device does not say."""


class _Reader:
    """Cursor over a payload; every shortfall becomes a RosserialError."""

    def __init__(self, data: bytes, what: str) -> None:
        self._data = data
        self._pos = 0
        self._what = what

    def take(self, fmt: str) -> tuple:
        size = struct.calcsize(fmt)
        if self._pos + size > len(self._data):
            raise RosserialError(f"{self._what}: payload ends early ({len(self._data)} bytes)")
        values = struct.unpack_from(fmt, self._data, self._pos)
        self._pos += size
        return values

    def string(self) -> str:
        (length,) = self.take("<I")
        if self._pos + length > len(self._data):
            raise RosserialError(f"{self._what}: string of {length} bytes overruns the payload")
        raw = self._data[self._pos : self._pos + length]
        self._pos += length
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise RosserialError(f"{self._what}: string is not UTF-8") from exc


def _pack_string(text: str) -> bytes:
    raw = text.encode("utf-8")
    return struct.pack("<I", len(raw)) + raw


def encode_topic_info(info: TopicInfo) -> bytes:
    """Serialize a TopicInfo payload (what a device sends on topic 0 or 1)."""
    return (
        struct.pack("<H", info.topic_id)
        + _pack_string(info.topic_name)
        + _pack_string(info.message_type)
        + _pack_string(info.md5sum)
        + struct.pack("<i", info.buffer_size)
    )


def decode_topic_info(payload: bytes) -> TopicInfo:
    """Parse a TopicInfo payload; raises RosserialError if it is malformed."""
    reader = _Reader(payload, "TopicInfo")
    (topic_id,) = reader.take("<H")
    name = reader.string()
    message_type = reader.string()
    md5sum = reader.string()
    (buffer_size,) = reader.take("<i")
    return TopicInfo(topic_id, name, message_type, md5sum, buffer_size)


NSEC_PER_SEC = 1_000_000_000


def encode_time(secs: int, nsecs: int) -> bytes:
    """Serialize std_msgs/Time (uint32 secs, uint32 nsecs) — the host's time-sync reply."""
    if not (0 <= secs <= 0xFFFFFFFF and 0 <= nsecs < NSEC_PER_SEC):
        raise RosserialError(f"time {secs}.{nsecs:09d} is out of std_msgs/Time range")
    return struct.pack("<II", secs, nsecs)


def decode_time(payload: bytes) -> tuple[int, int]:
    """Parse std_msgs/Time into (secs, nsecs); raises RosserialError if malformed."""
    return _Reader(payload, "Time").take("<II")


def time_from_seconds(t_s: float) -> tuple[int, int]:
    """Split a non-negative time in seconds into (secs, nsecs) without float rounding spill."""
    # Split before scaling: t_s * 1e9 would round away ~100 ns at today's epoch seconds.
    secs = math.floor(t_s)
    nsecs = round((t_s - secs) * NSEC_PER_SEC)
    if nsecs >= NSEC_PER_SEC:
        return secs + 1, nsecs - NSEC_PER_SEC
    return secs, nsecs


def decode_log(payload: bytes) -> tuple[int, str]:
    """Parse rosserial_msgs/Log into (level, text); raises RosserialError if malformed."""
    reader = _Reader(payload, "Log")
    (level,) = reader.take("<B")
    return level, reader.string()


def decode_param_request(payload: bytes) -> str:
    """Parse rosserial_msgs/RequestParamRequest: the parameter name asked for."""
    return _Reader(payload, "RequestParam").string()


def encode_param_response(
    ints: tuple[int, ...] = (), floats: tuple[float, ...] = (), strings: tuple[str, ...] = ()
) -> bytes:
    """Serialize rosserial_msgs/RequestParamResponse (int32[] ints, float32[] floats, string[])."""
    out = struct.pack("<I", len(ints)) + struct.pack(f"<{len(ints)}i", *ints)
    out += struct.pack("<I", len(floats)) + struct.pack(f"<{len(floats)}f", *floats)
    out += struct.pack("<I", len(strings)) + b"".join(_pack_string(s) for s in strings)
    return out

"""rosserial host session over any byte stream: handshake, time sync, relay, sync supervision.

ROS-free: the stream is anything with ``read(n) -> bytes`` and ``write(bytes)`` (a pyserial
``Serial`` in production, a pty in tests), message classes come from a lookup function the
caller passes (genpy classes in the node: anything with ``_type``, ``_md5sum``,
``serialize(buff)`` and ``deserialize(bytes)``), and time comes from injected clocks.
Nothing here knows which device is on the other end.
"""

from __future__ import annotations

import io
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from navbot import protocol
from navbot.protocol import Frame, FrameParser, RosserialError, TopicInfo

MAX_ENDPOINTS = 64
"""Per direction. rosserial devices declare a handful; more is a corrupt or hostile device."""

DEFAULT_SYNC_TIMEOUT_S = 5.0
DEFAULT_HANDSHAKE_RETRY_S = 1.0
DEFAULT_FRAME_TIMEOUT_S = 0.2
"""A frame's bytes arrive back to back (512 bytes take 89 ms at 57600 baud); a longer gap
means the rest was lost."""
READ_CHUNK_BYTES = 512


@dataclass
class Endpoint:
    """A device publisher or subscriber learned from its TopicInfo."""

    info: TopicInfo
    is_publisher: bool
    """True: the device publishes it (host republishes); False: the device subscribes."""
    msg_class: Any
    """The installed message class whose type and md5 match, or None if there is none."""

    @property
    def name(self) -> str:
        return self.info.topic_name


@dataclass
class HostFaults:
    """Counts of session-level faults (framing errors live in ``parser.errors``)."""

    lost_sync: int = 0
    unknown_topic: int = 0
    """Frames on a device topic id no TopicInfo announced."""
    unknown_type: int = 0
    """Endpoints whose message type is not installed."""
    md5_mismatch: int = 0
    bad_message: int = 0
    """Payloads that did not deserialize (TopicInfo, Time, Log or a device message)."""
    send_refused: int = 0
    """Host messages not sent: no such device subscriber, wrong type, or too big."""
    handshake_retries: int = 0
    """Topic requests repeated because a required topic was still not announced."""
    too_many_endpoints: int = 0


@dataclass
class _Snapshot:
    bad_length_checksum: int = 0
    bad_checksum: int = 0
    oversize: int = 0
    truncated: int = 0
    bad_message: int = 0
    unknown_topic: int = 0
    send_refused: int = 0


def _no_param(_name: str) -> tuple[tuple[int, ...], tuple[float, ...], tuple[str, ...]] | None:
    return None


@dataclass
class RosserialHost:
    """One session with one rosserial device over ``stream``.

    Call :meth:`start` once, then :meth:`spin_once` in a loop (it blocks at most for the
    stream's read timeout); :meth:`publish` may be called from another thread. Any I/O error
    on the stream is raised as RosserialError: the caller closes and reconnects.

    Callbacks run on the thread calling :meth:`spin_once`:
      * ``on_publication(endpoint, msg)``: the device published ``msg`` (an instance of
        ``endpoint.msg_class``).
      * ``on_endpoint(endpoint)``: a TopicInfo was accepted (also when re-announced).
      * ``on_fault(reason, text)``: one human-readable line per discrete fault; ``reason``
        is a short fixed key ("lost_sync", "handshake_incomplete", ...) for rate limiting.
      * ``on_device_log(level, text)``: a rosserial_msgs/Log from the device.
      * ``param_lookup(name)``: answer to a device getParam, ``(ints, floats, strings)`` or
        None for "not set".
    """

    stream: Any
    lookup: Callable[[str], Any]
    """Message type name ("geometry_msgs/Twist") -> installed class, or None."""
    on_publication: Callable[[Endpoint, Any], None]
    on_endpoint: Callable[[Endpoint], None] = lambda _ep: None
    on_fault: Callable[[str, str], None] = lambda _reason, _text: None
    on_device_log: Callable[[int, str], None] = lambda _level, _text: None
    param_lookup: Callable[[str], Any] = _no_param
    decode_errors: tuple[type[BaseException], ...] = (struct.error, ValueError)
    """Exceptions a message class's deserialize raises on bad bytes (genpy's included)."""
    wall_time_s: Callable[[], float] = time.time
    """Time given to the device on time requests (ROS time in the node), seconds."""
    clock_s: Callable[[], float] = time.monotonic
    """Monotonic clock for timeouts, seconds."""
    sync_timeout_s: float = DEFAULT_SYNC_TIMEOUT_S
    """No frame at all from a synced device for this long -> lost sync, request topics."""
    handshake_retry_s: float = DEFAULT_HANDSHAKE_RETRY_S
    """Re-send the topic request this often until a TopicInfo arrives."""
    frame_timeout_s: float = DEFAULT_FRAME_TIMEOUT_S
    max_payload: int = protocol.MAX_PAYLOAD_BYTES
    required_subscribers: tuple[str, ...] = ()
    """Device subscribers the host needs (the node: cmd_vel). Until the device has announced
    every one of them with an installed type, the topic request is repeated every
    ``handshake_retry_s``: a TopicInfo lost to line noise must not leave the robot deaf."""

    parser: FrameParser = field(init=False)
    faults: HostFaults = field(default_factory=HostFaults, init=False)
    publishers: dict[int, Endpoint] = field(default_factory=dict, init=False)
    subscribers: dict[int, Endpoint] = field(default_factory=dict, init=False)
    frames_in: int = field(default=0, init=False)
    synced: bool = field(default=False, init=False)
    """True once the device answered the last topic request with a TopicInfo."""
    requests: int = field(default=0, init=False)
    """Topic requests sent in this session."""

    def __post_init__(self) -> None:
        self.parser = FrameParser(max_payload=self.max_payload)
        self._write_lock = threading.Lock()
        now = self.clock_s()
        self._last_frame_s = now
        self._last_byte_s = now
        self._last_request_s = now
        self._reported = _Snapshot()

    # --- output ---

    def _write(self, frame: bytes) -> None:
        with self._write_lock:
            try:
                self.stream.write(frame)
            except (OSError, ValueError) as exc:  # pyserial raises SerialException(OSError)
                raise RosserialError(f"write failed: {exc}") from exc

    def request_topics(self) -> None:
        """Send the handshake request; the device answers with its TopicInfos."""
        self._last_request_s = self.clock_s()
        self.requests += 1
        self._write(protocol.REQUEST_TOPICS_FRAME)

    def start(self) -> None:
        """Begin the session: request the device's topics."""
        now = self.clock_s()
        self._last_frame_s = now
        self._last_byte_s = now
        self.request_topics()

    def missing_subscribers(self) -> list[str]:
        """The required device subscribers not (yet) announced with an installed type."""
        return [
            name
            for name in self.required_subscribers
            if (ep := self.subscriber(name)) is None or ep.msg_class is None
        ]

    @property
    def ready(self) -> bool:
        """Synced, and every required device subscriber is known: commands can be sent."""
        return self.synced and not self.missing_subscribers()

    def subscriber(self, topic_name: str) -> Endpoint | None:
        """The device subscriber called ``topic_name`` (latest announcement), if any."""
        found = None
        for endpoint in self.subscribers.values():
            if endpoint.name == topic_name:
                found = endpoint
        return found

    def publish(self, topic_name: str, msg: Any) -> bool:
        """Send ``msg`` to the device subscriber ``topic_name``; False if it cannot be sent.

        Refused (counted, False) when the device has no such subscriber, when ``msg`` is not
        of its declared type, or when it exceeds the device's buffer. Raises RosserialError
        only on a write failure.
        """
        endpoint = self.subscriber(topic_name)
        if endpoint is None or endpoint.msg_class is None:
            self.faults.send_refused += 1
            return False
        if getattr(msg, "_type", None) != endpoint.info.message_type:
            self.faults.send_refused += 1
            return False
        buff = io.BytesIO()
        msg.serialize(buff)
        payload = buff.getvalue()
        if 0 < endpoint.info.buffer_size < len(payload):
            self.faults.send_refused += 1
            return False
        self._write(protocol.encode_frame(endpoint.info.topic_id, payload))
        return True

    def close(self) -> None:
        """Tell the device the host is leaving (tx-stop frame). Raises RosserialError on I/O."""
        self._write(protocol.TX_STOP_FRAME)

    # --- input ---

    def spin_once(self) -> int:
        """Read what the stream has (blocking up to its timeout), handle it, run the timers.

        Returns the number of frames handled. Raises RosserialError on a read failure.
        """
        try:
            waiting = getattr(self.stream, "in_waiting", 0)
            data = self.stream.read(max(1, min(waiting, READ_CHUNK_BYTES)))
        except (OSError, ValueError) as exc:
            raise RosserialError(f"read failed: {exc}") from exc
        count = self.handle_bytes(data) if data else 0
        self.check_timers()
        return count

    def handle_bytes(self, data: bytes) -> int:
        """Parse ``data`` from the device and handle every frame it completes."""
        self._last_byte_s = self.clock_s()
        frames = self.parser.feed(data)
        for frame in frames:
            self.handle_frame(frame)
        return len(frames)

    def check_timers(self) -> None:
        """Abandon a stalled frame; retry the handshake; detect lost sync."""
        now = self.clock_s()
        if self.parser.busy and now - self._last_byte_s > self.frame_timeout_s:
            for frame in self.parser.abandon():
                self.handle_frame(frame)
        if self.synced and now - self._last_frame_s > self.sync_timeout_s:
            self.faults.lost_sync += 1
            self.on_fault(
                "lost_sync",
                f"lost sync with device: no frame for {now - self._last_frame_s:.1f} s "
                f"(sync_timeout_s {self.sync_timeout_s:g}); requesting topics again",
            )
            self.synced = False
            self.publishers.clear()
            self.subscribers.clear()
            self._last_frame_s = now
            self.request_topics()
        elif not self.ready and now - self._last_request_s > self.handshake_retry_s:
            if self.synced:
                # The device answered, but a TopicInfo we need was lost (a corrupted byte
                # at start-up, a bootloader's noise): ask again rather than stay deaf.
                self.faults.handshake_retries += 1
                self.on_fault(
                    "handshake_incomplete",
                    f"device has not announced {', '.join(self.missing_subscribers())} "
                    f"after {self.requests} topic request(s); asking again",
                )
            self.request_topics()

    def handle_frame(self, frame: Frame) -> None:
        """Act on one verified frame from the device."""
        self.frames_in += 1
        self._last_frame_s = self.clock_s()
        topic_id = frame.topic_id
        if topic_id in (protocol.TOPIC_PUBLISHER, protocol.TOPIC_SUBSCRIBER):
            self._handle_topic_info(frame)
        elif topic_id == protocol.TOPIC_TIME:
            self._answer_time()
        elif topic_id == protocol.TOPIC_LOG:
            self._handle_log(frame.payload)
        elif topic_id == protocol.TOPIC_PARAMETER_REQUEST:
            self._answer_param(frame.payload)
        elif topic_id == protocol.TOPIC_TX_STOP:
            # A device never sends this; if it does it is resetting: learn it again.
            self.synced = False
        elif topic_id >= protocol.FIRST_DEVICE_TOPIC:
            self._handle_publication(frame)
        # Other reserved ids (services) are not supported; ignoring them is harmless.

    def _handle_topic_info(self, frame: Frame) -> None:
        is_publisher = frame.topic_id == protocol.TOPIC_PUBLISHER
        try:
            info = protocol.decode_topic_info(frame.payload)
        except RosserialError as exc:
            self.faults.bad_message += 1
            self.on_fault("bad_topic_info", f"malformed TopicInfo from device: {exc}")
            return
        table = self.publishers if is_publisher else self.subscribers
        if info.topic_id not in table and len(table) >= MAX_ENDPOINTS:
            self.faults.too_many_endpoints += 1
            self.on_fault(
                "too_many_endpoints",
                f"device declares more than {MAX_ENDPOINTS} endpoints; ignoring more",
            )
            return
        self.synced = True
        msg_class = self.lookup(info.message_type)
        kind = "publisher" if is_publisher else "subscriber"
        if msg_class is None:
            self.faults.unknown_type += 1
            self.on_fault(
                "unknown_type",
                f"device {kind} '{info.topic_name}' uses {info.message_type}, "
                "which is not installed; ignoring it",
            )
        elif msg_class._md5sum != info.md5sum:
            self.faults.md5_mismatch += 1
            self.on_fault(
                "md5_mismatch",
                f"device {kind} '{info.topic_name}' {info.message_type} md5 {info.md5sum} "
                f"!= installed {msg_class._md5sum}; ignoring it",
            )
            msg_class = None
        endpoint = Endpoint(info, is_publisher, msg_class)
        table[info.topic_id] = endpoint
        if msg_class is not None:
            self.on_endpoint(endpoint)

    def _answer_time(self) -> None:
        secs, nsecs = protocol.time_from_seconds(max(0.0, self.wall_time_s()))
        self._write(protocol.encode_frame(protocol.TOPIC_TIME, protocol.encode_time(secs, nsecs)))

    def _handle_log(self, payload: bytes) -> None:
        try:
            level, text = protocol.decode_log(payload)
        except RosserialError:
            self.faults.bad_message += 1
            return
        self.on_device_log(level, text)

    def _answer_param(self, payload: bytes) -> None:
        try:
            name = protocol.decode_param_request(payload)
        except RosserialError:
            self.faults.bad_message += 1
            return
        value = self.param_lookup(name)
        ints, floats, strings = value if value is not None else ((), (), ())
        response = protocol.encode_param_response(ints, floats, strings)
        self._write(protocol.encode_frame(protocol.TOPIC_PARAMETER_REQUEST, response))

    def _handle_publication(self, frame: Frame) -> None:
        endpoint = self.publishers.get(frame.topic_id)
        if endpoint is None:
            self.faults.unknown_topic += 1
            # The device knows topics we do not (it restarted, or our table was cleared).
            if self.clock_s() - self._last_request_s > self.handshake_retry_s:
                self.synced = False
                self.request_topics()
            return
        if endpoint.msg_class is None:
            return  # announced with a type we cannot decode; already reported once
        try:
            msg = endpoint.msg_class().deserialize(frame.payload)
        except self.decode_errors:
            self.faults.bad_message += 1
            return
        self.on_publication(endpoint, msg)

    # --- reporting ---

    def error_report(self) -> str | None:
        """One line summarising framing/decoding errors since the last call, or None."""
        errors = self.parser.errors
        now = _Snapshot(
            errors.bad_length_checksum,
            errors.bad_checksum,
            errors.oversize,
            errors.truncated,
            self.faults.bad_message,
            self.faults.unknown_topic,
            self.faults.send_refused,
        )
        before = self._reported
        self._reported = now
        parts = [
            f"{getattr(now, name) - getattr(before, name)} {name.replace('_', ' ')}"
            for name in vars(now)
            if getattr(now, name) != getattr(before, name)
        ]
        if not parts:
            return None
        return "rosserial errors since last report: " + ", ".join(parts)

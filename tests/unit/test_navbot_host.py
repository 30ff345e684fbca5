"""navbot.host: a rosserial session against a scripted device over an in-memory stream."""

from __future__ import annotations

import io

import genpy
from geometry_msgs.msg import Twist, Vector3Stamped
from navbot import protocol
from navbot.host import RosserialHost
from navbot.protocol import Frame, TopicInfo, encode_frame, parse_all
from std_msgs.msg import Time as TimeMsg

CLASSES = {cls._type: cls for cls in (Twist, Vector3Stamped)}
SPEED = TopicInfo(100, "speed", Vector3Stamped._type, Vector3Stamped._md5sum, 128)
CMD_VEL = TopicInfo(101, "cmd_vel", Twist._type, Twist._md5sum, 64)


class FakeStream:
    """Bytes queued by the test come out of read(); write() is recorded."""

    def __init__(self) -> None:
        self.incoming = bytearray()
        self.written = bytearray()
        self.fail = False

    @property
    def in_waiting(self) -> int:
        return len(self.incoming)

    def read(self, size: int) -> bytes:
        if self.fail:
            raise OSError(5, "Input/output error")
        out = bytes(self.incoming[:size])
        del self.incoming[:size]
        return out

    def write(self, data: bytes) -> int:
        if self.fail:
            raise OSError(5, "Input/output error")
        self.written += data
        return len(data)

    def sent_frames(self) -> list[Frame]:
        frames = parse_all(bytes(self.written))
        self.written.clear()
        return frames


class Clock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def make_host(stream: FakeStream, clock: Clock, **kw: object) -> tuple[RosserialHost, dict]:
    seen: dict = {"pubs": [], "faults": [], "endpoints": [], "logs": []}
    host = RosserialHost(
        stream=stream,
        lookup=CLASSES.get,
        on_publication=lambda ep, msg: seen["pubs"].append((ep.name, msg)),
        on_endpoint=lambda ep: seen["endpoints"].append(ep.name),
        on_fault=lambda _reason, text: seen["faults"].append(text),
        on_device_log=lambda level, text: seen["logs"].append((level, text)),
        decode_errors=(genpy.DeserializationError,),
        wall_time_s=lambda: 1_700_000_000.25,
        clock_s=clock,
        sync_timeout_s=2.0,
        **kw,
    )
    return host, seen


def speed_payload(left: float, right: float) -> bytes:
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.y, msg.vector.z = left, right, 0.05
    buff = io.BytesIO()
    msg.serialize(buff)
    return buff.getvalue()


def handshake(stream: FakeStream, host: RosserialHost) -> None:
    stream.incoming += encode_frame(protocol.TOPIC_TIME, protocol.encode_time(0, 0))
    stream.incoming += encode_frame(protocol.TOPIC_PUBLISHER, protocol.encode_topic_info(SPEED))
    stream.incoming += encode_frame(protocol.TOPIC_SUBSCRIBER, protocol.encode_topic_info(CMD_VEL))
    while stream.incoming:
        host.spin_once()


def test_start_requests_topics_and_learns_endpoints() -> None:
    stream, clock = FakeStream(), Clock()
    host, seen = make_host(stream, clock)
    host.start()
    assert stream.sent_frames() == [Frame(protocol.TOPIC_PUBLISHER, b"")]
    handshake(stream, host)
    assert host.synced and seen["endpoints"] == ["speed", "cmd_vel"]
    # The time request was answered with the wall clock as std_msgs/Time.
    (reply,) = stream.sent_frames()
    assert reply.topic_id == protocol.TOPIC_TIME
    msg = TimeMsg().deserialize(reply.payload)
    assert (msg.data.secs, msg.data.nsecs) == (1_700_000_000, 250_000_000)


def test_publications_are_dispatched_with_the_installed_class() -> None:
    stream, clock = FakeStream(), Clock()
    host, seen = make_host(stream, clock)
    host.start()
    handshake(stream, host)
    stream.incoming += encode_frame(100, speed_payload(0.25, -0.5))
    host.spin_once()
    ((name, msg),) = seen["pubs"]
    assert name == "speed" and isinstance(msg, Vector3Stamped)
    assert (msg.vector.x, msg.vector.y) == (0.25, -0.5)


def test_publish_by_name_frames_the_serialized_message() -> None:
    stream, clock = FakeStream(), Clock()
    host, _ = make_host(stream, clock)
    assert not host.publish("cmd_vel", Twist())  # not learned yet: refused
    host.start()
    handshake(stream, host)
    stream.sent_frames()
    twist = Twist()
    twist.linear.x, twist.angular.z = 0.3, -1.0
    assert host.publish("cmd_vel", twist)
    (frame,) = stream.sent_frames()
    assert frame.topic_id == 101 and len(frame.payload) == 48
    assert Twist().deserialize(frame.payload) == twist
    assert not host.publish("cmd_vel", Vector3Stamped())  # wrong type
    assert not host.publish("nope", twist)
    assert host.faults.send_refused == 3


def test_md5_mismatch_and_unknown_type_are_faults_not_endpoints() -> None:
    stream, clock = FakeStream(), Clock()
    host, seen = make_host(stream, clock)
    host.start()
    bad_md5 = TopicInfo(100, "speed", Vector3Stamped._type, "0" * 32, 128)
    unknown = TopicInfo(102, "scan", "sensor_msgs/LaserScan", "1" * 32, 128)
    for info in (bad_md5, unknown):
        stream.incoming += encode_frame(protocol.TOPIC_PUBLISHER, protocol.encode_topic_info(info))
    stream.incoming += encode_frame(100, speed_payload(1.0, 1.0))
    while stream.incoming:
        host.spin_once()
    assert host.faults.md5_mismatch == 1 and host.faults.unknown_type == 1
    assert seen["endpoints"] == [] and seen["pubs"] == []
    assert len(seen["faults"]) == 2 and "md5" in seen["faults"][0]


def test_bad_payload_is_counted_not_raised() -> None:
    stream, clock = FakeStream(), Clock()
    host, seen = make_host(stream, clock)
    host.start()
    handshake(stream, host)
    stream.incoming += encode_frame(100, b"\x01\x02")  # too short for Vector3Stamped
    stream.incoming += encode_frame(protocol.TOPIC_PUBLISHER, b"\x00")  # broken TopicInfo
    while stream.incoming:
        host.spin_once()
    assert host.faults.bad_message == 2 and seen["pubs"] == []
    assert "2 bad message" in host.error_report()
    assert host.error_report() is None  # nothing new since


def test_handshake_is_retried_until_answered_then_lost_sync_is_detected() -> None:
    stream, clock = FakeStream(), Clock()
    host, seen = make_host(stream, clock, handshake_retry_s=1.0)
    host.start()
    stream.sent_frames()
    clock.now_s += 1.5
    host.spin_once()
    assert stream.sent_frames() == [Frame(protocol.TOPIC_PUBLISHER, b"")]
    handshake(stream, host)
    stream.sent_frames()
    clock.now_s += 1.5  # synced, and still within sync_timeout_s: nothing is sent
    host.spin_once()
    assert stream.sent_frames() == []
    clock.now_s += 1.0  # 2.5 s without a frame > sync_timeout_s 2.0
    host.spin_once()
    assert host.faults.lost_sync == 1 and not host.synced
    assert stream.sent_frames() == [Frame(protocol.TOPIC_PUBLISHER, b"")]
    assert "lost sync" in seen["faults"][-1]
    assert host.subscriber("cmd_vel") is None  # forgotten until announced again


def test_a_lost_cmd_vel_topic_info_is_asked_for_again_until_it_comes() -> None:
    """A corrupted handshake: the device's cmd_vel TopicInfo is lost to a corrupted byte; its 20 Hz
    /speed keeps the link "in sync", yet the host must not stay deaf to commands."""
    stream, clock = FakeStream(), Clock()
    host, seen = make_host(stream, clock, handshake_retry_s=1.0, required_subscribers=("cmd_vel",))
    host.start()
    stream.sent_frames()
    stream.incoming += encode_frame(protocol.TOPIC_TIME, protocol.encode_time(0, 0))
    stream.incoming += encode_frame(protocol.TOPIC_PUBLISHER, protocol.encode_topic_info(SPEED))
    cmd_vel_info = encode_frame(protocol.TOPIC_SUBSCRIBER, protocol.encode_topic_info(CMD_VEL))
    broken = bytearray(cmd_vel_info)
    broken[len(broken) // 2] ^= 0x10
    stream.incoming += bytes(broken)
    while stream.incoming:
        host.spin_once()
    assert host.synced and not host.ready and host.missing_subscribers() == ["cmd_vel"]
    assert not host.publish("cmd_vel", Twist())  # refused, and counted
    requests = 0
    for _ in range(3):  # the device keeps publishing speed; the host keeps asking
        clock.now_s += 0.6
        stream.incoming += encode_frame(100, speed_payload(0.0, 0.0))
        host.spin_once()
        requests += stream.sent_frames().count(Frame(protocol.TOPIC_PUBLISHER, b""))
    assert requests >= 1 and host.faults.handshake_retries == requests
    assert "has not announced cmd_vel" in seen["faults"][-1]
    assert "1 send refused" in host.error_report()
    stream.incoming += cmd_vel_info  # the device answers the new request
    host.spin_once()
    assert host.ready and host.publish("cmd_vel", Twist())
    clock.now_s += 1.5
    host.spin_once()
    assert Frame(protocol.TOPIC_PUBLISHER, b"") not in stream.sent_frames()  # asking stops


def test_publication_on_unknown_topic_triggers_a_new_handshake() -> None:
    stream, clock = FakeStream(), Clock()
    host, _ = make_host(stream, clock, handshake_retry_s=1.0)
    host.start()
    stream.sent_frames()
    clock.now_s += 2.0
    stream.incoming += encode_frame(100, speed_payload(0.1, 0.1))
    host.spin_once()
    assert host.faults.unknown_topic == 1
    assert Frame(protocol.TOPIC_PUBLISHER, b"") in stream.sent_frames()


def test_stalled_frame_is_abandoned_after_the_frame_timeout() -> None:
    stream, clock = FakeStream(), Clock()
    host, seen = make_host(stream, clock, frame_timeout_s=0.2)
    host.start()
    handshake(stream, host)
    good = encode_frame(100, speed_payload(0.2, 0.2))
    stream.incoming += encode_frame(100, bytes(200))[:10] + good
    host.spin_once()
    assert seen["pubs"] == [] and host.parser.busy
    clock.now_s += 0.5
    host.spin_once()
    assert len(seen["pubs"]) == 1 and host.parser.errors.truncated == 1


def test_device_log_and_param_request() -> None:
    stream, clock = FakeStream(), Clock()
    host, seen = make_host(stream, clock, param_lookup=lambda name: ((7,), (), ()))
    host.start()
    stream.sent_frames()
    log = bytes((protocol.LOG_WARN,)) + (4).to_bytes(4, "little") + b"warm"
    stream.incoming += encode_frame(protocol.TOPIC_LOG, log)
    stream.incoming += encode_frame(protocol.TOPIC_PARAMETER_REQUEST, b"\x01\x00\x00\x00k")
    while stream.incoming:
        host.spin_once()
    assert seen["logs"] == [(protocol.LOG_WARN, "warm")]
    (reply,) = stream.sent_frames()
    assert reply == Frame(protocol.TOPIC_PARAMETER_REQUEST, protocol.encode_param_response((7,)))


def test_io_errors_become_the_library_error_and_close_sends_tx_stop() -> None:
    stream, clock = FakeStream(), Clock()
    host, _ = make_host(stream, clock)
    host.start()
    stream.sent_frames()
    host.close()
    assert bytes(stream.written) == protocol.TX_STOP_FRAME
    stream.fail = True
    for action in (host.spin_once, host.close):
        try:
            action()
        except protocol.RosserialError:
            pass
        else:
            raise AssertionError(f"{action.__name__} did not raise RosserialError")


def test_endpoint_tables_are_bounded() -> None:
    from navbot.host import MAX_ENDPOINTS

    stream, clock = FakeStream(), Clock()
    host, _ = make_host(stream, clock)
    host.start()
    for i in range(MAX_ENDPOINTS + 5):
        info = TopicInfo(100 + i, f"t{i}", Twist._type, Twist._md5sum, 64)
        stream.incoming += encode_frame(protocol.TOPIC_SUBSCRIBER, protocol.encode_topic_info(info))
    while stream.incoming:
        host.spin_once()
    assert len(host.subscribers) == MAX_ENDPOINTS and host.faults.too_many_endpoints == 5

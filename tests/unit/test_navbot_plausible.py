"""Garbage that passes rosserial's 8-bit checksum never becomes a measurement.

Device frames with valid checksums, fuzzed by hypothesis, go through the real host session
and the node's speed handling (navbot.odometry.WheelOdometry, as the node wires it): every
value that would be published on /speed and /odom is finite and bounded, and /odom moves
continuously. No master: the node's own ROS glue only copies these values into messages.
"""

from __future__ import annotations

import math
import struct

import genpy
import yaml
from geometry_msgs.msg import Twist, Vector3Stamped
from hypothesis import given, settings
from hypothesis import strategies as st
from navbot import odometry, protocol
from navbot.config import CONFIG_FILE
from navbot.host import RosserialHost
from navbot.node import ODOM_MAX_DT_S, SPEED_MSG_TYPE, SPEED_TOPIC
from navbot.protocol import TopicInfo, encode_frame
from robot_common import limits

CLASSES = {cls._type: cls for cls in (Twist, Vector3Stamped)}
SPEED = TopicInfo(100, "speed", Vector3Stamped._type, Vector3Stamped._md5sum, 128)
CMD_VEL = TopicInfo(101, "cmd_vel", Twist._type, Twist._md5sum, 64)
DEFAULTS = yaml.safe_load(CONFIG_FILE.read_text())
TRACK_M = DEFAULTS["track_width_m"]
BOUND_MPS = limits.speed_bound_mps(DEFAULTS["max_wheel_speed_mps"])


class Stream:
    def __init__(self) -> None:
        self.incoming = bytearray()

    @property
    def in_waiting(self) -> int:
        return len(self.incoming)

    def read(self, size: int) -> bytes:
        out = bytes(self.incoming[:size])
        del self.incoming[:size]
        return out

    def write(self, data: bytes) -> int:
        return len(data)


def speed_payload(x: float, y: float, z: float, sec: int, nsec: int, frame_id: bytes) -> bytes:
    return (
        struct.pack("<III", 0, sec, nsec)
        + struct.pack("<I", len(frame_id))
        + frame_id
        + struct.pack("<3d", x, y, z)
    )


any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
near_float = st.floats(-3.0, 3.0)
speed_frames = st.builds(
    lambda x, y, z, sec, nsec, fid: encode_frame(100, speed_payload(x, y, z, sec, nsec, fid)),
    st.one_of(any_float, near_float),
    st.one_of(any_float, near_float),
    any_float,
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
    st.binary(max_size=12),
)


@st.composite
def corrupted_speed_frame(draw: st.DrawFn) -> bytes:
    """A good /speed sample with some payload bytes changed, checksum made valid again:
    what a 1-in-256 checksum collision delivers."""
    good = bytearray(speed_payload(0.3, 0.35, 0.01, 1_700_000_000, 0, b"base_link"))
    for _ in range(draw(st.integers(1, 4))):
        good[draw(st.integers(0, len(good) - 1))] = draw(st.integers(0, 255))
    return encode_frame(100, bytes(good))


other_frames = st.builds(
    encode_frame,
    st.sampled_from([0, 1, 6, 7, 10, 11, 100, 101, 555]),
    st.binary(max_size=80),
)
step = st.tuples(
    st.one_of(speed_frames, corrupted_speed_frame(), other_frames),
    st.floats(0.0, 0.2),  # seconds until the next frame arrives
)


@settings(max_examples=150, deadline=None)
@given(steps=st.lists(step, max_size=60))
def test_fuzzed_device_frames_publish_only_finite_bounded_values(steps) -> None:
    clock = [1000.0]
    published: list[tuple[float, float]] = []
    poses: list[odometry.Pose2D] = []
    wheels = odometry.WheelOdometry(TRACK_M, DEFAULTS["max_wheel_speed_mps"], ODOM_MAX_DT_S)

    def on_publication(endpoint, msg) -> None:  # noqa: ANN001 - as the node does it
        if endpoint.name == SPEED_TOPIC and endpoint.info.message_type == SPEED_MSG_TYPE:
            pose = wheels.add(msg.vector.x, msg.vector.y, msg.header.stamp.to_sec(), clock[0])
            if pose is None:
                return
            poses.append(pose)
            published.append((msg.vector.x, msg.vector.y))

    stream = Stream()
    host = RosserialHost(
        stream=stream,
        lookup=CLASSES.get,
        on_publication=on_publication,
        decode_errors=(genpy.DeserializationError, ValueError, IndexError, struct.error),
        clock_s=lambda: clock[0],
        required_subscribers=("cmd_vel",),
    )
    host.start()
    stream.incoming += encode_frame(protocol.TOPIC_PUBLISHER, protocol.encode_topic_info(SPEED))
    stream.incoming += encode_frame(protocol.TOPIC_SUBSCRIBER, protocol.encode_topic_info(CMD_VEL))
    while stream.incoming:
        host.spin_once()
    for frame, gap_s in steps:
        stream.incoming += frame
        while stream.incoming:
            host.spin_once()
        clock[0] += gap_s

    for left, right in published:
        assert math.isfinite(left) and abs(left) <= BOUND_MPS
        assert math.isfinite(right) and abs(right) <= BOUND_MPS
    max_step_m = BOUND_MPS * ODOM_MAX_DT_S
    previous = odometry.Pose2D()
    for pose in poses:
        values = (pose.x_m, pose.y_m, pose.yaw_rad, pose.v_mps, pose.w_rps)
        assert all(math.isfinite(v) for v in values)
        assert abs(pose.v_mps) <= BOUND_MPS and abs(pose.w_rps) <= 2 * BOUND_MPS / TRACK_M
        assert math.hypot(pose.x_m - previous.x_m, pose.y_m - previous.y_m) <= max_step_m + 1e-9
        previous = pose


def test_the_issue_s_speed_is_dropped_and_counted() -> None:
    wheels = odometry.WheelOdometry(TRACK_M, DEFAULTS["max_wheel_speed_mps"], ODOM_MAX_DT_S)
    assert wheels.add(0.3, 0.3, 1.0, 10.0) is not None
    assert wheels.add(-7.9e91, 0.3, 1.05, 10.05) is None
    assert wheels.add(math.nan, 0.3, 1.1, 10.1) is None
    assert wheels.add(0.3, BOUND_MPS * 1.01, 1.15, 10.15) is None
    assert wheels.rejected == 3
    pose = wheels.add(0.3, 0.3, 1.2, 10.2)
    assert pose is not None and pose.v_mps == 0.3
    assert math.isclose(pose.x_m, 0.3 * 0.2)  # the drops did not break the integration


def test_a_stamp_that_jumps_is_not_integrated_as_a_long_step() -> None:
    wheels = odometry.WheelOdometry(TRACK_M, DEFAULTS["max_wheel_speed_mps"], ODOM_MAX_DT_S)
    wheels.add(0.5, 0.5, 100.0, 10.0)
    jumped = wheels.add(0.5, 0.5, 4e9, 10.05)  # a corrupted stamp: the arrival time is used
    assert jumped is not None and math.isclose(jumped.x_m, 0.5 * 0.05)

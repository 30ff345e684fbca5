"""The ROS-free parts behind TF, the typed messages, camera_info and /diagnostics."""

from __future__ import annotations

import math
from pathlib import Path

import genpy
import pytest
import tf2_py
from geometry_msgs.msg import TransformStamped
from person_following import params
from person_following.detection import Detection
from person_following.io import camera_info
from person_following.io.mount import CameraMount, camera_transforms
from person_following.messages import optical_point, person_markers, person_msg
from person_following.pipeline import Person
from robot_common import health
from visualization_msgs.msg import Marker

MOUNT = CameraMount("base_link", "camera_link", "camera_optical_frame", 1.3, 0.1, 20.0)


def test_camera_transforms_put_an_optical_point_where_the_geometry_says() -> None:
    """Through tf2's own buffer (no master): depth 2 m on the axis of a camera 1.3 m up, 0.1 m
    ahead, tipped 20 degrees down, lands at x = 0.1 + 2 cos 20, z = 1.3 - 2 sin 20."""
    buffer = tf2_py.BufferCore()
    for t in camera_transforms(MOUNT):
        buffer.set_transform_static(t, "test")
    ahead = TransformStamped()
    ahead.header.frame_id = "camera_optical_frame"
    ahead.child_frame_id = "her"
    ahead.transform.translation.z = 2.0
    ahead.transform.rotation.w = 1.0
    buffer.set_transform_static(ahead, "test")
    got = buffer.lookup_transform_core("base_link", "her", genpy.Time()).transform.translation
    p = math.radians(20.0)
    assert (got.x, got.y, got.z) == pytest.approx(
        (0.1 + 2 * math.cos(p), 0.0, 1.3 - 2 * math.sin(p))
    )


def person(lateral_m: float = 0.25, track_id: int = 3) -> Person:
    return Person(Detection((100, 50, 80, 300), 0.9), 2.0, lateral_m, "middle", track_id)


def test_a_person_to_the_left_is_at_minus_x_in_the_optical_frame() -> None:
    point = optical_point(person(0.25))
    assert (point.x, point.y, point.z) == (-0.25, 0.0, 2.0)
    assert person().range_cue == "calibration_width"


def test_markers_start_with_deleteall_and_highlight_the_target() -> None:
    msgs = [
        person_msg(person(), optical_point(person()), True),
        person_msg(person(0.0, 4), optical_point(person()), False),
    ]
    markers = person_markers(msgs, 0.45, 1.6, 0.5)
    assert markers[0].action == Marker.DELETEALL
    boxes = [m for m in markers if m.type == Marker.CUBE]
    assert len(boxes) == 2 and boxes[0].color.g > boxes[1].color.g
    assert boxes[0].scale.z == 1.6 and boxes[0].pose.position.z == pytest.approx(0.8)
    assert len({(m.ns, m.id) for m in markers[1:]}) == 4


def test_camera_info_beside_an_image_topic() -> None:
    assert camera_info.topic_beside("/camera/image_raw/compressed") == "/camera/camera_info"
    assert camera_info.topic_beside("/cam/left/image_raw") == "/cam/left/camera_info"


def test_bad_camera_info_files_are_named(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(camera_info.CameraInfoError, match=str(missing)):
        camera_info.load(f"file://{missing}")
    p = params.resolve({"camera_info_url": str(missing)})
    with pytest.raises(params.ParamError, match="camera_info_url"):
        params.camera_info(p)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("camera_pitch_deg", 75.0),
        ("camera_forward_m", 3.0),
        ("base_frame", " "),
        ("marker_lifetime_s", 0.0),
    ],
)
def test_bad_camera_mount_parameters_are_named(name: str, value: object) -> None:
    p = params.resolve({name: value})
    with pytest.raises(params.ParamError, match=name):
        params.validate(p)


def test_diagnostic_levels() -> None:
    assert health.link_status("/dev/x", True, 99.0, 10, 0, 1).level == health.OK
    assert health.link_status("/dev/x", False, 2.0, 0, 0, 1).level == health.WARN
    assert health.link_status("/dev/x", False, 31.0, 0, 0, 1).level == health.ERROR
    assert health.command_status(frozenset({"emergency stop"}), 0, 0, 0, 0).level == health.WARN
    assert health.command_status(frozenset(), 5, 1, 0, 0).level == health.WARN
    assert health.command_status(frozenset(), 5, 0, 0, 0).level == health.OK
    rate = health.RateWindow()
    for i in range(100):
        rate.add(i * 0.1, 40.0)
    assert len(rate._events) == health.RATE_WINDOW
    assert rate.rate_hz() == pytest.approx(10.0) and rate.latency_ms() == 40.0
    now = 9.95
    assert health.frames_status(rate, now, 0.5, {"bad": 0}, {}).level == health.OK
    assert health.frames_status(rate, now, 0.5, {"bad": 2}, {}).level == health.WARN
    assert health.frames_status(rate, now + 5, 0.5, {}, {}).level == health.WARN
    assert health.frames_status(rate, now + 40, 0.5, {}, {}).level == health.ERROR
    assert health.frames_status(health.RateWindow(), 0.0, 0.5, {}, {}).level == health.WARN
    since = health.Since()
    assert (since("a", 3), since("a", 5), since("a", 5)) == (3, 2, 0)

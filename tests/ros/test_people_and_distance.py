"""people_and_distance under a real roscore, started by rosrun, fed frames on a topic.

The node follows the person it locked on, so these tests first show it the person in
the middle (with ``_lock_time_s:=0`` a track locks as soon as it is confirmed, on its
second frame), then walk her to where the test needs her. ``_controller:=region``
gives the paper's exact Table 1 commands; the proportional mode is tested with bags
in test_target_bags.py.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import rospy
from conftest import wait_for
from geometry_msgs.msg import PointStamped, Twist, TwistStamped
from rostools import Recorder
from sensor_msgs.msg import CompressedImage, Image

pytestmark = pytest.mark.ros
PERSON = cv2.imread("/usr/share/darknet/data/person.jpg")  # 640x424, woman at x 180..278
LOCK_ARGS = ("_controller:=region", "_lock_time_s:=0")
WALK_STEP_PX = 30  # per frame: a brisk walk the tracker must keep up with


def frame_with_person_at(center_x: int) -> np.ndarray:
    """640x480 frame with the photo's woman shifted so her box centre is near ``center_x``."""
    frame = np.zeros((480, 640, 3), np.uint8)
    frame[28:452] = np.roll(PERSON, center_x - 229, axis=1)
    return frame


@pytest.fixture
def node(ros):
    """A running people_and_distance on /camera/image_raw, and recorders of its outputs."""
    cmd = Recorder("/cmd_vel", Twist)
    target = Recorder("/people_and_distance/target", PointStamped)
    raw = rospy.Publisher("/camera/image_raw", Image, queue_size=10)
    proc = ros.rosrun(
        "people_and_distance",
        "person_following",
        "people_and_distance",
        "_image_topic:=/camera/image_raw",
        "_stale_timeout_s:=5.0",
        *LOCK_ARGS,
    )
    wait_for(lambda: raw.get_num_connections() > 0 and cmd.sub.get_num_connections() > 0, 30)
    yield proc, raw, cmd, target
    raw.unregister()
    cmd.close()
    target.close()


def image_msg(frame: np.ndarray, stamp: rospy.Time, encoding: str = "bgr8") -> Image:
    msg = Image(
        height=frame.shape[0],
        width=frame.shape[1],
        encoding=encoding,
        step=frame.shape[1] * 3,
        data=frame.tobytes(),
    )
    msg.header.stamp = stamp
    return msg


def bad_frames() -> list[Image]:
    """Three kinds of bad frame, each its own stop reason: an unsupported encoding, a
    data size that does not match the header, an empty image."""
    return [
        image_msg(frame_with_person_at(320), rospy.Time.now(), encoding="yuv422"),
        Image(height=480, width=640, encoding="bgr8", step=1920, data=b"\0" * 1000),
        Image(height=0, width=0, encoding="bgr8", step=0, data=b""),
    ]


def send_and_answer(raw, cmd, msg) -> Twist:
    """Publish one frame and return the one Twist that answers it."""
    cmd.take()
    raw.publish(msg)
    return wait_for(lambda: cmd.take() or None, 15)[0]


def lock_and_walk(pub, cmd, to_x: int, make_msg=None) -> Twist:
    """Show the person in the middle until the node locks on her (it drives forward),
    walk her to ``to_x`` and return the answer to the last frame."""
    make_msg = make_msg or (lambda x: image_msg(frame_with_person_at(x), rospy.Time.now()))
    answers = [send_and_answer(pub, cmd, make_msg(320)) for _ in range(3)]
    assert answers[-1].linear.x > 0, "the node did not lock on the person in the middle"
    step = WALK_STEP_PX if to_x > 320 else -WALK_STEP_PX
    answer = answers[-1]
    for x in [*range(320 + step, to_x, step), to_x]:
        answer = send_and_answer(pub, cmd, make_msg(x))
    return answer


@pytest.mark.parametrize(("center_x", "label"), [(320, "forward"), (80, "left"), (560, "right")])
def test_region_commands_and_target(node, center_x, label):
    proc, raw, cmd, target = node
    stamp = rospy.Time(1000, 5)
    lock_and_walk(raw, cmd, center_x)
    target.take()
    answer = send_and_answer(raw, cmd, image_msg(frame_with_person_at(center_x), stamp))
    want = {"forward": (0.3, 0.0), "left": (0.0, 0.5), "right": (0.0, -0.5)}[label]
    assert (answer.linear.x, answer.angular.z) == pytest.approx(want)
    point = wait_for(lambda: target.take() or None, 5)[-1]
    assert point.header.stamp == stamp
    # f=600 px, w=0.406 m, her box is ~98 px wide: about 2.5 m away.
    assert 2.0 < point.point.x < 3.0
    assert (point.point.y > 0.3) == (label == "left") and (point.point.y < -0.3) == (
        label == "right"
    )


def test_shutdown_publishes_a_zero_twist(node, ros):
    proc, raw, cmd, target = node
    assert lock_and_walk(raw, cmd, 320).linear.x > 0
    ros.stop(proc)
    last = wait_for(lambda: cmd.take() or None, 5)[-1]
    assert (last.linear.x, last.angular.z) == (0.0, 0.0)


def test_no_person_gives_zero_twist_and_no_target(node):
    proc, raw, cmd, target = node
    lock_and_walk(raw, cmd, 320)
    target.take()
    answer = send_and_answer(
        raw, cmd, image_msg(np.zeros((480, 640, 3), np.uint8), rospy.Time.now())
    )
    assert (answer.linear.x, answer.angular.z) == (0.0, 0.0)
    time.sleep(0.3)
    assert target.take() == []


def test_bad_frames_give_zero_twist_and_the_node_survives(node, ros):
    proc, raw, cmd, target = node
    lock_and_walk(raw, cmd, 320)
    good = image_msg(frame_with_person_at(320), rospy.Time.now())
    for msg in bad_frames():
        answer = send_and_answer(raw, cmd, msg)
        assert (answer.linear.x, answer.angular.z) == (0.0, 0.0)
    assert send_and_answer(raw, cmd, good).linear.x > 0  # still alive and following
    assert proc.poll() is None
    assert "bad frame (unsupported image encoding 'yuv422'" in ros.log("people_and_distance")


def test_each_stop_reason_gets_its_line_and_impossible_odometry_is_dropped(ros):
    """Bad frames: three different bad frames half a second apart get three
    lines, a stale-stream stop right after them gets its own, and a robot speed no wheel
    can reach on /odom is dropped with one line, however often it comes."""
    from nav_msgs.msg import Odometry

    cmd = Recorder("/cmd_vel", Twist)
    raw = rospy.Publisher("/camera/image_raw", Image, queue_size=10)
    odom = rospy.Publisher("/odom", Odometry, queue_size=10)
    ros.rosrun(
        "people_and_distance",
        "person_following",
        "people_and_distance",
        "_image_topic:=/camera/image_raw",
        "_stale_timeout_s:=0.5",
    )
    try:
        wait_for(lambda: raw.get_num_connections() > 0 and odom.get_num_connections() > 0, 30)
        for msg in bad_frames():
            answer = send_and_answer(raw, cmd, msg)
            assert (answer.linear.x, answer.angular.z) == (0.0, 0.0)
            time.sleep(0.5)
        garbage = Odometry()
        garbage.header.stamp = rospy.Time.now()
        garbage.twist.twist.linear.x = 6.9e91  # seen on /odom under 1 % byte corruption
        for _ in range(5):
            odom.publish(garbage)
            time.sleep(0.05)
        time.sleep(1.0)  # no frames: the stale stop
        log = ros.log("people_and_distance")
        assert log.count("stopping: bad frame") == 3, log[-3000:]
        assert "stopping: no frame for 0.50 s" in log
        assert log.count("dropped an impossible robot speed") == 1, log[-3000:]
    finally:
        raw.unregister()
        odom.unregister()
        cmd.close()


def test_compressed_topic_and_truncated_jpeg(ros):
    cmd = Recorder("/cmd_vel", Twist)
    pub = rospy.Publisher("/cam/compressed", CompressedImage, queue_size=10)
    ros.rosrun(
        "people_and_distance",
        "person_following",
        "people_and_distance",
        "_image_topic:=/cam/compressed",
        "_stale_timeout_s:=5.0",
        *LOCK_ARGS,
    )
    try:
        wait_for(lambda: pub.get_num_connections() > 0, 30)

        def jpeg_at(x: int) -> CompressedImage:
            data = cv2.imencode(".jpg", frame_with_person_at(x))[1].tobytes()
            return CompressedImage(format="jpeg", data=data)

        ok = lock_and_walk(pub, cmd, 560, jpeg_at)
        assert ok.angular.z < 0
        jpeg = jpeg_at(560).data
        broken = send_and_answer(pub, cmd, CompressedImage(format="jpeg", data=jpeg[:300]))
        assert (broken.linear.x, broken.angular.z) == (0.0, 0.0)
    finally:
        pub.unregister()
        cmd.close()


def test_stale_camera_gives_zero_twist_not_the_last_command(ros):
    cmd = Recorder("/cmd_vel", Twist)
    raw = rospy.Publisher("/camera/image_raw", Image, queue_size=10)
    ros.rosrun(
        "people_and_distance",
        "person_following",
        "people_and_distance",
        "_image_topic:=/camera/image_raw",
        "_stale_timeout_s:=0.3",
    )
    try:
        wait_for(lambda: raw.get_num_connections() > 0, 30)
        answer = wait_for(
            lambda: (
                [m for m in cmd.take() if m.linear.x > 0]
                or raw.publish(image_msg(frame_with_person_at(320), rospy.Time.now()))
            ),
            20,
            period_s=0.2,
        )
        assert answer
        time.sleep(1.0)  # no frames: the node must send zeros, never repeat forward
        later = cmd.take()
        assert later and all(m.linear.x == 0 and m.angular.z == 0 for m in later[-2:])
    finally:
        raw.unregister()
        cmd.close()


@pytest.mark.parametrize(
    ("arg", "name"),
    [
        ("_confidence:=nan", "confidence"),
        ("_input_size_px:=300", "input_size_px"),
        ("_model:=/nonexistent.weights", "model file not found"),
        ("_camra:=0", "~camra"),
        ("_controller:=pid", "controller"),
        ("_max_linear_accel_mps2:=-1", "max_linear_accel_mps2"),
        ("_confidence:=2", "~confidence"),  # not the tracker's internal ~high_score
        ("_threads:=-4", "~threads"),
    ],
)
def test_bad_parameter_stops_the_node_with_its_name(ros, arg, name):
    cmd = Recorder("/cmd_vel", Twist)
    try:
        proc = ros.rosrun("bad_param", "person_following", "people_and_distance", arg)
        assert proc.wait(30) != 0
        log = ros.log("bad_param")
        assert name in log and "Traceback" not in log
    finally:
        cmd.close()


def test_missing_camera_keeps_the_robot_stopped(ros, tmp_path: Path):
    cmd = Recorder("/cmd_vel", Twist)
    try:
        proc = ros.rosrun(
            "nocam",
            "person_following",
            "people_and_distance",
            "_camera:=/dev/video99",
            "_stale_timeout_s:=0.2",
        )
        msgs = wait_for(lambda: len(cmd.msgs) >= 3 and cmd.take(), 30)
        assert all(m.linear.x == 0 and m.angular.z == 0 for m in msgs)
        assert proc.poll() is None
        wait_for(lambda: "not available" in ros.log("nocam"), 10)
    finally:
        cmd.close()


def test_video_file_as_camera_is_followed_and_recordable(ros, tmp_path: Path):
    """_camera:=FILE reads frames like a webcam; they are republished, so rosbag records them."""
    video = tmp_path / "person_right.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480))
    assert writer.isOpened()
    for _ in range(40):  # 4 s of the woman in the right region
        writer.write(frame_with_person_at(560))
    writer.release()
    cmd = Recorder("/people_and_distance/cmd_stamped", TwistStamped)
    cam = Recorder("/camera/image_raw/compressed", CompressedImage)
    try:
        ros.rosrun(
            "people_and_distance",
            "person_following",
            "people_and_distance",
            f"_camera:={video}",
            "_controller:=region",
            "_target_policy:=nearest",
        )
        wait_for(lambda: len(cam.msgs) >= 5 and len(cmd.msgs) >= 5, 60)
        cmds = {m.header.stamp.to_nsec(): m.twist for m in cmd.take()}
        frames = cam.take()
        assert all(
            cmds[f.header.stamp.to_nsec()].angular.z < 0
            for f in frames
            if f.header.stamp.to_nsec() in cmds
        )  # right region: turn right
        assert sum(f.header.stamp.to_nsec() in cmds for f in frames) >= 3
        assert cv2.imdecode(np.frombuffer(frames[0].data, np.uint8), cv2.IMREAD_COLOR).shape == (
            480,
            640,
            3,
        )
    finally:
        cmd.close()
        cam.close()

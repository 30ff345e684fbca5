"""The ROS interfaces a robotics engineer expects, with real nodes and tf2's own buffer.

* TF: navbot's odom -> base_link moves as the simulated wheels turn, with /odom's stamps;
  people_and_distance's base_link -> camera_link -> optical frame is its ~camera_* params.
* Typed messages: ~people (person_following/People) in base_link, ~markers, ~target.
* `rostopic type` of every topic the chain publishes is a real message type.
"""

from __future__ import annotations

import math
import subprocess
import time

import pytest
import rosgraph
import rospy
import tf2_geometry_msgs
import tf2_ros
from conftest import RosEnv, wait_for
from geometry_msgs.msg import Point, PointStamped
from nav_msgs.msg import Odometry
from person_following.msg import People, TargetState
from person_following.ranging.learned import RANGE_CUES
from roslib.message import get_message_class
from rostools import CmdVel, MegaSim, Recorder
from sensor_msgs.msg import Image
from test_people_and_distance import LOCK_ARGS, frame_with_person_at, image_msg
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

pytestmark = pytest.mark.ros

HEIGHT_M, FORWARD_M, PITCH_DEG = 1.25, 0.12, 10.0
NODE = "/people_and_distance"


@pytest.fixture(scope="module")
def tf_buffer_module():
    """One TF listener for the module. rospy loses a subscription made right after this
    process unregistered one of the same topic (the master can hear the late
    unregisterSubscriber after the new registerSubscriber, and then tells no later
    publisher about us), so the test process keeps its subscriptions for the module."""
    buffer = tf2_ros.Buffer(rospy.Duration(30.0))
    listener = tf2_ros.TransformListener(buffer)
    yield buffer
    listener.unregister()


@pytest.fixture
def tf_buffer(tf_buffer_module):
    tf_buffer_module.clear()  # nothing of the previous test's nodes
    return tf_buffer_module


@pytest.fixture(scope="module")
def odom_and_tf():
    """/odom and /tf as they arrive, for the module (see tf_buffer_module)."""
    odom, tf = Recorder("/odom", Odometry), Recorder("/tf", TFMessage)
    yield odom, tf
    odom.close()
    tf.close()


def start_follower(ros: RosEnv, *args: str) -> rospy.Publisher:
    raw = rospy.Publisher("/camera/image_raw", Image, queue_size=10)
    ros.rosrun(
        "people_and_distance",
        "person_following",
        "people_and_distance",
        "_image_topic:=/camera/image_raw",
        "_stale_timeout_s:=5.0",
        *LOCK_ARGS,
        *args,
    )
    wait_for(lambda: raw.get_num_connections() > 0, 40)
    return raw


def test_odom_to_base_link_moves_with_the_wheels_and_carries_odom_stamps(
    ros, tf_buffer, odom_and_tf
):
    odom, tf = odom_and_tf
    link = ros.tmp / "ttyMEGA"
    MegaSim(ros, "mega_sim", link)
    t0 = time.monotonic()
    ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    cmd = CmdVel()
    try:
        wait_for(lambda: odom.since(t0), 30)
        wait_for(lambda: tf_buffer.can_transform("odom", "base_link", rospy.Time(0)), 10)
        x0 = tf_buffer.lookup_transform("odom", "base_link", rospy.Time(0)).transform.translation.x
        cmd.command = (0.3, 0.0)
        time.sleep(2.0)
        cmd.command = (0.0, 0.0)
        time.sleep(0.5)
        moved = tf_buffer.lookup_transform("odom", "base_link", rospy.Time(0))
        print(f"base_link moved {moved.transform.translation.x - x0:.3f} m in odom")
        assert moved.transform.translation.x - x0 > 0.2, "TF did not follow the wheels"
        # Each /odom message has its twin on /tf: the same stamp, frames and pose.
        sent = {
            t.header.stamp: t
            for msg in tf.since(t0)
            for t in msg.transforms
            if t.child_frame_id == "base_link"
        }
        samples = [m for m in odom.since(t0) if m.pose.pose.position.x > x0 + 0.1]
        assert len(samples) >= 10, f"{len(samples)} /odom messages while moving"
        for sample in samples:
            twin = sent.get(sample.header.stamp)
            assert twin is not None, f"no TF at the /odom stamp {sample.header.stamp}"
            assert (
                (twin.header.frame_id, twin.child_frame_id)
                == (
                    sample.header.frame_id,
                    sample.child_frame_id,
                )
                == ("odom", "base_link")
            )
            assert twin.transform.translation.x == sample.pose.pose.position.x
            assert twin.transform.rotation == sample.pose.pose.orientation
        # and tf2 gives that pose back at that stamp.
        at = tf_buffer.lookup_transform("odom", "base_link", samples[-1].header.stamp)
        assert at.transform.translation.x == pytest.approx(
            samples[-1].pose.pose.position.x, abs=1e-9
        )
    finally:
        cmd.close()


def test_no_tf_when_publish_tf_is_off(ros, tf_buffer, odom_and_tf):
    odom, tf = odom_and_tf
    link = ros.tmp / "ttyMEGA"
    MegaSim(ros, "mega_sim", link)
    t0 = time.monotonic()
    ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}", "_publish_tf:=false")
    wait_for(lambda: len(odom.since(t0)) > 20, 40)
    assert not tf_buffer.can_transform("odom", "base_link", rospy.Time(0))
    assert not [
        t for msg in tf.since(t0) for t in msg.transforms if t.child_frame_id == "base_link"
    ]


def test_camera_pose_people_and_markers_are_in_base_link(ros, tf_buffer):
    raw = start_follower(
        ros,
        f"_camera_height_m:={HEIGHT_M}",
        f"_camera_forward_m:={FORWARD_M}",
        f"_camera_pitch_deg:={PITCH_DEG}",
    )
    people = Recorder(f"{NODE}/people", People)
    markers = Recorder(f"{NODE}/markers", MarkerArray)
    try:
        body = wait_for(
            lambda: (
                tf_buffer.can_transform("base_link", "camera_link", rospy.Time(0))
                and tf_buffer.lookup_transform("base_link", "camera_link", rospy.Time(0))
            ),
            20,
        )
        t, q = body.transform.translation, body.transform.rotation
        assert (t.x, t.y, t.z) == pytest.approx((FORWARD_M, 0.0, HEIGHT_M))
        # A pitch about y alone, down positive: q = (0, sin(p/2), 0, cos(p/2)).
        half = math.radians(PITCH_DEG) / 2.0
        assert (q.x, q.y, q.z, q.w) == pytest.approx((0.0, math.sin(half), 0.0, math.cos(half)))
        # REP 103: the optical frame looks along camera_link's x (z forward, x right, y down).
        optical = tf_buffer.lookup_transform("camera_link", "camera_optical_frame", rospy.Time(0))
        for (x, y, z), want in (
            ((0, 0, 1), (1, 0, 0)),
            ((1, 0, 0), (0, -1, 0)),
            ((0, 1, 0), (0, 0, -1)),
        ):
            moved = tf2_geometry_msgs.do_transform_point(
                PointStamped(point=Point(x=x, y=y, z=z)), optical
            ).point
            assert (moved.x, moved.y, moved.z) == pytest.approx(want, abs=1e-9)
        for _ in range(6):
            raw.publish(image_msg(frame_with_person_at(320), rospy.Time.now()))
            time.sleep(0.4)
        msg = wait_for(lambda: [m for m in people.since(0) if m.people], 20)[-1]
        assert msg.header.frame_id == "base_link"
        person = msg.people[0]
        assert person.range_cue in RANGE_CUES and person.track_id >= 0
        # Her point, moved by the node's tf2: straight ahead at depth d, the ray
        # tips down by the pitch: x = forward + d cos p, z = height - d sin p.
        d, p = person.distance_m, math.radians(PITCH_DEG)
        assert person.position.x == pytest.approx(FORWARD_M + d * math.cos(p), abs=0.15)
        assert person.position.z == pytest.approx(HEIGHT_M - d * math.sin(p), abs=0.05)
        arrays = wait_for(lambda: [m for m in markers.since(0) if len(m.markers) > 1], 10)
        boxes = [m for m in arrays[-1].markers if m.ns == "people"]
        assert boxes and all(m.header.frame_id == "base_link" for m in boxes)
    finally:
        people.close()
        markers.close()
        raw.unregister()


def published_types() -> dict[str, str]:
    topics = rosgraph.Master("/pytest").getPublishedTopics("")
    return {name: kind for name, kind in topics}


def test_every_published_topic_has_a_real_type(ros):
    link = ros.tmp / "ttyMEGA"
    MegaSim(ros, "mega_sim", link)
    ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    raw = start_follower(ros)
    state = Recorder(f"{NODE}/target_state", TargetState)
    try:
        raw.publish(image_msg(frame_with_person_at(320), rospy.Time.now()))
        wait_for(lambda: state.since(0), 20)
        wait_for(lambda: "/odom" in published_types(), 20)
        types = published_types()
        expected = {
            f"{NODE}/people": "person_following/People",
            f"{NODE}/target_state": "person_following/TargetState",
            f"{NODE}/markers": "visualization_msgs/MarkerArray",
            f"{NODE}/target": "geometry_msgs/PointStamped",
            "/odom": "nav_msgs/Odometry",
            "/tf": "tf2_msgs/TFMessage",
            "/tf_static": "tf2_msgs/TFMessage",
        }
        for topic, kind in expected.items():
            assert types.get(topic) == kind, (topic, types.get(topic))
        for topic, kind in sorted(types.items()):
            out = subprocess.run(
                ["rostopic", "type", topic], env=ros.env, capture_output=True, text=True, timeout=30
            )
            assert out.stdout.strip() == kind, (topic, out.stdout, out.stderr)
            assert get_message_class(kind) is not None, f"{topic}: {kind} is no message type"
        strings = sorted(t for t, k in types.items() if k == "std_msgs/String")
        print("std_msgs/String topics left:", strings)
        assert f"{NODE}/people" not in strings and f"{NODE}/target_state" not in strings
    finally:
        state.close()
        raw.unregister()

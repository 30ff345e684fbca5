"""people_and_distance's ~max_frame_delay_s: late frames are dropped whatever the clocks.

Frames are stamped 40 s behind this host's clock (a robot whose clock is off), and the
follower still answers them; then frames held back 2 s (as a TCP buffer releases them
after a Wi-Fi outage) are dropped with a zero Twist, and fresh ones followed again.
"""

from __future__ import annotations

import time

import pytest
import rospy
from conftest import ROOT, wait_for
from geometry_msgs.msg import Twist, TwistStamped
from person_following.io.bagio import read_images
from rostools import Recorder
from sensor_msgs.msg import CompressedImage

pytestmark = pytest.mark.ros
CLOCK_OFFSET_S = -40.0
PERIOD_S = 0.1


def forward_jpeg() -> bytes:
    """A regions.bag frame with one person in the middle at 2 m: Table 1 says forward."""
    for image in read_images(ROOT / "bags" / "regions.bag"):
        people = (image.truth or {}).get("people", [])
        if len(people) == 1 and people[0]["region"] == "middle":
            if 1.5 < people[0]["distance_m"] < 3.0:
                return bytes(image.msg.data)
    raise AssertionError("regions.bag has no middle-region frame")


def test_late_frames_are_dropped_with_a_zero_twist_whatever_the_clock_offset(ros):
    data = forward_jpeg()
    pub = rospy.Publisher("/cam/compressed", CompressedImage, queue_size=10)
    answers = Recorder("/people_and_distance/cmd_stamped", TwistStamped)
    cmd = Recorder("/cmd_vel", Twist)
    ros.rosrun(
        "people_and_distance",
        "person_following",
        "people_and_distance",
        "_image_topic:=/cam/compressed",
        "_controller:=region",
        "_target_policy:=nearest",
        "_max_frame_delay_s:=0.3",
        "_stale_timeout_s:=5.0",
    )

    def send(lag_s: float = 0.0) -> rospy.Time:
        msg = CompressedImage(format="jpeg", data=data)
        msg.header.stamp = rospy.Time.now() + rospy.Duration(CLOCK_OFFSET_S - lag_s)
        pub.publish(msg)
        return msg.header.stamp

    def answered(count: int, lag_s: float = 0.0, period_s: float = PERIOD_S) -> list:
        """Send ``count`` frames ``lag_s`` late, one per period; the answers to them."""
        sent = set()
        for _ in range(count):
            sent.add(send(lag_s))
            time.sleep(period_s)
        time.sleep(0.5)
        return [m for m in answers.take() if m.header.stamp in sent]

    try:
        wait_for(lambda: pub.get_num_connections() > 0, 30)
        # The model loads: keep sending until the first answer.
        wait_for(lambda: answers.msgs or send() is None, 90, period_s=PERIOD_S)
        # The 40 s offset does not matter. (A loaded machine answers fewer than all: the
        # node drops what arrives while it is busy, never queues it.)
        fresh = answered(20)
        assert len(fresh) >= 5 and all(m.twist.linear.x > 0 for m in fresh)
        cmd.take()
        # Frames 2 s old, one by one: the node's mailbox merges only those that come while
        # it is still busy with the last fresh frame (a loaded machine: several 100 ms).
        assert not answered(5, lag_s=2.0, period_s=0.3)
        zeros = cmd.take()
        assert len(zeros) >= 2 and all(m.linear.x == 0 and m.angular.z == 0 for m in zeros)
        assert "late frame dropped" in ros.log("people_and_distance")
        back = answered(10)
        assert len(back) >= 3 and all(m.twist.linear.x > 0 for m in back)
    finally:
        pub.unregister()
        answers.close()
        cmd.close()

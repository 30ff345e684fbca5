"""What the people_and_distance node publishes: /cmd_vel through the operator's arbiter,
``~cmd_stamped`` (the follower's own decision, stamped with its frame), ``~target``,
``~target_state``, ``~people``, ``~markers`` and ``~annotated``, and the log lines that say
when the command or the target's state changes. The node (node.py) decides; this publishes.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import rospy
from geometry_msgs.msg import PointStamped, Twist, TwistStamped
from robot_common.ratelog import RateLimitedLog, reason_of
from sensor_msgs.msg import Image
from visualization_msgs.msg import MarkerArray

from person_following.control.arbitration import Arbiter
from person_following.control.command import STOP, Command
from person_following.control.regions import RegionConfig
from person_following.msg import People, TargetState
from person_following.ranging.distance import Calibration

from . import messages
from .annotate import annotate
from .pipeline import FrameResult, Person


def twist(cmd: Command) -> Twist:
    msg = Twist()
    msg.linear.x = cmd.linear_mps
    msg.angular.z = cmd.angular_rps
    return msg


class Outputs:
    """The node's publishers; ``in_base`` moves a person's point to ~base_frame (tf2)."""

    def __init__(
        self,
        p: dict,
        arbiter: Arbiter,
        calibration: Calibration,
        in_base: Callable[[Person], PointStamped],
        faults: RateLimitedLog,
    ) -> None:
        self.p = p
        self.arbiter = arbiter
        self.calibration = calibration
        self.in_base = in_base
        self.faults = faults
        self.cmd_pub = rospy.Publisher("/cmd_vel", Twist, queue_size=1)
        self.target_pub = rospy.Publisher("~target", PointStamped, queue_size=1)
        self.state_pub = rospy.Publisher("~target_state", TargetState, queue_size=10)
        self.people_pub = rospy.Publisher("~people", People, queue_size=1)
        self.markers_pub = rospy.Publisher("~markers", MarkerArray, queue_size=1)
        # The same command stamped with its frame's stamp, so a replay pairs each
        # answer with its frame (and latency is measurable); /cmd_vel stays a plain Twist.
        self.cmd_stamped_pub = rospy.Publisher("~cmd_stamped", TwistStamped, queue_size=10)
        self.annotated_pub = rospy.Publisher("~annotated", Image, queue_size=1)
        self._last_state = ("", -1)
        self._last_label = ""

    def stop_now(self) -> None:
        """A zero Twist on /cmd_vel now, not at the next frame (an e-stop, shutdown)."""
        self.cmd_pub.publish(twist(STOP))

    def drive(self, cmd: Command) -> None:
        """``cmd`` on /cmd_vel as it is (the operator's manual driving, not frame-paced)."""
        self.cmd_pub.publish(twist(cmd))

    def command(self, cmd: Command, stamp: rospy.Time | None) -> None:
        # /cmd_vel carries the arbitrated command; ~cmd_stamped the follower's own decision
        # for this frame (the same while no operator intervenes). The stamped one goes first:
        # navbot's ~frame_stamp_topic gate judges the /cmd_vel after it by its frame's age.
        if stamp is not None:
            msg = TwistStamped(twist=twist(cmd))
            msg.header.stamp = stamp
            msg.header.frame_id = self.p["base_frame"]
            self.cmd_stamped_pub.publish(msg)
        self.cmd_pub.publish(twist(self.arbiter.select(cmd, time.monotonic()).command))

    def people(self, result: FrameResult, stamp: rospy.Time) -> None:
        """~target, ~people and ~markers, in ~base_frame (each only while someone listens,
        but ~target, which the operator station's distance readout follows)."""
        base = self.p["base_frame"]
        want_people = self.people_pub.get_num_connections() > 0
        want_markers = self.markers_pub.get_num_connections() > 0
        if result.target is None and not (want_people or want_markers):
            return
        people = []
        for person in result.people:
            point = self.in_base(person)
            is_target = person is result.target
            if is_target:
                point.header.stamp = stamp
                self.target_pub.publish(point)
            people.append(messages.person_msg(person, point.point, is_target))
        if want_people:
            msg = People(people=people)
            msg.header.stamp, msg.header.frame_id = stamp, base
            self.people_pub.publish(msg)
        if want_markers:
            markers = messages.person_markers(
                people,
                self.calibration.person_width_m,
                self.p["safety_person_height_m"],
                self.p["marker_lifetime_s"],
            )
            for m in markers:
                m.header.stamp, m.header.frame_id = stamp, base
            self.markers_pub.publish(MarkerArray(markers=markers))

    def target_state(self, result: FrameResult, stamp: rospy.Time) -> None:
        state = messages.target_state(result)
        state.header.stamp, state.header.frame_id = stamp, self.p["base_frame"]
        self.state_pub.publish(state)
        if (result.target_state, result.target_id) != self._last_state:
            rospy.loginfo(
                "people_and_distance: target %d %s", result.target_id, result.target_state
            )
            self._last_state = (result.target_state, result.target_id)

    def stop(self, why: str, stamp: rospy.Time | None = None) -> None:
        """A zero Twist, and at most one line per reason every 5 s: each kind of bad frame
        is its own reason, whatever sizes its message quotes."""
        self.command(STOP, stamp)
        self.faults(reason_of(why), f"people_and_distance: stopping: {why}")
        self._last_label = "stop"

    def wants_annotated(self) -> bool:
        return self.annotated_pub.get_num_connections() > 0

    def annotated(
        self,
        frame: np.ndarray,
        result: FrameResult,
        regions: RegionConfig,
        counts: str,
        stamp: rospy.Time,
    ) -> None:
        """``frame`` drawn (annotate.py) with ``result``, the regions and ``counts``."""
        img = annotate(frame, result, regions, counts)
        msg = Image(
            height=img.shape[0],
            width=img.shape[1],
            encoding="bgr8",
            is_bigendian=0,
            step=img.shape[1] * 3,
            data=img.tobytes(),
        )
        msg.header.stamp = stamp
        msg.header.frame_id = self.p["camera_optical_frame"]
        self.annotated_pub.publish(msg)

    def log_change(self, result: FrameResult) -> None:
        label = result.command.label
        if label != self._last_label:
            who = (
                f"person at {result.target.distance_m:.2f} m, {result.target.region}"
                if result.target
                else "no person"
            )
            rospy.loginfo("people_and_distance: %s -> %s", who, label)
            self._last_label = label

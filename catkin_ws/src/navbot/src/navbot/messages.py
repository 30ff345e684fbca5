"""What navbot does to ROS messages, without a master: /cmd_vel sanitised, a parameter as
rosserial's arrays, a pose as /odom and /odom as its TF, a device's log level as rospy's."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import rospy
from geometry_msgs.msg import TransformStamped, Twist
from nav_msgs.msg import Odometry as OdometryMsg

from navbot.odometry import Pose2D
from navbot.protocol import LOG_ERROR, LOG_FATAL, LOG_INFO, LOG_WARN


def is_finite_twist(msg: Twist) -> bool:
    """True when all six components are finite numbers."""
    vectors = (msg.linear, msg.angular)
    return all(math.isfinite(getattr(v, axis)) for v in vectors for axis in "xyz")


def clamp_twist(msg: Twist, max_linear_mps: float, max_angular_rps: float) -> Twist:
    """A copy of ``msg`` with every linear component within +-max_linear_mps (m/s) and every
    angular one within +-max_angular_rps (rad/s)."""
    out = Twist()
    for axis in "xyz":
        lin = getattr(msg.linear, axis)
        ang = getattr(msg.angular, axis)
        setattr(out.linear, axis, min(max(lin, -max_linear_mps), max_linear_mps))
        setattr(out.angular, axis, min(max(ang, -max_angular_rps), max_angular_rps))
    return out


def param_response(value: Any) -> tuple[tuple, tuple, tuple] | None:
    """A ROS parameter as rosserial's RequestParamResponse arrays, or None if unsupported."""
    items = value if isinstance(value, list) else [value]
    if items and all(isinstance(v, bool | int) for v in items):
        return tuple(int(v) for v in items), (), ()
    if items and all(isinstance(v, int | float) and not isinstance(v, bool) for v in items):
        return (), tuple(float(v) for v in items), ()
    if items and all(isinstance(v, str) for v in items):
        return (), (), tuple(items)
    return None


def odom_transform(odom: OdometryMsg) -> TransformStamped:
    """The TF of an /odom message: its frame -> its child frame, its pose, its stamp."""
    out = TransformStamped()
    out.header = odom.header
    out.child_frame_id = odom.child_frame_id
    position = odom.pose.pose.position
    out.transform.translation.x = position.x
    out.transform.translation.y = position.y
    out.transform.translation.z = position.z
    out.transform.rotation = odom.pose.pose.orientation
    return out


def odom_message(pose: Pose2D, stamp: rospy.Time, odom_frame: str, base_frame: str) -> OdometryMsg:
    """The /odom message of ``pose`` (planar: yaw about z) at ``stamp``."""
    odom = OdometryMsg()
    odom.header.stamp = stamp
    odom.header.frame_id = odom_frame
    odom.child_frame_id = base_frame
    odom.pose.pose.position.x = pose.x_m
    odom.pose.pose.position.y = pose.y_m
    odom.pose.pose.orientation.z = math.sin(pose.yaw_rad / 2.0)
    odom.pose.pose.orientation.w = math.cos(pose.yaw_rad / 2.0)
    odom.twist.twist.linear.x = pose.v_mps
    odom.twist.twist.angular.z = pose.w_rps
    return odom


def device_logger(level: int) -> Callable[[str], None]:
    """rospy's log function for a rosserial log level (below INFO: debug)."""
    if level >= LOG_FATAL:
        return rospy.logfatal
    if level >= LOG_ERROR:
        return rospy.logerr
    return {LOG_WARN: rospy.logwarn, LOG_INFO: rospy.loginfo}.get(level, rospy.logdebug)

"""Where the camera sits on the robot, as the two static transforms TF carries. No rospy.

``base_link -> camera_link`` (lens height, forward offset, pitch) and ``camera_link ->
camera_optical_frame`` (REP 103: the optical frame has z forward, x right, y down). The
rotations come from PyKDL (the kinematics library tf2 is built on), not by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import PyKDL
from geometry_msgs.msg import Quaternion, TransformStamped

OPTICAL_RPY = (-math.pi / 2.0, 0.0, -math.pi / 2.0)
"""camera_link -> optical frame (REP 103: x forward, z up -> z forward, y down)."""


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits on the robot (the ~camera_* parameters)."""

    base_frame: str
    camera_frame: str
    optical_frame: str
    height_m: float  # lens above the floor (base_link is on the floor below the wheel axle)
    forward_m: float  # lens ahead of the wheel axle
    pitch_deg: float  # optical axis below the horizontal, positive down


def quaternion(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quaternion:
    """A geometry_msgs/Quaternion of fixed-axis roll, pitch, yaw (rad)."""
    x, y, z, w = PyKDL.Rotation.RPY(roll_rad, pitch_rad, yaw_rad).GetQuaternion()
    return Quaternion(x=x, y=y, z=z, w=w)


def camera_transforms(mount: CameraMount) -> list[TransformStamped]:
    """[base -> camera_link, camera_link -> optical frame], unstamped (static)."""
    body = TransformStamped()
    body.header.frame_id = mount.base_frame
    body.child_frame_id = mount.camera_frame
    body.transform.translation.x = mount.forward_m
    body.transform.translation.z = mount.height_m
    # A positive rotation about y tips the x axis down: pitch down is positive.
    body.transform.rotation = quaternion(0.0, math.radians(mount.pitch_deg), 0.0)
    optical = TransformStamped()
    optical.header.frame_id = mount.camera_frame
    optical.child_frame_id = mount.optical_frame
    optical.transform.rotation = quaternion(*OPTICAL_RPY)
    return [body, optical]

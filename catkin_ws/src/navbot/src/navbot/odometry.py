"""Differential-drive dead reckoning from measured wheel speeds. Pure: no ROS, no clock."""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_common.limits import plausible_speed, speed_bound_mps


@dataclass(frozen=True)
class Pose2D:
    """Planar pose and body velocity in the odometry frame."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    """Heading, wrapped to (-pi, pi]."""
    v_mps: float = 0.0
    """Forward speed of the wheel-axle midpoint."""
    w_rps: float = 0.0
    """Yaw rate, counter-clockwise positive."""


def body_velocity(left_mps: float, right_mps: float, track_width_m: float) -> tuple[float, float]:
    """(forward speed m/s, yaw rate rad/s) of a differential drive from its wheel speeds."""
    return (left_mps + right_mps) / 2.0, (right_mps - left_mps) / track_width_m


def wrap_angle(angle_rad: float) -> float:
    """``angle_rad`` wrapped to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


def integrate(
    pose: Pose2D, left_mps: float, right_mps: float, dt_s: float, track_width_m: float
) -> Pose2D:
    """Advance ``pose`` by ``dt_s`` seconds of constant wheel speeds (exact arc, not Euler).

    Wheel speeds are m/s at the wheel rim, positive forward; ``track_width_m`` is the distance
    between the two wheel contact points. A non-positive ``dt_s`` only updates the velocities.
    """
    v, w = body_velocity(left_mps, right_mps, track_width_m)
    if dt_s <= 0.0:
        return Pose2D(pose.x_m, pose.y_m, pose.yaw_rad, v, w)
    dyaw = w * dt_s
    if abs(dyaw) < 1e-9:
        # Straight segment: the arc formula below divides by w.
        dx = v * dt_s * math.cos(pose.yaw_rad)
        dy = v * dt_s * math.sin(pose.yaw_rad)
    else:
        radius_m = v / w
        dx = radius_m * (math.sin(pose.yaw_rad + dyaw) - math.sin(pose.yaw_rad))
        dy = -radius_m * (math.cos(pose.yaw_rad + dyaw) - math.cos(pose.yaw_rad))
    return Pose2D(pose.x_m + dx, pose.y_m + dy, wrap_angle(pose.yaw_rad + dyaw), v, w)


class Odometry:
    """Running pose from a stream of wheel-speed samples.

    ``max_dt_s`` bounds one step: a sample after a longer gap (a reconnect, a stall) only
    updates the velocities, since nothing is known about the motion during the gap.
    """

    def __init__(self, track_width_m: float, max_dt_s: float = 0.5) -> None:
        if not (math.isfinite(track_width_m) and track_width_m > 0.0):
            raise ValueError(f"track_width_m must be a positive number, got {track_width_m}")
        self.track_width_m = track_width_m
        self.max_dt_s = max_dt_s
        self.pose = Pose2D()

    def update(self, left_mps: float, right_mps: float, dt_s: float) -> Pose2D:
        """Add one sample (wheel speeds m/s held for ``dt_s`` s); returns the new pose."""
        if not (math.isfinite(left_mps) and math.isfinite(right_mps) and math.isfinite(dt_s)):
            return self.pose
        step_s = dt_s if 0.0 < dt_s <= self.max_dt_s else 0.0
        self.pose = integrate(self.pose, left_mps, right_mps, step_s, self.track_width_m)
        return self.pose

    def reset(self) -> None:
        """Back to the origin, at rest."""
        self.pose = Pose2D()


class WheelOdometry:
    """Odometry from the device's timestamped wheel-speed samples, dropping impossible ones.

    Each sample holds until the next one. The device's own stamps give the interval without
    serial and scheduling jitter; the arrival interval is the fallback (an unstamped device,
    or a stamp that jumped). A step is never longer than ``max_dt_s``, and a sample with a
    non-finite or impossible speed is dropped and counted, so the pose stays finite and moves
    at most ``bound_mps * max_dt_s`` per sample.
    """

    def __init__(self, track_width_m: float, max_wheel_speed_mps: float, max_dt_s: float) -> None:
        self.odometry = Odometry(track_width_m, max_dt_s)
        self.bound_mps = speed_bound_mps(max_wheel_speed_mps)
        self.max_dt_s = max_dt_s
        self.rejected = 0
        """Samples dropped as impossible."""
        self._last_arrival_s: float | None = None
        self._last_stamp_s: float | None = None

    def add(
        self, left_mps: float, right_mps: float, stamp_s: float, arrival_s: float
    ) -> Pose2D | None:
        """One sample (wheel speeds m/s, device stamp s or 0, monotonic arrival s).

        Returns the new pose, or None when the sample was dropped.
        """
        if not (
            plausible_speed(left_mps, self.bound_mps) and plausible_speed(right_mps, self.bound_mps)
        ):
            self.rejected += 1
            return None
        stamped = math.isfinite(stamp_s) and stamp_s > 0.0
        last_stamp = self._last_stamp_s
        if stamped and last_stamp is not None and 0.0 < stamp_s - last_stamp <= self.max_dt_s:
            dt_s = stamp_s - last_stamp
        elif self._last_arrival_s is not None:
            dt_s = arrival_s - self._last_arrival_s
        else:
            dt_s = 0.0
        self._last_arrival_s = arrival_s
        self._last_stamp_s = stamp_s if stamped else None
        return self.odometry.update(left_mps, right_mps, dt_s)

"""Held keys to a velocity, with limits and a robot-side dead-man (ROS-free).

As teleop_twist_keyboard: a key held is a velocity, key up is zero. The page repeats
the held axes every ~50 ms; :meth:`Teleop.command` gives zero once nothing has come
for ``timeout_s``, whatever the page believes.
"""

from __future__ import annotations

import math


class Teleop:
    def __init__(self, max_linear_mps: float, max_angular_rps: float, timeout_s: float) -> None:
        self.max_linear_mps = max_linear_mps
        self.max_angular_rps = max_angular_rps
        self.timeout_s = timeout_s
        self._axes = (0.0, 0.0)
        self._heard_s = -math.inf
        self._was_moving = False

    def hold(self, linear_axis: float, angular_axis: float, now_s: float) -> None:
        """Axes in [-1, 1] (forward, left positive), clipped; heard at ``now_s`` (s)."""
        self._axes = (_clip(linear_axis), _clip(angular_axis))
        self._heard_s = now_s

    def release(self) -> None:
        """Keys up, or the page left: zero from now on."""
        self._axes = (0.0, 0.0)

    def fresh(self, now_s: float) -> bool:
        return 0.0 <= now_s - self._heard_s <= self.timeout_s

    def command(self, now_s: float) -> tuple[float, float]:
        """(linear m/s, angular rad/s) to send now: zero when released or timed out."""
        if not self.fresh(now_s):
            return 0.0, 0.0
        lin, ang = self._axes
        return lin * self.max_linear_mps, ang * self.max_angular_rps

    def tick(self, now_s: float) -> tuple[float, float] | None:
        """What to publish this period: the command while moving, one zero when the motion
        ends (so the follower's arbiter hears it at once), then None (quiet)."""
        cmd = self.command(now_s)
        moving = cmd != (0.0, 0.0)
        if moving or self._was_moving:
            self._was_moving = moving
            return cmd
        return None


def _clip(axis: float) -> float:
    return max(-1.0, min(1.0, float(axis)))

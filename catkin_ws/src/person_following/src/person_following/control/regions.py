"""The paper's controller (section 2.4, Table 1):

    region   distance d*        command
    left     any                turn left   (angular.z > 0)
    right    any                turn right  (angular.z < 0)
    middle   d* <= 1 m          backward
    middle   1 < d* <= 5 m      forward
    middle   d* > 5 m           stop

The paper's code sends 2 m/s and 4 rad/s; an indoor telepresence robot next
to people should not, so the default speeds here are 0.3 m/s and 0.5 rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from person_following.control.command import (
    LEFT,
    MIDDLE,
    RIGHT,
    STOP,
    Command,
    check,
)


@dataclass(frozen=True)
class RegionConfig:
    """Table 1's thresholds and the speeds it commands."""

    image_width_px: int = 640
    left_bound_px: float = 200.0  # x < left_bound: left region (the paper's code: 200 of 640)
    right_bound_px: float = 440.0  # x > right_bound: right region (the paper's code: width - 200)
    backward_below_m: float = 1.0  # middle and d* <= this: back up
    forward_up_to_m: float = 5.0  # middle and d* in (backward_below, this]: go forward
    linear_speed_mps: float = 0.3
    angular_speed_rps: float = 0.5

    def __post_init__(self) -> None:
        check("image_width_px", self.image_width_px, 16, 8192)
        check("left_bound_px", self.left_bound_px, 0, self.image_width_px)
        check("right_bound_px", self.right_bound_px, self.left_bound_px, self.image_width_px)
        check("backward_below_m", self.backward_below_m, 0.0, 100.0)
        check("forward_up_to_m", self.forward_up_to_m, self.backward_below_m, 100.0)
        check("linear_speed_mps", self.linear_speed_mps, 0.0, 2.0)
        check("angular_speed_rps", self.angular_speed_rps, 0.0, 4.0)


class RegionController:
    """The paper's bang-bang region controller."""

    def __init__(self, cfg: RegionConfig | None = None) -> None:
        self.cfg = cfg or RegionConfig()

    def region(self, center_x_px: float) -> str:
        """Which of the three regions a box centre (px) falls in."""
        if center_x_px < self.cfg.left_bound_px:
            return LEFT
        if center_x_px > self.cfg.right_bound_px:
            return RIGHT
        return MIDDLE

    def reset(self) -> None:
        """Nothing to forget: Table 1 has no memory (the same interface as the others)."""

    def limit(self, want: Command, dt_s: float | None) -> Command:
        """Table 1 has no acceleration limits; ``want`` as is."""
        return want

    def applied(self, sent: Command) -> None:
        """Nothing to remember (the same interface as the others)."""

    def command(
        self,
        center_x_px: float,
        distance_m: float,
        dt_s: float | None = None,
        target_speed_mps: float = math.nan,
    ) -> Command:
        """Table 1 for a person whose box centre is at ``center_x_px`` at ``distance_m``.

        dt_s and target_speed_mps are the controllers' common interface; Table 1 uses neither.
        """
        if not (math.isfinite(center_x_px) and math.isfinite(distance_m)):
            return STOP
        region = self.region(center_x_px)
        if region == LEFT:
            return Command(0.0, self.cfg.angular_speed_rps, "left")
        if region == RIGHT:
            return Command(0.0, -self.cfg.angular_speed_rps, "right")
        if distance_m <= self.cfg.backward_below_m:
            return Command(-self.cfg.linear_speed_mps, 0.0, "backward")
        if distance_m <= self.cfg.forward_up_to_m:
            return Command(self.cfg.linear_speed_mps, 0.0, "forward")
        return STOP

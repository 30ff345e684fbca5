"""ProportionalController: a smooth, limited follower (our addition to the paper).

ProportionalController keeps a set distance and turns in proportion to the
bearing, within speed and acceleration limits; the acceleration limits apply to
speeding up only, so a stop (target lost, bad frame) is always immediate.

A proportional term alone keeps pace with a walking target only by lagging: at v m/s
it needs an error of v / gain (plus the deadband). So the target's own speed along the
camera axis, when known, is fed forward: the robot drives at her speed and the
proportional term only corrects the distance. The feed-forward is never negative (a
target walking toward the robot is backed away from by the proportional term alone,
within max_reverse_mps) and fades out as she comes nearer than the set distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from person_following.control.command import (
    STOP,
    Command,
    check,
    label,
)


@dataclass(frozen=True)
class ProportionalConfig:
    """A smooth follower: keep ``follow_distance_m``, turn in proportion to the bearing.

    bearing (rad) = atan((image centre - box centre x) / focal length), left positive.
    Forward speed fades to zero as |bearing| reaches ``turn_in_place_rad``, so the robot
    turns toward a person at the image edge before driving at them.
    """

    image_width_px: int = 640
    focal_length_px: float = 600.0
    follow_distance_m: float = 1.5
    distance_deadband_m: float = 0.1  # within this of the set distance: no linear speed
    max_follow_distance_m: float = 5.0  # beyond this (the paper's 5 m) do not drive forward
    linear_gain_per_s: float = 0.6  # m/s per m of distance error
    angular_gain_per_s: float = 1.5  # rad/s per rad of bearing
    bearing_deadband_rad: float = 0.03
    turn_in_place_rad: float = 0.5
    max_linear_mps: float = 0.5
    max_reverse_mps: float = 0.2
    max_angular_rps: float = 0.8
    max_linear_accel_mps2: float = 0.5
    max_angular_accel_rps2: float = 2.0
    max_dt_s: float = 0.5  # a longer gap between frames counts as this (no big jumps)
    feedforward_gain: float = 1.0  # share of the target's speed fed forward (0 = none)
    feedforward_fade_m: float = 0.3  # it fades to 0 as she comes this much inside the set distance
    moving_speed_mps: float = 0.1  # the target walks faster than this: ...
    moving_deadband_m: float = 0.02  # ... this deadband instead of distance_deadband_m

    def __post_init__(self) -> None:
        check("image_width_px", self.image_width_px, 16, 8192)
        check("focal_length_px", self.focal_length_px, 1.0, 1e5)
        check("follow_distance_m", self.follow_distance_m, 0.3, 10.0)
        check("distance_deadband_m", self.distance_deadband_m, 0.0, 2.0)
        check("feedforward_gain", self.feedforward_gain, 0.0, 1.5)
        check("feedforward_fade_m", self.feedforward_fade_m, 0.01, self.follow_distance_m)
        check("moving_speed_mps", self.moving_speed_mps, 0.0, 2.0)
        check("moving_deadband_m", self.moving_deadband_m, 0.0, self.distance_deadband_m)
        check("max_follow_distance_m", self.max_follow_distance_m, self.follow_distance_m, 100.0)
        check("linear_gain_per_s", self.linear_gain_per_s, 0.0, 10.0)
        check("angular_gain_per_s", self.angular_gain_per_s, 0.0, 20.0)
        check("bearing_deadband_rad", self.bearing_deadband_rad, 0.0, 0.5)
        check("turn_in_place_rad", self.turn_in_place_rad, 0.01, math.pi)
        check("max_linear_mps", self.max_linear_mps, 0.0, 2.0)
        check("max_reverse_mps", self.max_reverse_mps, 0.0, 2.0)
        check("max_angular_rps", self.max_angular_rps, 0.0, 4.0)
        check("max_linear_accel_mps2", self.max_linear_accel_mps2, 1e-3, 20.0)
        check("max_angular_accel_rps2", self.max_angular_accel_rps2, 1e-3, 50.0)
        check("max_dt_s", self.max_dt_s, 1e-3, 5.0)


def _ramp(want: float, prev: float, max_step: float) -> float:
    """``want`` reached from ``prev`` by at most ``max_step`` of speeding up.

    Slowing down is never limited: braking, like stopping, must not wait. A change of
    direction brakes to zero at once, then speeds up the other way.
    """
    if want * prev < 0:
        prev = 0.0
    if abs(want) <= abs(prev):
        return want
    return prev + max(-max_step, min(max_step, want - prev))


class ProportionalController:
    """Proportional distance and bearing control with speed and acceleration limits.

    Stateful only in the last command (for the acceleration limits); reset() forgets it,
    which the caller does whenever it stops the robot for any reason.
    """

    def __init__(self, cfg: ProportionalConfig | None = None) -> None:
        self.cfg = cfg or ProportionalConfig()
        self._last = STOP

    def reset(self) -> None:
        self._last = STOP

    def bearing_rad(self, center_x_px: float) -> float:
        """Angle of a box centre (px) off the optical axis, left positive."""
        return math.atan2(self.cfg.image_width_px / 2.0 - center_x_px, self.cfg.focal_length_px)

    def feedforward_mps(self, distance_m: float, target_speed_mps: float) -> float:
        """The forward speed (m/s) fed forward for a target at ``distance_m`` (m) walking
        away at ``target_speed_mps`` (m/s; NaN = not known: none), in [0, max_linear_mps]."""
        cfg = self.cfg
        if not (math.isfinite(target_speed_mps) and math.isfinite(distance_m)):
            return 0.0
        inside_m = cfg.follow_distance_m - distance_m
        fade = max(0.0, min(1.0, 1.0 - inside_m / cfg.feedforward_fade_m))
        ff = cfg.feedforward_gain * target_speed_mps * fade
        return max(0.0, min(cfg.max_linear_mps, ff))

    def desired(
        self, center_x_px: float, distance_m: float, target_speed_mps: float = math.nan
    ) -> Command:
        """The unlimited-acceleration command for a person at ``center_x_px`` (px),
        ``distance_m`` (m), walking away at ``target_speed_mps`` (m/s, NaN = not known)."""
        cfg = self.cfg
        if not (math.isfinite(center_x_px) and math.isfinite(distance_m)):
            return STOP
        bearing = self.bearing_rad(center_x_px)
        angular = 0.0
        if abs(bearing) > cfg.bearing_deadband_rad:
            angular = cfg.angular_gain_per_s * bearing
        angular = max(-cfg.max_angular_rps, min(cfg.max_angular_rps, angular))
        error_m = distance_m - cfg.follow_distance_m
        # A deadband keeps a standing robot from hunting; behind a walking target it
        # would be a steady lag, so it shrinks while she walks.
        walking = math.isfinite(target_speed_mps) and abs(target_speed_mps) > cfg.moving_speed_mps
        deadband_m = cfg.moving_deadband_m if walking else cfg.distance_deadband_m
        linear = self.feedforward_mps(distance_m, target_speed_mps)
        if abs(error_m) > deadband_m:
            linear += cfg.linear_gain_per_s * error_m
        if distance_m > cfg.max_follow_distance_m:
            linear = min(linear, 0.0)
        linear *= max(0.0, 1.0 - abs(bearing) / cfg.turn_in_place_rad)
        linear = max(-cfg.max_reverse_mps, min(cfg.max_linear_mps, linear))
        return Command(linear, angular, label(linear, angular))

    def limit(self, want: Command, dt_s: float | None) -> Command:
        """``want`` with the acceleration limits applied over ``dt_s`` (s) since the last
        command (None = unknown: one max_dt_s). A stop is passed at once and resets."""
        if want.is_stop:
            self._last = STOP
            return want
        dt = self.cfg.max_dt_s if dt_s is None else max(0.0, min(dt_s, self.cfg.max_dt_s))
        linear = _ramp(want.linear_mps, self._last.linear_mps, self.cfg.max_linear_accel_mps2 * dt)
        angular = _ramp(
            want.angular_rps, self._last.angular_rps, self.cfg.max_angular_accel_rps2 * dt
        )
        self._last = Command(linear, angular, label(linear, angular))
        return self._last

    def applied(self, sent: Command) -> None:
        """What was sent after this controller's command was cut (the safety check):
        speeding up again starts from it, not from what was asked."""
        self._last = sent

    def command(
        self,
        center_x_px: float,
        distance_m: float,
        dt_s: float | None = None,
        target_speed_mps: float = math.nan,
    ) -> Command:
        """Limited command toward a person at ``center_x_px`` (px), ``distance_m`` (m),
        walking away at ``target_speed_mps`` (m/s, NaN = not known: no feed-forward)."""
        return self.limit(self.desired(center_x_px, distance_m, target_speed_mps), dt_s)

"""Velocity commands from the followed person's position and distance.

RegionController is the paper's controller (section 2.4, Table 1):

    region   distance d*        command
    left     any                turn left   (angular.z > 0)
    right    any                turn right  (angular.z < 0)
    middle   d* <= 1 m          backward
    middle   1 < d* <= 5 m      forward
    middle   d* > 5 m           stop

The paper's code sends 2 m/s and 4 rad/s; an indoor telepresence robot next
to people should not, so the default speeds here are 0.3 m/s and 0.5 rad/s.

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
from collections import deque
from collections.abc import Collection
from dataclasses import dataclass

from navbot import checks

from .boxes import BOTTOM_CUT_PX, cut_by_side

LEFT, MIDDLE, RIGHT = "left", "middle", "right"


class ControlError(ValueError):
    """A controller parameter is out of range."""


@dataclass(frozen=True)
class Command:
    """A velocity command: linear.x (m/s, forward positive), angular.z (rad/s, left positive)."""

    linear_mps: float
    angular_rps: float
    label: str  # forward | backward | stop | left | right
    safety: str = ""  # "" | "slow" | "stop": cut by the safety check (safe_command)

    @property
    def is_stop(self) -> bool:
        return self.linear_mps == 0.0 and self.angular_rps == 0.0


STOP = Command(0.0, 0.0, "stop")


def _check(name: str, value: float, low: float, high: float) -> float:
    return checks.number(name, value, low, high, ControlError)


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
        _check("image_width_px", self.image_width_px, 16, 8192)
        _check("left_bound_px", self.left_bound_px, 0, self.image_width_px)
        _check("right_bound_px", self.right_bound_px, self.left_bound_px, self.image_width_px)
        _check("backward_below_m", self.backward_below_m, 0.0, 100.0)
        _check("forward_up_to_m", self.forward_up_to_m, self.backward_below_m, 100.0)
        _check("linear_speed_mps", self.linear_speed_mps, 0.0, 2.0)
        _check("angular_speed_rps", self.angular_speed_rps, 0.0, 4.0)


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
        _check("image_width_px", self.image_width_px, 16, 8192)
        _check("focal_length_px", self.focal_length_px, 1.0, 1e5)
        _check("follow_distance_m", self.follow_distance_m, 0.3, 10.0)
        _check("distance_deadband_m", self.distance_deadband_m, 0.0, 2.0)
        _check("feedforward_gain", self.feedforward_gain, 0.0, 1.5)
        _check("feedforward_fade_m", self.feedforward_fade_m, 0.01, self.follow_distance_m)
        _check("moving_speed_mps", self.moving_speed_mps, 0.0, 2.0)
        _check("moving_deadband_m", self.moving_deadband_m, 0.0, self.distance_deadband_m)
        _check("max_follow_distance_m", self.max_follow_distance_m, self.follow_distance_m, 100.0)
        _check("linear_gain_per_s", self.linear_gain_per_s, 0.0, 10.0)
        _check("angular_gain_per_s", self.angular_gain_per_s, 0.0, 20.0)
        _check("bearing_deadband_rad", self.bearing_deadband_rad, 0.0, 0.5)
        _check("turn_in_place_rad", self.turn_in_place_rad, 0.01, math.pi)
        _check("max_linear_mps", self.max_linear_mps, 0.0, 2.0)
        _check("max_reverse_mps", self.max_reverse_mps, 0.0, 2.0)
        _check("max_angular_rps", self.max_angular_rps, 0.0, 4.0)
        _check("max_linear_accel_mps2", self.max_linear_accel_mps2, 1e-3, 20.0)
        _check("max_angular_accel_rps2", self.max_angular_accel_rps2, 1e-3, 50.0)
        _check("max_dt_s", self.max_dt_s, 1e-3, 5.0)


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


def _label(linear_mps: float, angular_rps: float) -> str:
    parts = []
    if linear_mps:
        parts.append("forward" if linear_mps > 0 else "backward")
    if angular_rps:
        parts.append("left" if angular_rps > 0 else "right")
    return "-".join(parts) or "stop"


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
        return Command(linear, angular, _label(linear, angular))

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
        self._last = Command(linear, angular, _label(linear, angular))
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


@dataclass(frozen=True)
class SearchConfig:
    """After the target is lost: turn at ``turn_rps`` toward where it was last seen for
    ``turn_time_s``, then stay stopped. turn_rps 0 disables the turn."""

    turn_rps: float = 0.3
    turn_time_s: float = 3.0

    def __post_init__(self) -> None:
        _check("turn_rps", self.turn_rps, 0.0, 2.0)
        _check("turn_time_s", self.turn_time_s, 0.0, 60.0)


def search_command(side: str, searching_for_s: float, cfg: SearchConfig) -> Command:
    """The command ``searching_for_s`` seconds into a search for a target last seen in
    region ``side`` (left/middle/right): a slow turn toward a side, else stop."""
    if side not in (LEFT, RIGHT) or not 0.0 <= searching_for_s < cfg.turn_time_s:
        return STOP
    if cfg.turn_rps == 0.0:
        return STOP
    sign = 1.0 if side == LEFT else -1.0
    return Command(0.0, sign * cfg.turn_rps, f"search-{side}")


# --- everyone is an obstacle ----------------------------------------------------------
#
# Whoever the controller follows, the robot must not drive at anyone: the target, a
# distractor, a child walking through. Every person the camera sees is an obstacle with
# a position (forward, left of the camera, m) and a velocity of their own (m/s, in the
# robot's frame, the robot's own motion taken out). The forward speed a controller asks
# for is cut to the largest one for which, over the next ``lookahead_s`` on the
# commanded arc, nobody inside the robot's path (its width plus a margin either side)
# comes nearer than ``personal_space_m``: the robot slows as someone nears that line and
# stops at it. Turning in place moves the robot toward nobody, so it is kept unless
# someone stands within the robot's turning reach. Backing away is never cut (the camera
# sees nothing behind the robot, and moving away from the person in front is the safe
# way). This is our addition to the paper; it applies to both controllers alike.

SAFETY_NONE, SAFETY_SLOW, SAFETY_STOP = "", "slow", "stop"
SAFETY_STEPS = 20  # candidate speeds tried between 0 and the wanted one
SAFETY_SAMPLES = 10  # points of the next lookahead_s checked on the arc
NEAR_M = 1.2  # Eq. 5 nearer than this, on a box cut at the bottom: the top row is checked
STANDING_MPS = 0.3  # slower than this, someone lost from view near the robot is standing


@dataclass(frozen=True)
class SafetyConfig:
    """personal_space_m: nobody inside the path may come nearer than this (m; 0 = off).
    robot_width_m, path_margin_m: the path is robot_width_m + 2 x path_margin_m wide
        (a person's centre inside it is in the way; the margin covers their own width).
    lookahead_s: how far ahead the path (at the commanded speed) and people are predicted.
    turn_clearance_m: someone nearer than this (any side in view) stops turning too.
    velocity_window_s: a person's velocity is the slope of their positions over this.
    max_person_speed_mps: velocities are clipped to this (a jumpy box is not a sprinter).
    unknown_walk_mps: someone just seen is assumed to walk toward the path this fast.
    memory_s, memory_range_m: someone no longer seen, last seen this near, stays an
        obstacle this long (the detector misses people nearer than ~0.7 m) ...
    blind_range_m, blind_memory_s: ... and this long if they stood (measured) this near,
        where the camera cannot tell whether they are still there.
    camera_height_m, person_height_m: a box cut by the image's side is narrower than the
        person, so Eq. 5 puts them too far; their head row gives another distance, for a
        person this tall seen from a lens this high (a taller one reads nearer: the safe
        side), and the nearer of the two is used. edge_margin_px: what counts as cut.
    reaction_s: frame to wheels: before a cut takes effect the robot drives on this long at
        its measured speed (camera, detector, serial line, motor PID), so the path starts there.
    others_width_ratio: Eq. 5 has one calibrated width, the target's; someone narrower reads
        farther than they are (woman_red 15 % against woman_blue, a 0.3 m child 35 % against
        0.406 m). Everyone but the target is ranged as if this fraction of that width: nearer.
    """

    personal_space_m: float = 0.8
    robot_width_m: float = 0.3
    path_margin_m: float = 0.25  # about a person's half width: their centre this near counts
    lookahead_s: float = 1.0
    turn_clearance_m: float = 0.35
    velocity_window_s: float = 0.5
    max_person_speed_mps: float = 2.0
    unknown_walk_mps: float = 1.2
    memory_s: float = 2.0
    memory_range_m: float = 1.5
    blind_range_m: float = 0.9
    blind_memory_s: float = 10.0
    camera_height_m: float = 1.4
    person_height_m: float = 1.55
    reaction_s: float = 0.5
    edge_margin_px: float = 4.0
    others_width_ratio: float = 0.75

    def __post_init__(self) -> None:
        _check("personal_space_m", self.personal_space_m, 0.0, 10.0)
        _check("robot_width_m", self.robot_width_m, 0.0, 5.0)
        _check("path_margin_m", self.path_margin_m, 0.0, 5.0)
        _check("lookahead_s", self.lookahead_s, 0.05, 10.0)
        _check("turn_clearance_m", self.turn_clearance_m, 0.0, 5.0)
        _check("velocity_window_s", self.velocity_window_s, 0.05, 5.0)
        _check("max_person_speed_mps", self.max_person_speed_mps, 0.0, 10.0)
        _check("unknown_walk_mps", self.unknown_walk_mps, 0.0, 10.0)
        _check("memory_s", self.memory_s, 0.0, 10.0)
        _check("memory_range_m", self.memory_range_m, 0.0, 10.0)
        _check("blind_range_m", self.blind_range_m, 0.0, 10.0)
        _check("blind_memory_s", self.blind_memory_s, 0.0, 60.0)
        _check("camera_height_m", self.camera_height_m, 0.0, 5.0)
        _check("person_height_m", self.person_height_m, 0.0, 3.0)
        _check("edge_margin_px", self.edge_margin_px, 0.0, 100.0)
        _check("reaction_s", self.reaction_s, 0.0, 2.0)
        _check("others_width_ratio", self.others_width_ratio, 0.1, 1.0)

    @property
    def half_width_m(self) -> float:
        return self.robot_width_m / 2.0 + self.path_margin_m


@dataclass(frozen=True)
class Obstacle:
    """A person as the safety check sees them: position in the robot's frame (forward,
    left, m) and their own velocity in that frame (m/s). Someone just seen, whose velocity
    is not measured yet, may be walking into the path: the check assumes they walk toward
    the robot's axis at SafetyConfig.unknown_walk_mps (a person stepping in from the side
    shows up at the image edge already near)."""

    forward_m: float
    lateral_m: float
    forward_mps: float = 0.0
    lateral_mps: float = 0.0
    moving_known: bool = True  # False: just seen, their velocity not measured yet

    @property
    def range_m(self) -> float:
        return math.hypot(self.forward_m, self.lateral_m)


def obstacle_distance_m(
    box_tlwh: tuple[float, float, float, float],
    width_distance_m: float,
    image_size_px: tuple[int, int],
    focal_length_px: float,
    cfg: SafetyConfig,
) -> float:
    """A person's distance (m) for the safety check: ``width_distance_m`` (Eq. 5), or
    nearer when the box is cut by the image's left or right side (or, nearer than NEAR_M,
    at the bottom) and the head row says so: the top of the box, above the horizon, or,
    when the box is cut at the top too, the image's top row (the head is above it, so
    they are nearer still). image_size_px: (width, height)."""
    x, y, w, h = box_tlwh
    width_px, height_px = image_size_px
    margin = cfg.edge_margin_px
    cut_side = box_at_side(box_tlwh, width_px, cfg)
    # Near, YOLO's box of a person cut at the bottom is narrower than they are too.
    near_cut = y + h >= height_px - max(margin, BOTTOM_CUT_PX) and width_distance_m <= NEAR_M
    if not (cut_side or near_cut):
        return width_distance_m
    # Head above the horizon row, px. Cut at the top, the head is at least this high: a
    # person that near (0.3-0.7 m for 1.55-1.78 m tall) fills the frame, their box is a
    # side of them, and Eq. 5 read 1.0 m for woman_red 0.55 m away.
    rise_px = height_px / 2.0 - (y if y > margin else 0.0)
    above_m = cfg.person_height_m - cfg.camera_height_m
    if rise_px <= 0 or above_m <= 0:
        return width_distance_m
    return min(width_distance_m, focal_length_px * above_m / rise_px)


def box_at_side(
    box_tlwh: tuple[float, float, float, float], image_width_px: int, cfg: SafetyConfig
) -> bool:
    """Whether the box is cut by the image's left or right side (within edge_margin_px):
    the person is partly out of view, so the box's width, centre and their changes say
    little about where they are or where they go."""
    return cut_by_side(box_tlwh, image_width_px, cfg.edge_margin_px)


def _arc(linear_mps: float, angular_rps: float, t_s: float) -> tuple[float, float, float]:
    """The robot's pose (x forward, y left, yaw) after ``t_s`` on a constant arc."""
    yaw = angular_rps * t_s
    if abs(angular_rps) < 1e-6:
        return linear_mps * t_s, 0.0, yaw
    r = linear_mps / angular_rps
    return r * math.sin(yaw), r * (1.0 - math.cos(yaw)), yaw


def _intrudes(
    obstacles: list[Obstacle], linear_mps: float, angular_rps: float, cfg: SafetyConfig
) -> bool:
    """Whether driving (linear_mps, angular_rps) for lookahead_s brings anyone who is in
    the path at that moment nearer than personal_space_m."""
    for k in range(1, SAFETY_SAMPLES + 1):
        t = cfg.lookahead_s * k / SAFETY_SAMPLES
        x, y, yaw = _arc(linear_mps, angular_rps, t)
        c, s = math.cos(yaw), math.sin(yaw)
        for o in obstacles:
            vy = o.lateral_mps
            if not o.moving_known:  # toward the axis, stopping on it
                vy = -math.copysign(min(cfg.unknown_walk_mps, abs(o.lateral_m) / t), o.lateral_m)
            dx = o.forward_m + o.forward_mps * t - x
            dy = o.lateral_m + vy * t - y
            ahead, left = c * dx + s * dy, -s * dx + c * dy
            if (
                ahead > 0
                and abs(left) <= cfg.half_width_m
                and math.hypot(ahead, left) < (cfg.personal_space_m)
            ):
                return True
    return False


def safe_command(
    want: Command, obstacles: list[Obstacle], cfg: SafetyConfig, robot_speed_mps: float = 0.0
) -> Command:
    """``want`` with its forward speed cut so that nobody in the path comes nearer than
    personal_space_m over the next lookahead_s (see above); ``safety`` says whether it was
    slowed or stopped. A turn is kept unless someone is within turn_clearance_m.
    robot_speed_mps: the measured forward speed, driven on for reaction_s first."""
    if cfg.personal_space_m <= 0 or want.linear_mps <= 0 or not obstacles:
        return want
    drift_m = max(0.0, robot_speed_mps) * cfg.reaction_s if math.isfinite(robot_speed_mps) else 0
    if drift_m > 0:
        obstacles = [
            Obstacle(
                o.forward_m - drift_m, o.lateral_m, o.forward_mps, o.lateral_mps, o.moving_known
            )
            for o in obstacles
        ]
    linear = want.linear_mps
    if _intrudes(obstacles, linear, want.angular_rps, cfg):
        linear = 0.0
        for k in range(SAFETY_STEPS - 1, 0, -1):
            candidate = want.linear_mps * k / SAFETY_STEPS
            if not _intrudes(obstacles, candidate, want.angular_rps, cfg):
                linear = candidate
                break
    if linear == want.linear_mps:
        return want
    angular = want.angular_rps
    if linear == 0.0 and any(o.range_m < cfg.turn_clearance_m for o in obstacles):
        angular = 0.0
    safety = SAFETY_SLOW if linear > 0 else SAFETY_STOP
    return Command(linear, angular, _label(linear, angular), safety)


Sighting = tuple[float, float, float, bool]  # stamp s, x m, y m (local frame), cut at a side


class PeopleMotion:
    """Every track's velocity in the robot's frame, with the robot's own motion taken out.

    update() once per frame with every visible person (track id, forward m, left m) and
    the robot's speeds since the previous frame. The robot's pose is dead-reckoned in a
    local frame, each sighting is put into that frame (where a standing person stands
    still), and a person's velocity is the least-squares slope of their sightings over
    the last velocity_window_s, turned back into the robot's current frame. Only ids
    seen in the latest frame are kept, each with a bounded history.
    """

    MAX_SAMPLES = 32
    MAX_GHOSTS = 16  # people kept in all (seen plus remembered)

    def __init__(self, cfg: SafetyConfig | None = None) -> None:
        self.cfg = cfg or SafetyConfig()
        self.reset()

    def reset(self) -> None:
        self._pose = (0.0, 0.0, 0.0)  # x, y, yaw of the robot in the local frame
        self._stamp_s = math.nan
        self._seen: dict[int, deque[Sighting]] = {}
        # track id -> (stamp s, vx, vy m/s local): the newest velocity measured in full view
        self._measured: dict[int, tuple[float, float, float]] = {}

    def update(
        self,
        stamp_s: float,
        people: list[tuple[int, float, float]],
        linear_mps: float,
        angular_rps: float,
        at_side: Collection[int] = (),
    ) -> list[Obstacle]:
        """Obstacles for ``people`` [(track_id, forward_m, lateral_m)] seen at ``stamp_s``
        (s) after the robot drove at (linear_mps, angular_rps) since the last frame.

        at_side: track ids whose box is cut by the image's left or right side. Someone
        stepping in from outside the view shows there first, and their cut box grows
        and shifts as they come in: its positions give no velocity (woman_red crossing
        read as coming at the robot at 2 m/s with hardly any sideways motion, so outside
        the path throughout). Such a sighting is kept for where they are, never for how
        they move: their velocity is the one measured in full view (the newest, up to
        memory_s old: someone seen walking out is still walking out), and without one
        they count as just seen (assumed to step into the path)."""
        dt = stamp_s - self._stamp_s if math.isfinite(self._stamp_s) else 0.0
        if not 0.0 <= dt <= 2.0 * self.cfg.velocity_window_s:
            self.reset()  # a gap or a stamp going back: old sightings say nothing now
            dt = 0.0
        self._stamp_s = stamp_s
        if dt > 0 and math.isfinite(linear_mps) and math.isfinite(angular_rps):
            x, y, yaw = self._pose
            ax, ay, ayaw = _arc(linear_mps, angular_rps, dt)
            c, s = math.cos(yaw), math.sin(yaw)
            self._pose = (x + c * ax - s * ay, y + s * ax + c * ay, yaw + ayaw)
        x, y, yaw = self._pose
        c, s = math.cos(yaw), math.sin(yaw)
        seen: dict[int, deque[Sighting]] = {}
        out = []
        for track_id, forward_m, lateral_m in people:
            if not (math.isfinite(forward_m) and math.isfinite(lateral_m)):
                continue
            history = self._seen.get(track_id, deque(maxlen=self.MAX_SAMPLES))
            cut = track_id in at_side
            history.append(
                (
                    stamp_s,
                    x + c * forward_m - s * lateral_m,
                    y + s * forward_m + c * lateral_m,
                    cut,
                )
            )
            while history[0][0] < stamp_s - self.cfg.velocity_window_s:
                history.popleft()
            if track_id >= 0:
                seen[track_id] = history
            out.append(self._obstacle(history, stamp_s, track_id))
        # Someone last seen near who is not seen now may still be there: the detector
        # misses people closer than ~0.7 m (cut by the frame). They stay obstacles, moved
        # on at their last velocity, for memory_s.
        for track_id, history in self._seen.items():
            if track_id in seen or len(seen) >= self.MAX_GHOSTS:
                continue
            ghost = self._obstacle(history, stamp_s, track_id)
            unseen_s = stamp_s - history[-1][0]
            # Nearer than the detector sees, their absence is no evidence that they left:
            # they are kept longer (still bounded) than someone the camera could see.
            # Only someone measured standing there: a walker is predicted on, and someone
            # seen too briefly to tell is kept the short time only.
            standing = ghost.moving_known and (
                math.hypot(ghost.forward_mps, ghost.lateral_mps) < STANDING_MPS
            )
            blind = standing and ghost.range_m <= self.cfg.blind_range_m
            if unseen_s > (self.cfg.blind_memory_s if blind else self.cfg.memory_s):
                continue
            # Lost from view while near: most likely nearer still (too near to detect),
            # not gone away; a receding estimate there is a distance that saturated.
            if ghost.forward_mps > 0:
                seen_last = self._obstacle(history, history[-1][0], track_id)
                ghost = Obstacle(
                    min(ghost.forward_m, seen_last.forward_m),
                    ghost.lateral_m,
                    0.0,
                    ghost.lateral_mps,
                    ghost.moving_known,
                )
            if ghost.range_m <= self.cfg.memory_range_m:
                seen[track_id] = history
                out.append(ghost)
        self._seen = seen
        self._measured = {k: v for k, v in self._measured.items() if k in seen}
        return out

    def _obstacle(self, history: deque[Sighting], stamp_s: float, track_id: int) -> Obstacle:
        """The person of ``history`` at ``stamp_s`` in the robot's current frame."""
        x, y, yaw = self._pose
        c, s = math.cos(yaw), math.sin(yaw)
        t_last, px, py, _ = history[-1]
        v = self._velocity(history)
        if v is not None and track_id >= 0:
            self._measured[track_id] = (t_last, *v)
        elif v is None and track_id in self._measured:
            t_v, vx, vy = self._measured[track_id]
            if stamp_s - t_v <= self.cfg.memory_s:
                v = (vx, vy)
        if v is not None:
            px, py = px + v[0] * (stamp_s - t_last), py + v[1] * (stamp_s - t_last)
        dx, dy = px - x, py - y
        forward, lateral = c * dx + s * dy, -s * dx + c * dy
        if v is None:
            return Obstacle(forward, lateral, moving_known=False)
        return Obstacle(forward, lateral, c * v[0] + s * v[1], -s * v[0] + c * v[1])

    def _velocity(self, history: deque[Sighting]) -> tuple[float, float] | None:
        """(vx, vy) m/s in the local frame from the sightings in full view (not cut by the
        image's side); None until there is enough to say."""
        history = [h for h in history if not h[3]]
        n = len(history)
        if n < 3 or history[-1][0] - history[0][0] < self.cfg.velocity_window_s / 2:
            return None
        t_mean = sum(h[0] for h in history) / n
        stt = sum((h[0] - t_mean) ** 2 for h in history)
        if stt <= 0:
            return None
        vs = []
        for axis in (1, 2):
            mean = sum(h[axis] for h in history) / n
            vs.append(sum((h[0] - t_mean) * (h[axis] - mean) for h in history) / stt)
        speed = math.hypot(*vs)
        cap = self.cfg.max_person_speed_mps
        scale = cap / speed if speed > cap else 1.0
        return vs[0] * scale, vs[1] * scale

"""The safety check: nobody is driven at, whoever the controller follows."""

from __future__ import annotations

import math
from dataclasses import dataclass

from person_following.boxes import BOTTOM_CUT_PX, EDGE_MARGIN_PX, cut_by_side
from person_following.control.command import (
    Command,
    check,
    label,
)
from person_following.ranging.ground import head_row_distance_m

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
# way). Standing still is not enough either: while the robot has a target (seen, hidden by
# someone, or looked for; not when idle), someone else who
# walks up to it inside its path, nearer than personal_space_m, makes it back away slowly
# (give_way_mps, straight back) until they are at that distance again (the target's own
# distance is the controller's to keep). This is our addition to the paper; it applies to
# both controllers alike.

SAFETY_NONE, SAFETY_SLOW, SAFETY_STOP, SAFETY_BACK = "", "slow", "stop", "back"
SAFETY_STEPS = 20  # candidate speeds tried between 0 and the wanted one
SAFETY_SAMPLES = 10  # points of the next lookahead_s checked on the arc
NEAR_M = 1.2  # Eq. 5 nearer than this, on a box cut at the bottom: the top row is checked
STANDING_MPS = 0.3  # slower than this, someone lost from view near the robot is standing
GIVE_WAY_BAND_M = 0.05  # backs only while someone is this much inside personal space: no
# dithering at its edge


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
    give_way_mps: while the robot has a target, someone in the path nearer than
        personal_space_m makes the robot back away this fast (m/s; 0 = stop only). Slowly:
        nothing behind is seen.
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
    edge_margin_px: float = EDGE_MARGIN_PX
    others_width_ratio: float = 0.75
    give_way_mps: float = 0.15

    def __post_init__(self) -> None:
        check("personal_space_m", self.personal_space_m, 0.0, 10.0)
        check("robot_width_m", self.robot_width_m, 0.0, 5.0)
        check("path_margin_m", self.path_margin_m, 0.0, 5.0)
        check("lookahead_s", self.lookahead_s, 0.05, 10.0)
        check("turn_clearance_m", self.turn_clearance_m, 0.0, 5.0)
        check("velocity_window_s", self.velocity_window_s, 0.05, 5.0)
        check("max_person_speed_mps", self.max_person_speed_mps, 0.0, 10.0)
        check("unknown_walk_mps", self.unknown_walk_mps, 0.0, 10.0)
        check("memory_s", self.memory_s, 0.0, 10.0)
        check("memory_range_m", self.memory_range_m, 0.0, 10.0)
        check("blind_range_m", self.blind_range_m, 0.0, 10.0)
        check("blind_memory_s", self.blind_memory_s, 0.0, 60.0)
        check("camera_height_m", self.camera_height_m, 0.0, 5.0)
        check("person_height_m", self.person_height_m, 0.0, 3.0)
        check("edge_margin_px", self.edge_margin_px, 0.0, 100.0)
        check("reaction_s", self.reaction_s, 0.0, 2.0)
        check("others_width_ratio", self.others_width_ratio, 0.1, 1.0)
        check("give_way_mps", self.give_way_mps, 0.0, 0.5)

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
    at the bottom) and their height says so: with head and feet in view, the box's height
    taken as person_height_m; else the head row: the top of the box, above the horizon, or,
    when the box is cut at the top too, the image's top row (the head is above it, so
    they are nearer still). A taller person reads nearer: the safe side.
    image_size_px: (width, height)."""
    x, y, w, h = box_tlwh
    width_px, height_px = image_size_px
    margin = cfg.edge_margin_px
    cut_side = box_at_side(box_tlwh, width_px, cfg)
    # Near, YOLO's box of a person cut at the bottom is narrower than they are too.
    cut_bottom = y + h >= height_px - max(margin, BOTTOM_CUT_PX)
    near_cut = cut_bottom and width_distance_m <= NEAR_M
    if not (cut_side or near_cut):
        return width_distance_m
    if cut_side and y > margin and not cut_bottom and h > 0:
        # Head and feet in view: the box's height is their whole height, a far better
        # measure than the head row just above the horizon (man_grey ~5 m away, walking
        # out at the left side, read 1.2 m by it and was kept 2 s as a ghost in the path).
        return min(width_distance_m, focal_length_px * cfg.person_height_m / h)
    # Head above the horizon row, px. Cut at the top, the head is at least this high: a
    # person that near (0.3-0.7 m for 1.55-1.78 m tall) fills the frame, their box is a
    # side of them, and Eq. 5 read 1.0 m for woman_red 0.55 m away.
    rise_px = height_px / 2.0 - (y if y > margin else 0.0)
    head_m = head_row_distance_m(rise_px, focal_length_px, cfg.person_height_m, cfg.camera_height_m)
    return min(width_distance_m, head_m)


def box_at_side(
    box_tlwh: tuple[float, float, float, float], image_width_px: int, cfg: SafetyConfig
) -> bool:
    """Whether the box is cut by the image's left or right side (within edge_margin_px):
    the person is partly out of view, so the box's width, centre and their changes say
    little about where they are or where they go."""
    return cut_by_side(box_tlwh, image_width_px, cfg.edge_margin_px)


def arc(linear_mps: float, angular_rps: float, t_s: float) -> tuple[float, float, float]:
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
        x, y, yaw = arc(linear_mps, angular_rps, t)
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


def too_near(obstacles: list[Obstacle], cfg: SafetyConfig) -> bool:
    """Whether someone of ``obstacles`` (as seen now) is in the robot's path and inside
    personal space, less the band: the robot should give way (safe_command's give_way)."""
    return any(
        o.forward_m > 0
        and abs(o.lateral_m) <= cfg.half_width_m
        and o.range_m < cfg.personal_space_m - GIVE_WAY_BAND_M
        for o in obstacles
    )


def safe_command(
    want: Command,
    obstacles: list[Obstacle],
    cfg: SafetyConfig,
    robot_speed_mps: float = 0.0,
    give_way: bool = False,
) -> Command:
    """``want`` with its forward speed cut so that nobody in the path comes nearer than
    personal_space_m over the next lookahead_s (see above); ``safety`` says whether it was
    slowed or stopped. A turn is kept unless someone is within turn_clearance_m.
    robot_speed_mps: the measured forward speed, driven on for reaction_s first.
    give_way: someone is inside personal space while the robot follows (too_near, decided
    by the caller, who knows who the target is): it backs away at give_way_mps instead."""
    if cfg.personal_space_m <= 0:
        return want
    if give_way and cfg.give_way_mps > 0 and want.linear_mps > -cfg.give_way_mps:
        return Command(-cfg.give_way_mps, 0.0, label(-cfg.give_way_mps, 0.0), SAFETY_BACK)
    if want.linear_mps <= 0 or not obstacles:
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
    return Command(linear, angular, label(linear, angular), safety)

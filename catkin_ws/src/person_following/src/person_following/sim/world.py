"""The simulated world, ROS-free: a flat floor, a differential-drive robot, walking people.

Frames: the world frame is fixed, x forward from the robot's start, y left, yaw
counter-clockwise. The camera sits on the robot's axle midpoint looking along its heading
(scene.Camera: horizontal, lens height from bags/people/people.yaml), so a person's
camera coordinates are their position in the robot's frame: forward = distance_m,
left = lateral_m, exactly what scene.Person takes.

The robot moves only by its measured wheel speeds (what the firmware reports on /speed),
integrated with navbot's own exact-arc odometry and the firmware's track width, so the
PID's lag, the speed limits and the watchdog shape the motion as on the real robot.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

# The simulator simulates navbot's robot: its odometry model is the one navbot integrates.
from navbot.odometry import Pose2D, integrate

from person_following.sim.scene import Camera

MIN_RENDER_DISTANCE_M = 0.2  # nearer than this a person fills the frame: not drawn
MAX_WHEEL_GAP_S = 0.5  # a longer gap between wheel samples is not integrated (navbot's rule)
MAX_EXTRAPOLATION_S = 0.2  # a pose is predicted at most this far past the last wheel sample
STILL_MPS = 0.05  # the robot slower than this stands still (Actor.hold_s) ...
ROBOT_STILL_S = 0.5  # ... once it has for this long
MAX_HOLD_S = 6.0  # a held walk waits at most this long in all


class WorldError(ValueError):
    """A world or scenario input is unusable; the message says which."""


@dataclass(frozen=True)
class Walk:
    """A scripted path: keyframes (t_s, x_m, y_m) with straight, constant-speed moves between.

    Times are strictly increasing or equal-position holds; before the first keyframe the
    person stands at it, after the last one they stand at the last.
    """

    keys: tuple[tuple[float, float, float], ...]

    def __post_init__(self) -> None:
        if not self.keys:
            raise WorldError("a walk needs at least one keyframe")
        for (t0, *_), (t1, *_) in zip(self.keys, self.keys[1:], strict=False):
            if not t1 > t0:
                raise WorldError(f"walk keyframe times must increase, got {t0} then {t1}")

    @property
    def end_s(self) -> float:
        return self.keys[-1][0]

    def _segment(self, t_s: float) -> int:
        """Index i such that keys[i] <= t_s < keys[i + 1] (clamped to the ends)."""
        i = bisect.bisect_right([k[0] for k in self.keys], t_s) - 1
        return max(0, min(i, len(self.keys) - 2))

    def position(self, t_s: float) -> tuple[float, float]:
        """(x_m, y_m) at ``t_s`` seconds into the scenario."""
        if len(self.keys) == 1 or t_s <= self.keys[0][0]:
            return self.keys[0][1], self.keys[0][2]
        if t_s >= self.end_s:
            return self.keys[-1][1], self.keys[-1][2]
        i = self._segment(t_s)
        (t0, x0, y0), (t1, x1, y1) = self.keys[i], self.keys[i + 1]
        a = (t_s - t0) / (t1 - t0)
        return x0 + a * (x1 - x0), y0 + a * (y1 - y0)

    def velocity(self, t_s: float) -> tuple[float, float]:
        """(vx, vy) m/s at ``t_s`` (the segment's; zero before the start and after the end)."""
        if len(self.keys) == 1 or t_s < self.keys[0][0] or t_s >= self.end_s:
            return 0.0, 0.0
        i = self._segment(t_s)
        (t0, x0, y0), (t1, x1, y1) = self.keys[i], self.keys[i + 1]
        return (x1 - x0) / (t1 - t0), (y1 - y0) / (t1 - t0)

    def speed(self, t_s: float) -> float:
        return math.hypot(*self.velocity(t_s))


class WalkBuilder:
    """Builds a Walk move by move: ``WalkBuilder(1.5, 0).wait(3).go(4, 0, 0.4).build()``."""

    ARC_STEP_RAD = math.radians(5.0)  # an arc is drawn as chords this many degrees apart

    def __init__(self, x_m: float, y_m: float) -> None:
        self._keys = [(0.0, float(x_m), float(y_m))]
        self._heading_rad = 0.0

    @property
    def t_s(self) -> float:
        return self._keys[-1][0]

    def _append(self, dt_s: float, x_m: float, y_m: float) -> None:
        self._keys.append((self.t_s + dt_s, float(x_m), float(y_m)))

    def wait(self, duration_s: float) -> WalkBuilder:
        """Stand still for ``duration_s`` seconds."""
        if not duration_s > 0:
            raise WorldError(f"wait duration_s must be > 0, got {duration_s}")
        _, x, y = self._keys[-1]
        self._append(duration_s, x, y)
        return self

    def until(self, t_s: float) -> WalkBuilder:
        """Stand still until scenario time ``t_s`` (no-op if already past it)."""
        return self.wait(t_s - self.t_s) if t_s > self.t_s else self

    def go(self, x_m: float, y_m: float, speed_mps: float) -> WalkBuilder:
        """Walk straight to (x_m, y_m) at ``speed_mps``."""
        if not speed_mps > 0:
            raise WorldError(f"speed_mps must be > 0, got {speed_mps}")
        _, x0, y0 = self._keys[-1]
        length = math.hypot(x_m - x0, y_m - y0)
        if length == 0:
            return self
        self._heading_rad = math.atan2(y_m - y0, x_m - x0)
        self._append(length / speed_mps, x_m, y_m)
        return self

    def turn(self, angle_rad: float, radius_m: float, speed_mps: float) -> WalkBuilder:
        """Walk an arc of ``radius_m`` turning by ``angle_rad`` (left positive) from the
        current heading, at ``speed_mps`` along the arc."""
        if not (radius_m > 0 and speed_mps > 0):
            raise WorldError("turn needs radius_m > 0 and speed_mps > 0")
        steps = max(1, math.ceil(abs(angle_rad) / self.ARC_STEP_RAD))
        side = math.copysign(1.0, angle_rad)
        _, x, y = self._keys[-1]
        h0 = self._heading_rad
        # Centre of the turn: radius_m to the side the person turns toward.
        cx = x - side * radius_m * math.sin(h0)
        cy = y + side * radius_m * math.cos(h0)
        chord_s = radius_m * abs(angle_rad) / steps / speed_mps
        for k in range(1, steps + 1):
            h = h0 + angle_rad * k / steps
            x, y = cx + side * radius_m * math.sin(h), cy - side * radius_m * math.cos(h)
            self._append(chord_s, x, y)
        self._heading_rad = h0 + angle_rad
        return self

    def build(self) -> Walk:
        return Walk(tuple(self._keys))


@dataclass(frozen=True)
class Actor:
    """One person of a scenario: a cast name (bags/people/people.yaml), an id, a walk.

    anchor_s: None = the walk is in world coordinates. Else its x is ahead of the robot:
    until walk time anchor_s the person keeps pace with the robot (world x = the
    robot's x + the walk's x), and from then on the walk is fixed where the robot was at
    anchor_s (Anchors). A crossing line placed so stays the same distance in front of
    the robot however closely the controller follows.

    hold_s: None = the walk's clock is the scenario's. Else (start, end) in walk time:
    between them the walk's clock stands while the robot moves, and goes on once it has
    stood still for ROBOT_STILL_S (MAX_HOLD_S of standing in all at most): someone who
    steps in front of a standing robot waits while it drives, rather than step from out of
    view into the path of a moving one (no camera could show them in time).
    """

    id: int
    name: str
    walk: Walk
    target: bool = False
    anchor_s: float | None = None
    hold_s: tuple[float, float] | None = None


@dataclass(frozen=True)
class Relative:
    """A person as the camera sees them: forward and left of the camera, metres."""

    forward_m: float
    lateral_m: float

    @property
    def range_m(self) -> float:
        return math.hypot(self.forward_m, self.lateral_m)


def relative(robot: Pose2D, x_m: float, y_m: float) -> Relative:
    """World point (x_m, y_m) in the robot/camera frame."""
    dx, dy = x_m - robot.x_m, y_m - robot.y_m
    c, s = math.cos(robot.yaw_rad), math.sin(robot.yaw_rad)
    return Relative(c * dx + s * dy, -s * dx + c * dy)


def in_view(rel: Relative, camera: Camera) -> bool:
    """True when the person's body centre projects inside the image's width, in front."""
    if rel.forward_m < MIN_RENDER_DISTANCE_M:
        return False
    column_px = camera.cx_px - camera.focal_length_px * rel.lateral_m / rel.forward_m
    return 0.0 <= column_px <= camera.width_px


def drawable(rel: Relative, camera: Camera, half_width_m: float = 0.4) -> bool:
    """True when any part of a person (``half_width_m`` either side) can be in the image."""
    if rel.forward_m < MIN_RENDER_DISTANCE_M:
        return False
    reach_px = camera.focal_length_px * (abs(rel.lateral_m) - half_width_m) / rel.forward_m
    return reach_px <= camera.cx_px


class WheelRobot:
    """The robot's true pose, integrated from the wheel speeds the firmware reports.

    on_wheels(t_s, left, right, device_s) takes one sample (m/s, forward positive) as it
    arrives; each sample is held until the next one. pose_at(t_s) predicts the pose at a
    render time a little after the last sample with the latest speeds, without committing it.

    The wheels turn on the device's clock: a simulated Mega starved of the host's CPU runs
    slower than real time, so between two samples its wheels turned for the device's
    interval (device_s, its stamps), not the wall clock's. The step is the shorter of the
    two: a forward jump of the device's stamps (its clock re-synced) is no motion.
    """

    def __init__(self, track_width_m: float, start: Pose2D | None = None) -> None:
        if not (math.isfinite(track_width_m) and track_width_m > 0):
            raise WorldError(f"track_width_m must be > 0, got {track_width_m}")
        self.track_width_m = track_width_m
        self.pose = start or Pose2D()
        self._t_s: float | None = None
        self._device_s: float | None = None
        self._wheels = (0.0, 0.0)
        self.samples = 0

    def on_wheels(
        self, t_s: float, left_mps: float, right_mps: float, device_s: float | None = None
    ) -> Pose2D:
        """Add one wheel-speed sample arriving at ``t_s`` (s), stamped ``device_s`` by the
        device (None: no stamp, the wall clock's interval is taken); returns the pose."""
        if not (math.isfinite(left_mps) and math.isfinite(right_mps) and math.isfinite(t_s)):
            return self.pose
        if device_s is not None and not math.isfinite(device_s):
            device_s = None
        if self._t_s is not None:
            dt = t_s - self._t_s
            if dt < 0:
                return self.pose  # out of order: keep the newer state
            if device_s is not None and self._device_s is not None:
                dt = min(dt, max(0.0, device_s - self._device_s))
            step = dt if dt <= MAX_WHEEL_GAP_S else 0.0
            self.pose = integrate(self.pose, *self._wheels, step, self.track_width_m)
        self._t_s = t_s
        self._device_s = device_s
        self._wheels = (float(left_mps), float(right_mps))
        self.samples += 1
        return self.pose

    def pose_at(self, t_s: float) -> Pose2D:
        """The pose at ``t_s``: the last one plus at most MAX_EXTRAPOLATION_S of the latest
        wheel speeds (a stalled /speed must not drive a phantom robot on)."""
        if self._t_s is None:
            return self.pose
        dt = min(max(0.0, t_s - self._t_s), MAX_EXTRAPOLATION_S)
        return integrate(self.pose, *self._wheels, dt, self.track_width_m)


@dataclass(frozen=True)
class PersonState:
    """One person at one instant: world pose, velocity and their place in the camera."""

    actor: Actor
    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    rel: Relative

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.vx_mps, self.vy_mps)


@dataclass
class _Clock:
    """A held actor's walk clock (Actor.hold_s): at scenario time last_s it read walk_s,
    after held_s of waiting in all; holding: it stood over the last step."""

    last_s: float
    walk_s: float
    held_s: float = 0.0
    holding: bool = False


class Anchors:
    """Where each robot-anchored actor's walk lies (Actor.anchor_s): its shift along x
    (m), the robot's x until anchor_s, then frozen at the robot's x then; and each held
    actor's walk clock (Actor.hold_s). A few floats per actor (bounded by the cast);
    reset() for a new run."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._frozen: dict[int, float] = {}
        self._clocks: dict[int, _Clock] = {}
        self._robot: tuple[float, float, float] | None = None  # t s, x m, y m
        self._still_since_s = math.nan

    def observe(self, robot: Pose2D, t_s: float) -> None:
        """The robot's pose at scenario time ``t_s``: whether it stands still."""
        if self._robot is not None and t_s <= self._robot[0]:
            return
        if self._robot is None:
            self._still_since_s = t_s
        else:
            t0, x0, y0 = self._robot
            speed = math.hypot(robot.x_m - x0, robot.y_m - y0) / (t_s - t0)
            if speed > STILL_MPS:
                self._still_since_s = math.nan
            elif math.isnan(self._still_since_s):
                self._still_since_s = t0
        self._robot = (t_s, robot.x_m, robot.y_m)

    def walk_time_s(self, actor: Actor, t_s: float) -> float:
        """``actor``'s walk clock at scenario time ``t_s`` (Actor.hold_s)."""
        if actor.hold_s is None:
            return t_s
        clock = self._clocks.setdefault(actor.id, _Clock(t_s, t_s))
        if t_s <= clock.last_s:
            return clock.walk_s
        dt_s = t_s - clock.last_s
        start_s, end_s = actor.hold_s
        still_s = t_s - self._still_since_s if math.isfinite(self._still_since_s) else 0.0
        hold_s = 0.0
        if start_s - 1e-9 <= clock.walk_s <= end_s and still_s < ROBOT_STILL_S:
            hold_s = min(dt_s, MAX_HOLD_S - clock.held_s)
        clock.held_s += hold_s
        clock.holding = hold_s > 0
        clock.walk_s += dt_s - hold_s
        clock.last_s = t_s
        return clock.walk_s

    def holding(self, actor: Actor) -> bool:
        """Whether ``actor``'s walk waits for the robot now (after walk_time_s)."""
        clock = self._clocks.get(actor.id)
        return clock is not None and clock.holding

    def shift_m(self, actor: Actor, robot: Pose2D, t_s: float) -> float:
        """``actor``'s shift along x at walk time ``t_s``."""
        if actor.anchor_s is None:
            return 0.0
        if actor.id in self._frozen:
            return self._frozen[actor.id]
        if t_s >= actor.anchor_s:
            self._frozen[actor.id] = robot.x_m
        return robot.x_m


def people_at(
    actors: Sequence[Actor], robot: Pose2D, t_s: float, anchors: Anchors | None = None
) -> list[PersonState]:
    """Every actor's state at scenario time ``t_s`` seen from ``robot``; robot-anchored
    actors are placed, and held ones timed, by ``anchors`` (without it, as if the robot
    stood at the origin, and nobody is held)."""
    out = []
    if anchors is not None:
        anchors.observe(robot, t_s)
    for a in actors:
        walk_t = anchors.walk_time_s(a, t_s) if anchors is not None else t_s
        x, y = a.walk.position(walk_t)
        if anchors is not None:
            x += anchors.shift_m(a, robot, walk_t)
        held = anchors is not None and anchors.holding(a)
        vx, vy = (0.0, 0.0) if held else a.walk.velocity(walk_t)
        out.append(PersonState(a, x, y, vx, vy, relative(robot, x, y)))
    return out

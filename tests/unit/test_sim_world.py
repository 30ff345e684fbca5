"""follow_sim's world: walks, the wheel-driven robot, the camera's view of people."""

from __future__ import annotations

import math

import pytest
from navbot.config import load_defaults
from person_following.sim.scene import Camera
from person_following.sim.world import (
    MAX_EXTRAPOLATION_S,
    Actor,
    Anchors,
    Pose2D,
    Walk,
    WalkBuilder,
    WheelRobot,
    WorldError,
    drawable,
    in_view,
    people_at,
    relative,
)

TRACK_M = load_defaults()["track_width_m"]  # navbot's, the firmware's geometry
CAMERA = Camera(focal_length_px=450.0, width_px=640, height_px=480, height_m=1.4)


def feed(robot: WheelRobot, left: float, right: float, seconds: float, period: float = 0.05):
    """Wheel samples every ``period`` s for ``seconds`` (as navbot republishes /speed)."""
    t0 = robot._t_s or 0.0
    n = round(seconds / period)
    for k in range(1, n + 1):
        robot.on_wheels(t0 + k * period, left, right)


def test_walk_holds_then_moves_at_its_speed_then_holds() -> None:
    walk = WalkBuilder(1.5, 0.0).wait(2.0).go(3.5, 0.0, 0.4).build()
    assert walk.position(0.0) == walk.position(1.9) == (1.5, 0.0)
    assert walk.speed(1.0) == 0.0
    assert walk.end_s == pytest.approx(2.0 + 2.0 / 0.4)
    x, y = walk.position(4.5)
    assert (x, y) == (pytest.approx(1.5 + 0.4 * 2.5), 0.0)
    assert walk.speed(3.0) == pytest.approx(0.4)
    assert walk.position(100.0) == (3.5, 0.0) and walk.speed(100.0) == 0.0


def test_turn_stays_on_its_circle_at_its_speed_and_ends_on_the_new_heading() -> None:
    walk = WalkBuilder(0.0, 0.0).go(1.0, 0.0, 0.5).turn(math.pi / 2, 1.0, 0.5).build()
    # Left turn from heading +x: the centre is 1 m to the left of (1, 0).
    for t in (2.5, 3.5, 4.5):
        x, y = walk.position(t)
        assert math.hypot(x - 1.0, y - 1.0) == pytest.approx(1.0, abs=0.01)
        assert walk.speed(t) == pytest.approx(0.5, rel=0.01)  # chords: a hair under the arc
    assert walk.position(walk.end_s) == (pytest.approx(2.0), pytest.approx(1.0))
    assert walk.end_s == pytest.approx(2.0 + (math.pi / 2) / 0.5, rel=0.01)
    right = WalkBuilder(0.0, 0.0).go(1.0, 0.0, 0.5).turn(-math.pi / 2, 1.0, 0.5).build()
    assert right.position(right.end_s) == (pytest.approx(2.0), pytest.approx(-1.0))


def test_walks_reject_bad_input() -> None:
    with pytest.raises(WorldError):
        Walk(((0.0, 0, 0), (0.0, 1, 0)))
    with pytest.raises(WorldError):
        WalkBuilder(0, 0).go(1, 0, 0.0)
    with pytest.raises(WorldError):
        WalkBuilder(0, 0).wait(-1)


def test_robot_moves_only_by_its_wheels_straight() -> None:
    robot = WheelRobot(TRACK_M)
    robot.on_wheels(0.0, 0.3, 0.3)
    feed(robot, 0.3, 0.3, 2.0)
    assert robot.pose.x_m == pytest.approx(0.6, abs=1e-6)
    assert robot.pose.y_m == pytest.approx(0.0, abs=1e-9)


def test_robot_turns_at_the_rate_the_track_width_gives() -> None:
    robot = WheelRobot(TRACK_M)
    robot.on_wheels(0.0, -0.1, 0.1)
    feed(robot, -0.1, 0.1, 1.0)
    assert robot.pose.yaw_rad == pytest.approx(0.2 / TRACK_M, rel=1e-6)  # left, in place
    assert math.hypot(robot.pose.x_m, robot.pose.y_m) < 1e-9


def test_an_arc_ends_where_geometry_says() -> None:
    # 0.2 / 0.3 m/s wheels: v 0.25 m/s, w 0.1/track rad/s, radius v/w.
    robot = WheelRobot(TRACK_M)
    robot.on_wheels(0.0, 0.2, 0.3)
    feed(robot, 0.2, 0.3, 3.0, period=0.01)
    v, w = 0.25, 0.1 / TRACK_M
    yaw = w * 3.0
    assert robot.pose.yaw_rad == pytest.approx(math.remainder(yaw, math.tau), abs=1e-6)
    assert robot.pose.x_m == pytest.approx(v / w * math.sin(yaw), abs=1e-6)
    assert robot.pose.y_m == pytest.approx(v / w * (1 - math.cos(yaw)), abs=1e-6)


def test_a_gap_in_wheel_speeds_is_not_driven_through() -> None:
    robot = WheelRobot(TRACK_M)
    robot.on_wheels(0.0, 0.3, 0.3)
    robot.on_wheels(5.0, 0.3, 0.3)  # navbot was away for 5 s: unknown motion, not 1.5 m
    assert robot.pose.x_m == 0.0


def test_wheels_turn_for_the_device_s_interval_when_its_clock_lags() -> None:
    """A starved simulated Mega runs at 80 % of real time: its wheels turned 0.8 s in each
    wall second, which is what its stamps say (and navbot's /odom integrates over)."""
    robot = WheelRobot(TRACK_M)
    for k in range(101):  # 10 s of 0.3 m/s samples, every 0.1 s of wall time
        robot.on_wheels(0.1 * k, 0.3, 0.3, 100.0 + 0.08 * k)
    assert robot.pose.x_m == pytest.approx(0.3 * 8.0)
    # Its clock re-synced (stamps jump 3 s ahead in 0.1 s of wall time): no motion from it.
    robot.on_wheels(10.1, 0.3, 0.3, 111.0)
    assert robot.pose.x_m == pytest.approx(0.3 * 8.1)


def test_prediction_past_the_last_sample_is_bounded_and_not_committed() -> None:
    robot = WheelRobot(TRACK_M)
    robot.on_wheels(0.0, 0.5, 0.5)
    assert robot.pose_at(0.1).x_m == pytest.approx(0.05)
    assert robot.pose_at(10.0).x_m == pytest.approx(0.5 * MAX_EXTRAPOLATION_S)
    assert robot.pose.x_m == 0.0


def test_bad_samples_are_ignored() -> None:
    robot = WheelRobot(TRACK_M)
    robot.on_wheels(1.0, 0.3, 0.3)
    robot.on_wheels(1.05, math.nan, 0.3)
    robot.on_wheels(0.5, 0.3, 0.3)  # older than the last one
    assert robot.pose.x_m == 0.0 and robot.samples == 1
    with pytest.raises(WorldError):
        WheelRobot(0.0)


def test_relative_puts_people_in_the_camera_frame() -> None:
    robot = Pose2D(1.0, 1.0, math.pi / 2)  # facing world +y
    ahead = relative(robot, 1.0, 3.0)
    assert ahead.forward_m == pytest.approx(2.0) and ahead.lateral_m == pytest.approx(0.0)
    left = relative(robot, 0.0, 1.0)  # world -x is the robot's left
    assert left.forward_m == pytest.approx(0.0, abs=1e-12)
    assert left.lateral_m == pytest.approx(1.0)


def test_view_is_the_pinhole_field_of_view() -> None:
    half = math.atan2(CAMERA.cx_px, CAMERA.focal_length_px)  # 35.4 deg for f = 450 px
    d = 2.0
    inside = relative(Pose2D(), d, d * math.tan(half) * 0.98)
    outside = relative(Pose2D(), d, d * math.tan(half) * 1.02)
    behind = relative(Pose2D(), -1.0, 0.0)
    assert in_view(inside, CAMERA) and not in_view(outside, CAMERA)
    assert not in_view(behind, CAMERA) and not drawable(behind, CAMERA)
    # Just outside by the centre, a shoulder still shows: drawn, not "in view".
    assert drawable(outside, CAMERA)
    assert not drawable(relative(Pose2D(), d, d * math.tan(half) + 1.0), CAMERA)


def test_an_anchored_walk_is_placed_where_the_robot_was_when_it_starts() -> None:
    walk = WalkBuilder(1.5, -2.0).wait(5.0).go(1.5, 2.0, 1.0).build()
    floor, anchored = Actor(1, "woman_blue", walk), Actor(2, "woman_red", walk, anchor_s=5.0)
    anchors = Anchors()

    def at(robot_x_m: float, t_s: float):
        return people_at((floor, anchored), Pose2D(robot_x_m, 0.0, 0.0), t_s, anchors)

    # Before anchor_s she keeps pace with the robot (1.5 m ahead of it); the other is fixed.
    f, a = at(0.4, 1.0)
    assert (f.x_m, a.x_m) == (pytest.approx(1.5), pytest.approx(1.9))
    assert a.rel.forward_m == pytest.approx(1.5)
    at(0.7, 5.0)  # she sets off: her line is 1.5 m ahead of the robot's x now
    f, a = at(1.2, 7.0)  # the robot drove on: her line stays on the floor
    assert a.x_m == pytest.approx(2.2) and a.y_m == pytest.approx(0.0)
    assert a.rel.forward_m == pytest.approx(1.0) and f.x_m == pytest.approx(1.5)
    # Without anchors (no robot to refer to) the walk is read as in world coordinates.
    assert people_at((anchored,), Pose2D(3.0, 0.0, 0.0), 7.0)[0].x_m == pytest.approx(1.5)
    anchors.reset()
    assert at(0.0, 7.0)[1].x_m == pytest.approx(1.5)  # frozen anew, at the robot's x then


def test_a_held_walk_waits_until_the_robot_has_stood_still() -> None:
    walk = WalkBuilder(0.8, -2.0).wait(2.0).go(0.8, 0.0, 1.0).build()
    held = Actor(2, "woman_red", walk, hold_s=(2.0, 4.0))
    anchors = Anchors()
    t, x = 0.0, 0.0
    ys = {}
    while t < 6.0:
        x += 0.02 if t < 3.0 else 0.0  # 0.4 m/s until 3 s, then standing
        (p,) = people_at((held,), Pose2D(x, 0.0, 0.0), t, anchors)
        ys[round(t, 2)] = (p.y_m, p.vy_mps)
        t = round(t + 0.05, 2)
    assert ys[2.5] == (pytest.approx(-2.0), 0.0)  # held: the robot drives
    assert ys[3.3][0] == pytest.approx(-2.0)  # the robot stood 0.35 s: still held
    # Stood 0.5 s at ~3.45 s: her walk goes on from walk time 2 s, at 1 m/s.
    assert ys[4.5][0] == pytest.approx(-2.0 + 1.0, abs=0.11) and ys[4.5][1] == pytest.approx(1.0)
    # Without the hold, or without anchors, the scenario's clock.
    (free,) = people_at((Actor(2, "woman_red", walk),), Pose2D(9.0, 0.0, 0.0), 2.5, Anchors())
    assert free.y_m == pytest.approx(-1.5)
    assert people_at((held,), Pose2D(9.0, 0.0, 0.0), 2.5)[0].y_m == pytest.approx(-1.5)

"""navbot.odometry: differential-drive integration from wheel speeds."""

from __future__ import annotations

import math

import pytest
from navbot.odometry import Odometry, Pose2D, body_velocity, integrate, wrap_angle

TRACK_M = 0.215
DT_S = 0.05


def run(left_mps: float, right_mps: float, duration_s: float) -> Pose2D:
    odom = Odometry(TRACK_M)
    for _ in range(round(duration_s / DT_S)):
        odom.update(left_mps, right_mps, DT_S)
    return odom.pose


def test_straight_line() -> None:
    pose = run(0.3, 0.3, 2.0)
    assert pose.x_m == pytest.approx(0.6, abs=1e-9)
    assert pose.y_m == pytest.approx(0.0, abs=1e-12)
    assert pose.yaw_rad == pytest.approx(0.0, abs=1e-12)
    assert pose.v_mps == pytest.approx(0.3) and pose.w_rps == pytest.approx(0.0)


def test_backwards() -> None:
    pose = run(-0.2, -0.2, 1.0)
    assert pose.x_m == pytest.approx(-0.2)


def test_spin_in_place() -> None:
    # Wheels at +-w*track/2 turn the robot at w rad/s without moving its centre.
    w_rps = 1.0
    rim_mps = w_rps * TRACK_M / 2
    pose = run(-rim_mps, rim_mps, math.pi / 2)  # 90 degrees, about 1.57 s
    assert pose.x_m == pytest.approx(0.0, abs=1e-9)
    assert pose.y_m == pytest.approx(0.0, abs=1e-9)
    assert pose.w_rps == pytest.approx(w_rps)
    assert pose.v_mps == pytest.approx(0.0)
    # 31 steps of 0.05 s: 1.55 rad.
    assert pose.yaw_rad == pytest.approx(round((math.pi / 2) / DT_S) * DT_S * w_rps)


def test_full_circle_returns_home_and_yaw_wraps() -> None:
    # Arc of radius 0.5 m at 0.25 m/s: one lap takes 2*pi*0.5/0.25 s.
    v, radius = 0.25, 0.5
    w = v / radius
    left, right = v - w * TRACK_M / 2, v + w * TRACK_M / 2
    pose = Pose2D()
    lap_s = 2 * math.pi / w
    steps = 1000
    for _ in range(steps):
        pose = integrate(pose, left, right, lap_s / steps, TRACK_M)
        assert -math.pi < pose.yaw_rad <= math.pi
    assert pose.x_m == pytest.approx(0.0, abs=1e-9)
    assert pose.y_m == pytest.approx(0.0, abs=1e-9)
    half = integrate(Pose2D(), left, right, lap_s / 2, TRACK_M)
    assert half.y_m == pytest.approx(2 * radius)  # exact arc: the far side of the circle


def test_body_velocity() -> None:
    assert body_velocity(0.2, 0.4, 0.2) == pytest.approx((0.3, 1.0))


def test_gaps_and_bad_samples_do_not_move_the_pose() -> None:
    odom = Odometry(TRACK_M, max_dt_s=0.5)
    odom.update(0.3, 0.3, 2.0)  # after a reconnect: unknown motion, not 0.6 m
    assert odom.pose.x_m == 0.0 and odom.pose.v_mps == pytest.approx(0.3)
    odom.update(float("nan"), 0.3, DT_S)
    assert odom.pose.x_m == 0.0
    odom.update(0.3, 0.3, DT_S)
    assert odom.pose.x_m == pytest.approx(0.015)


def test_wrap_angle() -> None:
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-3.5 * math.pi) == pytest.approx(0.5 * math.pi)


@pytest.mark.parametrize("track", [0.0, -1.0, float("nan")])
def test_bad_track_width_is_refused(track: float) -> None:
    with pytest.raises(ValueError):
        Odometry(track)

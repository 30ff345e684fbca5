"""The proportional controller, its limits, the immediate stop, and the lost behaviour."""

import math

import pytest
from person_following.control.command import LEFT, MIDDLE, RIGHT, STOP, ControlError
from person_following.control.proportional import ProportionalConfig, ProportionalController
from person_following.control.search import SearchConfig, search_command

CFG = ProportionalConfig(image_width_px=640, focal_length_px=450.0, follow_distance_m=1.5)


def settled(x_px: float, d_m: float, frames: int = 100) -> tuple:
    ctrl = ProportionalController(CFG)
    for _ in range(frames):
        cmd = ctrl.command(x_px, d_m, 0.1)
    return cmd


def test_keeps_the_follow_distance():
    assert settled(320, 1.5).is_stop  # at the set distance, centred: nothing to do
    assert settled(320, 1.55).linear_mps == 0.0  # inside the deadband
    assert settled(320, 2.5).linear_mps == pytest.approx(0.5)  # 0.6/s * 1 m, capped at 0.5
    assert settled(320, 2.0).linear_mps == pytest.approx(0.3)
    assert settled(320, 1.0).linear_mps == pytest.approx(-0.2)  # reverse capped lower


def test_turns_in_proportion_to_the_bearing_and_toward_the_person():
    left = settled(200, 1.5)
    right = settled(440, 1.5)
    assert left.angular_rps > 0 and right.angular_rps < 0
    bearing = math.atan2(120, 450)
    assert left.angular_rps == pytest.approx(1.5 * bearing)
    assert settled(300, 1.5).angular_rps < left.angular_rps  # smaller offset, slower turn
    assert settled(0, 1.5).angular_rps == pytest.approx(CFG.max_angular_rps)


def test_turns_before_driving_at_someone_at_the_edge():
    centred, edge = settled(320, 3.0), settled(40, 3.0)
    assert edge.linear_mps < centred.linear_mps
    assert settled(-300, 3.0).linear_mps == 0.0  # |bearing| past turn_in_place_rad


def test_does_not_drive_toward_someone_beyond_max_follow_distance():
    assert settled(320, 6.0).linear_mps == 0.0


def test_acceleration_is_limited():
    ctrl = ProportionalController(CFG)
    speeds = [ctrl.command(320, 3.0, 0.1).linear_mps for _ in range(15)]
    steps = [b - a for a, b in zip([0.0, *speeds], speeds, strict=False)]
    assert max(steps) <= CFG.max_linear_accel_mps2 * 0.1 + 1e-9
    assert speeds[-1] == pytest.approx(CFG.max_linear_mps)
    ctrl = ProportionalController(CFG)
    turns = [ctrl.command(0, 1.5, 0.1).angular_rps for _ in range(10)]
    assert turns[0] == pytest.approx(CFG.max_angular_accel_rps2 * 0.1)


def test_a_long_gap_between_frames_does_not_allow_a_big_jump():
    ctrl = ProportionalController(CFG)
    cmd = ctrl.command(320, 3.0, 30.0)
    assert cmd.linear_mps <= CFG.max_linear_accel_mps2 * CFG.max_dt_s + 1e-9


def test_stop_and_braking_are_immediate():
    ctrl = ProportionalController(CFG)
    for _ in range(30):
        moving = ctrl.command(320, 3.0, 0.1)
    assert moving.linear_mps == pytest.approx(0.5)
    assert ctrl.limit(STOP, 0.1) == STOP  # lost / bad frame: zero at once
    again = ctrl.command(320, 3.0, 0.1)  # and starting again ramps from zero
    assert again.linear_mps == pytest.approx(0.05)
    for _ in range(30):
        ctrl.command(320, 3.0, 0.1)
    assert ctrl.command(320, 1.9, 0.1).linear_mps == pytest.approx(0.6 * 0.4)  # slows at once


def test_reversing_direction_passes_through_zero():
    ctrl = ProportionalController(CFG)
    for _ in range(30):
        ctrl.command(0, 1.5, 0.1)  # turning left hard
    cmd = ctrl.command(640, 1.5, 0.1)
    assert cmd.angular_rps == pytest.approx(-CFG.max_angular_accel_rps2 * 0.1)


def test_non_finite_measurements_stop():
    ctrl = ProportionalController(CFG)
    assert ctrl.command(math.nan, 2.0, 0.1) == STOP
    assert ctrl.command(320, math.inf, 0.1) == STOP


@pytest.mark.parametrize(
    "kwargs",
    [
        {"max_linear_mps": -0.1},
        {"follow_distance_m": 0.0},
        {"max_linear_accel_mps2": 0.0},
        {"max_follow_distance_m": 1.0},
    ],
)
def test_bad_config_is_named(kwargs):
    with pytest.raises(ControlError, match=next(iter(kwargs))):
        ProportionalConfig(**kwargs)


def test_search_turns_toward_the_side_it_left_by_for_a_bounded_time():
    cfg = SearchConfig(turn_rps=0.3, turn_time_s=3.0)
    assert search_command(LEFT, 0.5, cfg).angular_rps == pytest.approx(0.3)
    assert search_command(RIGHT, 0.5, cfg).angular_rps == pytest.approx(-0.3)
    assert search_command(LEFT, 0.5, cfg).linear_mps == 0.0  # turn in place, never drive
    assert search_command(LEFT, 3.0, cfg) == STOP  # bounded
    assert search_command(MIDDLE, 0.5, cfg) == STOP  # hidden in front: wait, do not turn
    assert search_command(LEFT, 0.5, SearchConfig(turn_rps=0.0)) == STOP  # disabled


# --- feed-forward of the target's own speed ---


def following(d_m: float, speed_mps: float, x_px: float = 320, cfg=CFG) -> float:
    ctrl = ProportionalController(cfg)
    for _ in range(100):
        cmd = ctrl.command(x_px, d_m, 0.1, speed_mps)
    return cmd.linear_mps


def test_a_walking_target_is_kept_pace_with_at_the_set_distance():
    # Without her speed the robot would stand (inside the deadband) and fall behind.
    assert following(1.5, math.nan) == 0.0
    assert following(1.5, 0.4) == pytest.approx(0.4)
    # Behind her, the proportional term closes the gap on top of her speed ...
    assert following(1.7, 0.3) == pytest.approx(0.3 + CFG.linear_gain_per_s * 0.2)
    # ... within the speed limit.
    assert following(3.0, 0.4) == pytest.approx(CFG.max_linear_mps)


def test_the_deadband_shrinks_while_the_target_walks():
    assert following(1.55, 0.0) == 0.0  # standing: the deadband keeps the robot still
    assert following(1.55, 0.3) == pytest.approx(0.3 + CFG.linear_gain_per_s * 0.05)
    assert following(1.51, 0.3) == pytest.approx(0.3)  # inside the moving deadband


def test_the_feed_forward_never_drives_backward_and_is_limited():
    ctrl = ProportionalController(CFG)
    assert ctrl.feedforward_mps(1.5, -0.4) == 0.0  # she comes closer: the P term backs off
    assert ctrl.feedforward_mps(1.5, 2.0) == CFG.max_linear_mps
    assert ctrl.feedforward_mps(1.5, math.nan) == 0.0
    assert following(1.5, -0.4) == 0.0
    assert following(1.2, -0.4) == pytest.approx(-CFG.linear_gain_per_s * 0.3)


def test_the_feed_forward_fades_as_the_target_comes_nearer():
    ctrl = ProportionalController(CFG)
    fade = CFG.feedforward_fade_m
    assert ctrl.feedforward_mps(1.5, 0.4) == pytest.approx(0.4)
    assert ctrl.feedforward_mps(1.5 - fade / 2, 0.4) == pytest.approx(0.2)
    assert ctrl.feedforward_mps(1.5 - fade, 0.4) == 0.0
    # She stopped in front of the robot but her speed is still being estimated: it backs off.
    assert following(1.5 - fade, 0.4) < 0.0


def test_the_feed_forward_keeps_the_other_limits():
    # Off to the side: turn first, even behind a walker.
    assert following(1.5, 0.4, x_px=0) == 0.0
    # Beyond max_follow_distance_m: never forward.
    assert following(CFG.max_follow_distance_m + 0.5, 0.4) == 0.0
    # Speeding up is ramped, a stop is still immediate.
    ctrl = ProportionalController(CFG)
    first = ctrl.command(320, 1.5, 0.1, 0.4)
    assert first.linear_mps == pytest.approx(CFG.max_linear_accel_mps2 * 0.1)
    for _ in range(30):
        ctrl.command(320, 1.5, 0.1, 0.4)
    assert ctrl.limit(STOP, 0.1) == STOP
    assert ctrl.command(math.nan, 1.5, 0.1, 0.4) == STOP


def test_no_feed_forward_gain_is_the_plain_proportional_controller():
    cfg = ProportionalConfig(
        image_width_px=640, focal_length_px=450.0, follow_distance_m=1.5, feedforward_gain=0.0
    )
    assert following(1.5, 0.4, cfg=cfg) == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"feedforward_gain": -0.1},
        {"feedforward_gain": math.nan},
        {"feedforward_fade_m": 0.0},
        {"moving_speed_mps": -1.0},
        {"moving_deadband_m": 0.5},  # wider than distance_deadband_m
    ],
)
def test_bad_feed_forward_config_is_named(kwargs):
    with pytest.raises(ControlError, match=next(iter(kwargs))):
        ProportionalConfig(**kwargs)

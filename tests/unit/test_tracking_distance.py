"""The target's distance: filtered over time, and not fooled by raised or spread arms;
her speed along the camera axis, from her distance and the robot's own speed."""

import math

import numpy as np
import pytest
from person_following.control.follow import (
    DistanceFilter,
    DistanceFilterConfig,
    RobotTravel,
    SpeedEstimator,
)
from person_following.ranging.distance import Calibration
from person_following.tracking.tracker import TrackingError

CAL = Calibration(focal_length_px=450.0, person_width_m=0.5)
H = 480  # image height px


def box_at(distance_m: float, arm_px: float = 0.0) -> tuple:
    """A whole-body box of a 0.5 m wide, 1.7 m tall person seen by a level lens 0.9 m up;
    ``arm_px`` widens it."""
    w = 450.0 * 0.5 / distance_m
    h = 450.0 * 1.7 / distance_m
    return (320 - w / 2, 240.0 - 450.0 * (1.7 - 0.9) / distance_m, w + arm_px, h)


def test_raised_arm_does_not_make_the_person_nearer():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        assert f.update(box_at(2.5), H, k * 0.1) == pytest.approx(2.5)
    x, y, w, h = box_at(2.5)
    arm = (x, y, w * 1.6, h)  # an arm held out: 60 % wider, same height
    assert f.update(arm, H, 1.0) == pytest.approx(2.5, rel=0.02)
    # The paper's raw Eq. 5 would have said:
    assert CAL.distance_m(w * 1.6) == pytest.approx(2.5 / 1.6)


def test_a_real_approach_changes_width_and_height_together():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        f.update(box_at(2.5), H, k * 0.1)
    assert f.update(box_at(1.8), H, 1.1) == pytest.approx(1.8, rel=0.02)


def test_a_box_cut_by_the_image_uses_the_width():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        f.update(box_at(2.5), H, k * 0.1)
    w = 450.0 * 0.5 / 1.2
    cut = (320 - w / 2, 0.0, w, 480.0)  # feet and head out of view: height says nothing
    assert f.update(cut, H, 1.1) == pytest.approx(1.2)


def near_box_at(distance_m: float, left_px: float | None = None) -> tuple:
    """A box cut at the bottom (feet out of view) of a 0.5 m wide person whose head is
    0.3 m above a level lens; ``left_px`` moves its left edge (box cut there if < 0)."""
    w = 450.0 * 0.5 / distance_m
    top = 240.0 - 450.0 * 0.3 / distance_m
    x = 320 - w / 2 if left_px is None else left_px
    if x < 0:
        w, x = w + x, 0.0  # the part left of the image is not seen
    return (x, top, w, 480.0 - top)


def test_a_box_cut_at_the_side_is_not_read_farther_than_her_head_row():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        assert f.update(near_box_at(1.5), H, k * 0.1, image_width_px=640) == pytest.approx(1.5)
    half_out = near_box_at(1.5, left_px=-75.0)  # half of her 150 px width out of view
    assert CAL.distance_m(half_out[2]) == pytest.approx(3.0)  # what Eq. 5 alone says
    assert f.update(half_out, H, 1.0, image_width_px=640) == pytest.approx(1.5, rel=0.01)
    # Nearer while cut: the head row follows her (and never reads farther than Eq. 5).
    nearer = near_box_at(1.2, left_px=-60.0)
    assert f.update(nearer, H, 1.1, image_width_px=640) == pytest.approx(1.2, rel=0.01)


def test_a_side_cut_box_without_a_learned_head_row_reads_eq5():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    half_out = near_box_at(1.5, left_px=-75.0)
    assert f.update(half_out, H, 0.0, image_width_px=640) == pytest.approx(3.0)
    # ... and the cut views teach it nothing
    assert len(f._head_rows) == 0


def test_a_side_hidden_from_the_start_reads_no_farther_than_a_short_person():
    """With the lens' height known, a box a nearer person's hides a side of from the start
    is ranged no farther than her head row says for a person safety_person_height_m tall:
    nearer, never farther. The image's side, from the start, still reads Eq. 5."""
    cfg = DistanceFilterConfig(time_constant_s=0.0, camera_height_m=1.4, person_height_m=1.55)
    x, y, w, h = near_box_at(1.5)  # her head 0.3 m above the lens: 1.7 m tall
    half = (x + w / 2, y, w / 2, h)
    nearer = [(x - 100.0, y - 40.0, 100.0 + w / 2 + 5.0, 480.0 - y + 40.0)]
    f = DistanceFilter(CAL, cfg)
    assert f.update(half, H, 0.0, 640, others_tlwh=nearer) == pytest.approx(1.5 * 0.15 / 0.3)
    half_out = near_box_at(1.5, left_px=-75.0)
    assert DistanceFilter(CAL, cfg).update(half_out, H, 0.0, 640) == pytest.approx(3.0)
    # a lens as high as the person: no bound, Eq. 5
    level = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0, camera_height_m=1.6))
    assert level.update(half, H, 0.0, 640, others_tlwh=nearer) == pytest.approx(3.0)
    with pytest.raises(TrackingError, match="camera_height_m must be >= 0"):
        DistanceFilterConfig(camera_height_m=-1.0)


def test_a_side_a_nearer_person_hides_is_cut_like_the_image_side():
    """bags/partly_hidden.bag: a nearer person's box (ending lower, taller) covers her left
    edge: her box is a part of her width, as if the image cut it there; a farther person's
    box, or one beside hers, does not cut it."""
    from person_following.boxes import side_hidden

    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        assert f.update(near_box_at(2.0), H, k * 0.1, image_width_px=640) == pytest.approx(2.0)
    x, y, w, h = near_box_at(2.0)
    part = (x + w / 2, y, w / 2, h)  # her left half behind someone nearer
    nearer = (x - 100.0, y - 40.0, 100.0 + w / 2 + 5.0, 480.0 - y + 40.0)
    farther = (x - 60.0, y + 20.0, 60.0 + w / 2 + 5.0, 100.0)
    assert side_hidden(part, [nearer]) and not side_hidden(part, [farther])
    assert not side_hidden(part, [(x - 100.0, y - 40.0, 100.0, 480.0 - y + 40.0)])  # beside
    assert not side_hidden(part, [])
    assert CAL.distance_m(part[2]) == pytest.approx(4.0)  # what Eq. 5 alone says
    got = f.update(part, H, 1.0, image_width_px=640, others_tlwh=[farther])
    assert got == pytest.approx(4.0)  # a farther box hides nothing of hers
    got = f.update(part, H, 1.1, image_width_px=640, others_tlwh=[nearer])
    assert got == pytest.approx(2.0, rel=0.01)  # her head row, learned while whole


def test_the_head_row_never_makes_her_farther():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        f.update(near_box_at(2.0), H, k * 0.1, image_width_px=640)
    # Cut at the side but wider than the head row predicts (arms out): Eq. 5, the nearer.
    x, y, w, h = near_box_at(2.0, left_px=-10.0)
    assert f.update((x, y, w * 1.5, h), H, 1.0, image_width_px=640) == pytest.approx(
        CAL.distance_m(w * 1.5)
    )


def test_low_pass_over_stamps():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.3))
    assert f.update(box_at(2.0), H, 0.0) == pytest.approx(2.0)  # first view: as measured
    d = f.update(box_at(3.0), H, 0.1)
    assert d == pytest.approx(2.0 + (1 - math.exp(-1 / 3)) * 1.0, rel=0.05)
    for k in range(2, 40):
        d = f.update(box_at(3.0), H, k * 0.1)
    assert d == pytest.approx(3.0, rel=0.01)


def test_reset_and_bounded_history():
    f = DistanceFilter(CAL, DistanceFilterConfig(aspect_window=5))
    for k in range(50):
        f.update(box_at(2.0), H, k * 0.1)
    assert len(f._aspects) == 5
    f.reset()
    assert math.isnan(f.distance_m)


def test_bad_config_is_named():
    with pytest.raises(TrackingError, match="width_tolerance"):
        DistanceFilterConfig(width_tolerance=0.0)


# --- the target's speed along the camera axis ---


def walk(
    estimator: SpeedEstimator,
    fps: float,
    seconds: float,
    d0_m: float,
    v_target_mps: float,
    v_robot_mps: float,
    t0_s: float = 0.0,
) -> float:
    """Feed ``seconds`` of frames of a target walking away at v_target from a robot
    driving at v_robot; returns the last estimate."""
    speed = math.nan
    for k in range(round(seconds * fps) + 1):
        t = k / fps
        speed = estimator.update(t0_s + t, d0_m + (v_target_mps - v_robot_mps) * t, v_robot_mps)
    return speed


def test_speed_of_a_target_walking_away_from_a_standing_robot():
    assert walk(SpeedEstimator(0.5, 3, 64), 15, 2.0, 1.5, 0.4, 0.0) == pytest.approx(0.4)


def test_speed_of_a_target_the_robot_keeps_pace_with():
    # The distance does not change: all of her speed is the robot's.
    assert walk(SpeedEstimator(0.5, 3, 64), 15, 2.0, 1.5, 0.4, 0.4) == pytest.approx(0.4)
    # The robot lags: she gains 0.1 m/s on it.
    assert walk(SpeedEstimator(0.5, 3, 64), 15, 2.0, 1.5, 0.4, 0.3) == pytest.approx(0.4)
    # She walks toward the robot, which backs away slower than she comes.
    assert walk(SpeedEstimator(0.5, 3, 64), 15, 2.0, 2.5, -0.3, -0.1) == pytest.approx(-0.3)


def test_speed_is_unknown_until_enough_samples_span_half_the_window():
    est = SpeedEstimator(0.5, 3, 64)
    assert math.isnan(est.update(0.0, 1.5, 0.0))
    assert math.isnan(est.update(0.1, 1.54, 0.0))
    assert math.isnan(est.update(0.2, 1.58, 0.0))  # three, but over 0.2 s < 0.25 s
    assert est.update(0.3, 1.62, 0.0) == pytest.approx(0.4)


def test_speed_at_a_low_frame_rate_uses_older_samples_to_make_up_the_minimum():
    # 4 fps on a busy machine: a 0.5 s window holds two frames, too few for a slope alone.
    assert walk(SpeedEstimator(0.5, 3, 64), 4, 3.0, 1.5, 0.4, 0.0) == pytest.approx(0.4)


def test_speed_follows_a_change_within_the_window():
    est = SpeedEstimator(0.5, 3, 64)
    walk(est, 15, 2.0, 1.5, 0.4, 0.0)
    d = 1.5 + 0.4 * 2.0
    assert walk(est, 15, 1.0, d, 0.0, 0.0, t0_s=2.0 + 1 / 15) == pytest.approx(0.0, abs=1e-9)


def test_speed_averages_out_noise():
    rng = np.random.default_rng(3)
    est = SpeedEstimator(1.0, 3, 64)
    errors = []
    for k in range(150):
        t = k / 15
        speed = est.update(t, 1.5 + 0.4 * t + rng.normal(0.0, 0.02), 0.0)
        if t > 1.0:
            errors.append(speed - 0.4)
    assert abs(np.mean(errors)) < 0.02 and np.std(errors) < 0.06


def test_a_gap_or_a_stamp_going_back_starts_the_speed_over():
    est = SpeedEstimator(0.5, 3, 64)
    walk(est, 15, 1.0, 1.5, 0.4, 0.0)
    assert math.isnan(est.update(5.0, 3.0, 0.0))  # 4 s unseen: her old speed says nothing
    walk(est, 15, 1.0, 1.5, 0.4, 0.0, t0_s=10.0)
    assert math.isnan(est.update(9.0, 3.0, 0.0))  # a bag replayed from the start


def test_speed_history_is_bounded_and_reset():
    est = SpeedEstimator(5.0, 3, 16)
    walk(est, 30, 4.0, 1.5, 0.4, 0.0)
    assert len(est._samples) == 16
    est.reset()
    assert math.isnan(est.speed_mps) and not est._samples


def test_the_distance_filter_gives_the_targets_speed_and_resets_it():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.3, speed_window_s=0.5))
    for k in range(31):
        t = k / 15
        # The robot drives at 0.3 m/s behind her at 0.4: she gains 0.1 m/s.
        f.update(box_at(2.0 + 0.1 * t), H, t, robot_speed_mps=0.3)
    assert f.speed_mps == pytest.approx(0.4, abs=0.01)
    f.reset()
    assert math.isnan(f.speed_mps)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"speed_window_s": 0.0}, "speed_window_s"),
        ({"speed_window_s": math.nan}, "speed_window_s"),
        ({"min_speed_samples": 1}, "min_speed_samples"),
        ({"min_speed_samples": 80, "max_speed_samples": 64}, "min_speed_samples"),
    ],
)
def test_bad_speed_config_is_named(kwargs, name):
    with pytest.raises(TrackingError, match=name):
        DistanceFilterConfig(**kwargs)


def test_robot_travel_gives_the_mean_speed_between_two_frame_stamps():
    travel = RobotTravel(max_samples=64)
    for k in range(21):  # 20 Hz speeds: standing for 0.5 s, then 0.4 m/s
        travel.add(k * 0.05, 0.0 if k < 10 else 0.4)
    assert travel.mean_speed_mps(0.0, 0.5) == pytest.approx(0.0)
    assert travel.mean_speed_mps(0.5, 1.0) == pytest.approx(0.4)
    assert travel.mean_speed_mps(0.25, 0.75) == pytest.approx(0.2)  # half standing, half driving
    assert travel.mean_speed_mps(1.0, 1.3) == pytest.approx(0.4)  # the newest speed holds ...
    assert travel.mean_speed_mps(1.0, 2.0) is None  # ... for a while only
    assert travel.mean_speed_mps(-1.0, 0.5) is None  # before anything was measured
    assert travel.mean_speed_mps(0.5, 0.5) is None
    travel.add(0.2, 1.0)  # out of order: dropped
    assert travel.mean_speed_mps(0.5, 1.0) == pytest.approx(0.4)


def test_robot_travel_is_bounded():
    travel = RobotTravel(max_samples=8)
    for k in range(100):
        travel.add(k * 0.05, 0.3)
    assert len(travel._samples) == 8
    assert travel.mean_speed_mps(0.0, 1.0) is None  # forgotten
    assert travel.mean_speed_mps(4.7, 4.95) == pytest.approx(0.3)


def test_a_keypoint_width_replaces_the_box_width_for_eq5_only():
    def first(**kw: object) -> float:  # a new filter each: no history to guard a pose by
        f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
        return f.update(arms_out, H, 0.0, image_width_px=640, **kw)

    x, y, w, h = near_box_at(1.5)
    arms_out = (x - 40, y, w + 80, h)  # her arms widen the box by 80 px
    assert first() == pytest.approx(CAL.distance_m(w + 80))
    assert first(pose_width_px=w) == pytest.approx(1.5)
    # An unusable keypoint width is no width: the box's.
    for bad in (None, 0.0, math.nan):
        assert first(pose_width_px=bad) == pytest.approx(CAL.distance_m(w + 80))


def test_a_box_stopping_just_short_of_the_bottom_is_not_a_whole_body():
    """YOLO's box of legs cut by the image's bottom can end a few rows above it; her
    learned width/height ratio times that cut height would read her far too far."""
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        f.update(box_at(2.5), H, k * 0.1)  # whole body: the ratio is learned
    w = 450.0 * 0.5 / 1.1
    short = (320 - w / 2, 30.0, w, 445.0)  # ends at row 475 of 480, legs cut
    assert f.update(short, H, 1.1) == pytest.approx(1.1)


def test_a_walking_target_is_not_lagged_by_the_low_pass():
    """Walking away at 1 m/s, a 0.3 s low-pass alone reads 0.3 m short; the raw distances'
    slope x the time constant adds that back."""
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.3))
    fps = 15.0
    for k in range(31):
        true_m = 2.0 + k / fps
        d = f.update(box_at(true_m), H, k / fps)
    assert d == pytest.approx(true_m, rel=0.02)
    # Standing again: the slope falls to 0, so does the correction.
    for k in range(31, 61):
        d = f.update(box_at(true_m), H, k / fps)
    assert d == pytest.approx(true_m, rel=0.01)


def test_a_target_who_stops_after_a_walk_is_not_read_past_where_she_stands():
    """Walking in at 1 m/s, then standing at 1.5 m: the slope of the walk stays in the
    speed window for a while after she stops, and added back in full it read her nearer
    than every raw distance did (walk_in_man: 7 % where the raw read 3.4 %)."""
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.3))
    fps = 15.0
    for k in range(31):  # 3.5 m -> 1.5 m
        d = f.update(box_at(3.5 - 2.0 * k / 30), H, k / fps)
    for k in range(31, 61):  # standing: every raw distance is 1.5 m
        d = f.update(box_at(1.5), H, k / fps)
        assert d >= 1.5 * (1 - 1e-9)
    assert d == pytest.approx(1.5, rel=0.01)


def widened(box: tuple, factor: float, top_shift_px: float = 0.0) -> tuple:
    """``box`` widened by ``factor`` about its centre, its top moved down by ``top_shift_px``."""
    x, y, w, h = box
    return (x - w * (factor - 1) / 2, y + top_shift_px, w * factor, h - top_shift_px)


def stand(f: DistanceFilter, d_m: float, t0_s: float = 0.0, n: int = 15) -> float:
    """``n`` frames at 15 fps of her standing at ``d_m``; the stamp after the last."""
    for k in range(n):
        assert f.update(near_box_at(d_m), H, t0_s + k / 15, image_width_px=640) == (
            pytest.approx(d_m)
        )
    return t0_s + n / 15


def test_a_phone_held_up_moves_her_distance_by_less_than_5_percent_and_never_farther():
    """Her box 25 % wider (a phone, a ball held up before the chest) while her head row
    stays put: a pose, not a distance. Eq. 5 alone would read her 20 % nearer."""
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    t = stand(f, 1.5)
    up = widened(near_box_at(1.5), 1.25)
    assert CAL.distance_m(up[2]) == pytest.approx(1.2)
    for k in range(30):  # 2 s holding it
        d = f.update(up, H, t + k / 15, image_width_px=640)
        assert 1.5 * 0.95 < d <= 1.5 and f.pose_held and f.cue == "pose_held"
    # Held longer than max_pose_hold_s (3 s): the width ranges her again, nearer: safe.
    late = t + f.cfg.max_pose_hold_s + 0.5
    assert f.update(up, H, late, image_width_px=640) == pytest.approx(1.2)
    # A step back (or a turn) reads farther: taken as it is.
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    t = stand(f, 1.5)
    d = f.update(widened(near_box_at(1.5), 0.8), H, t, image_width_px=640)
    assert d == pytest.approx(1.5 / 0.8) and not f.pose_held


def test_a_walker_whose_box_top_stays_put_is_not_held_where_she_was():
    """hold_up, walking in at 1.2 m/s: SSDLite's box top stayed within a few rows, and a few
    width readings 5-9 % near flattened the walk, so the ball he raised at 2.1 m looked like
    a pose of one who stood. Held where he had been, he read 10 % far. The raw distance's
    rate tells a walk from a stand."""
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    top = 150.0  # her box's top, 70-90 rows above the horizon, does not follow her in
    fps, speed = 15.0, 0.75
    for k in range(31):  # a ball raised before his chest from frame 15: the box 10 % wider
        true_m = 4.0 - speed * k / fps
        w = 450.0 * 0.5 * (1.1 if k >= 15 else 1.0) / true_m
        d = f.update((320 - w / 2, top, w, 480 - top), H, k / fps, image_width_px=640)
        assert d <= true_m * (1 + 1e-9) and not f.pose_held


def test_a_head_that_moves_lets_the_width_range_her():
    # She crouches: her head row drops by a third, her width stays: the width ranges her.
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    t = stand(f, 1.5)
    crouched = widened(near_box_at(1.5), 1.0, top_shift_px=30.0)
    assert f.update(crouched, H, t, image_width_px=640) == pytest.approx(1.5)
    assert not f.pose_held
    # She walks in from 2 m to 1.4 m: width and head row change together.
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(20):
        d = 2.0 - 0.03 * k
        assert f.update(near_box_at(d), H, k / 15, image_width_px=640) == pytest.approx(d)


def test_legs_her_mask_shows_cut_are_no_whole_body_whatever_the_box_says():
    """walk_far_narrow at 2.6 m: SSDLite's box ended 28 px above the image's bottom while
    her legs went on below it; her learned width/height ratio times that short box read her
    13 % too far. Her mask showing the legs cut (ground.CUT) keeps the width."""
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        f.update(box_at(2.5), H, k * 0.1)  # whole body: the ratio is learned
    w = 450.0 * 0.5 / 2.0
    short = (320 - w / 2, 150.0, w, 300.0)  # ends at row 450: looks like feet
    assert f.update(short, H, 1.1) > 2.3  # read by the short box's height
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        f.update(box_at(2.5), H, k * 0.1)
    assert f.update(short, H, 1.1, legs_cut=True) == pytest.approx(2.0)


def _her_feet_range_her(f: DistanceFilter, fps: float, too_far: float) -> None:
    """Frames 15-17 of a walk away at 1 m/s from 2 m, ranged by her feet: each within 2 %."""
    from person_following.ranging.learned import GROUND, Range

    for k in range(15, 18):
        true_m = 2.0 + k / fps

        def by_feet(width: float, d: float = true_m) -> Range:
            return Range(d, 0.02, GROUND)

        d = f.update(widened(box_at(true_m), 1 / too_far), H, k / fps, range_fn=by_feet)
        assert d == pytest.approx(true_m, rel=0.02) and f.cue == GROUND


def test_her_first_range_by_her_own_feet_corrects_what_the_calibrations_width_said():
    """walk_far_narrow: walking away from 1.5 m she was ranged by the calibrated person's
    width (she is 0.85x as wide: 18 % too far) until her feet came into view. The low-pass
    and its lag correction carried that into her first ground frames (13 % too far); the
    history is rescaled by the ratio the first ground frame shows."""
    from person_following.ranging.learned import CALIBRATION_WIDTH

    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.3))
    fps, too_far = 15.0, 1.18
    for k in range(15):
        true_m = 2.0 + k / fps  # walking away at 1 m/s
        f.update(widened(box_at(true_m), 1 / too_far), H, k / fps)  # Eq. 5, the calibration
    assert f.cue == CALIBRATION_WIDTH
    assert f.distance_m == pytest.approx(true_m * too_far, rel=0.03)
    _her_feet_range_her(f, fps, too_far)
    assert f.speed_mps == pytest.approx(1.0, rel=0.1)  # her speed, not 1.18 m/s


def test_the_rescale_starts_from_the_calibrated_width_as_it_was_given_at_its_near_end():
    """With a ground plane the target's calibrated-width range comes at its near end (the
    ranger's unlearned_scale): her first ground frame rescales the history by the ratio of
    the ranges as given, not of Eq. 5's, or she would read that scale near for a while."""
    from person_following.ranging.learned import CALIBRATION_WIDTH, Range

    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.3))
    fps, too_far, scale = 15.0, 1.18, 0.8
    for k in range(15):
        true_m = 2.0 + k / fps

        def by_calibration(width: float) -> Range:
            d = CAL.distance_m(width) * scale
            return Range(d, 0.25 * d, CALIBRATION_WIDTH)

        f.update(widened(box_at(true_m), 1 / too_far), H, k / fps, range_fn=by_calibration)
    assert f.distance_m == pytest.approx(true_m * too_far * scale, rel=0.03)
    _her_feet_range_her(f, fps, too_far)

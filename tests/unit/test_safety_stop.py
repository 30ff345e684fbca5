"""Everyone is an obstacle: the safety check in the control layer (control.safe_command,
control.PeopleMotion) and its place in the pipeline, for both controllers. No master."""

import math

import pytest
from person_following import params
from person_following.control.command import Command, ControlError
from person_following.control.motion import PeopleMotion
from person_following.control.proportional import ProportionalController
from person_following.control.regions import RegionController
from person_following.control.safety import (
    SAFETY_BACK,
    SAFETY_SLOW,
    SAFETY_STOP,
    Obstacle,
    SafetyConfig,
    obstacle_distance_m,
    safe_command,
    too_near,
)

CFG = SafetyConfig()  # 0.8 m personal space, path 0.6 m wide, 1 s ahead
FORWARD = Command(0.6, 0.0, "forward")


def test_someone_far_ahead_does_not_slow_the_robot():
    assert safe_command(FORWARD, [Obstacle(2.0, 0.0)], CFG) is FORWARD


def test_it_slows_before_the_line_and_the_cut_keeps_the_distance():
    out = safe_command(FORWARD, [Obstacle(1.2, 0.0)], CFG)
    assert out.safety == SAFETY_SLOW
    # In one second at this speed it stays at least personal_space_m from her.
    assert 0.0 < out.linear_mps <= 1.2 - CFG.personal_space_m + 1e-9
    assert out.linear_mps >= 0.3  # slowed, not stopped: she is 0.4 m beyond the line


def test_it_stops_at_the_line_and_still_turns_in_place():
    want = Command(0.6, 0.4, "forward-left")
    out = safe_command(want, [Obstacle(0.78, 0.05)], CFG)
    assert out.linear_mps == 0.0 and out.safety == SAFETY_STOP
    assert out.angular_rps == 0.4 and out.label == "left"


def test_whoever_it_is_the_nearer_the_slower():
    speeds = [safe_command(FORWARD, [Obstacle(d, 0.0)], CFG).linear_mps for d in (1.4, 1.1, 0.9)]
    assert speeds[0] > speeds[1] > speeds[2] > 0.0


def test_beside_the_path_is_not_in_the_way():
    assert safe_command(FORWARD, [Obstacle(0.7, 0.9)], CFG) is FORWARD
    assert safe_command(FORWARD, [Obstacle(0.7, -0.9)], CFG) is FORWARD


def test_someone_walking_into_the_path_is_stopped_for_before_she_is_in_it():
    # 1.2 m ahead, 1 m to the right, walking left at 1 m/s: in the path within a second.
    crossing = Obstacle(1.0, -1.0, 0.0, 1.0)
    assert safe_command(FORWARD, [crossing], CFG).linear_mps < 0.3
    standing = Obstacle(1.0, -1.0)
    assert safe_command(FORWARD, [standing], CFG) is FORWARD


def test_a_turning_path_sees_who_it_turns_toward():
    # Someone ahead on the left, outside the straight path but on a left arc's.
    person = [Obstacle(0.85, 0.45)]
    assert safe_command(FORWARD, person, CFG) is FORWARD
    assert safe_command(Command(0.6, 0.8, "forward-left"), person, CFG).safety


def test_backing_away_and_standing_are_never_cut():
    back = Command(-0.2, 0.0, "backward")
    assert safe_command(back, [Obstacle(0.5, 0.0)], CFG) is back
    turn = Command(0.0, 0.5, "left")
    assert safe_command(turn, [Obstacle(0.5, 0.0)], CFG) is turn


def test_giving_way_backs_it_away_whatever_the_controller_wants():
    stand = Command(0.0, 0.0, "stop")
    for want in (FORWARD, stand, Command(0.0, 0.5, "left"), Command(-0.05, 0.0, "backward")):
        out = safe_command(want, [Obstacle(0.5, 0.05)], CFG, give_way=True)
        assert (out.linear_mps, out.angular_rps) == (-CFG.give_way_mps, 0.0)
        assert out.safety == SAFETY_BACK
    # Backing faster already: kept. Without give_way (nobody too near, or no target): kept.
    fast = Command(-0.3, 0.0, "backward")
    assert safe_command(fast, [Obstacle(0.5, 0.0)], CFG, give_way=True) is fast
    assert safe_command(stand, [Obstacle(0.5, 0.0)], CFG) is stand
    off = SafetyConfig(give_way_mps=0.0)
    out = safe_command(FORWARD, [Obstacle(0.5, 0.0)], off, give_way=True)
    assert out.linear_mps == 0.0 and out.safety == SAFETY_STOP


def test_too_near_is_inside_personal_space_in_the_path_only():
    assert too_near([Obstacle(0.5, 0.05)], CFG)
    at_line = CFG.personal_space_m - 0.02  # inside the band at the line: no dithering
    assert not too_near([Obstacle(at_line, 0.0)], CFG)
    assert not too_near([Obstacle(0.3, CFG.half_width_m + 0.1)], CFG)  # beside the path
    assert not too_near([Obstacle(-0.3, 0.0)], CFG)  # behind (a remembered one)
    assert not too_near([], CFG)


def test_someone_within_turning_reach_stops_the_turn_too():
    out = safe_command(Command(0.3, 0.5, "forward-left"), [Obstacle(0.3, 0.0)], CFG)
    assert out.is_stop and out.safety == SAFETY_STOP


def test_personal_space_zero_turns_it_off():
    off = SafetyConfig(personal_space_m=0.0)
    assert safe_command(FORWARD, [Obstacle(0.5, 0.0)], off) is FORWARD


@pytest.mark.parametrize(
    "field", ["personal_space_m", "robot_width_m", "path_margin_m", "lookahead_s"]
)
def test_bad_safety_values_are_refused(field):
    with pytest.raises(ControlError, match=field):
        SafetyConfig(**{field: -1.0})


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("personal_space_m", -0.5),
        ("safety_lookahead_s", 0.0),
        ("safety_others_width_ratio", 1.5),
        ("give_way_mps", 0.9),
    ],
)
def test_bad_safety_parameters_are_named(name, value):
    p = params.resolve({name: value})
    with pytest.raises(params.ParamError, match=name):
        params.validate(p)


def test_the_parameters_reach_the_pipeline():
    p = params.resolve({"personal_space_m": 1.1, "robot_width_m": 0.4})
    cfg = params.safety_config(p)
    assert cfg.personal_space_m == 1.1 and cfg.half_width_m == pytest.approx(0.45)


def test_people_motion_takes_the_robot_s_own_motion_out():
    motion = PeopleMotion(CFG)
    fps = 15.0
    out = []
    for k in range(15):
        t = k / fps
        # The robot drives at 0.5 m/s toward a person standing 3 m ahead and someone
        # walking left at 1 m/s, 2 m ahead.
        out = motion.update(t, [(1, 3.0 - 0.5 * t, 0.0), (2, 2.0 - 0.5 * t, -1.0 + t)], 0.5, 0.0)
    standing, walking = out
    assert math.hypot(standing.forward_mps, standing.lateral_mps) < 0.05
    assert walking.lateral_mps == pytest.approx(1.0, abs=0.05)
    assert walking.forward_mps == pytest.approx(0.0, abs=0.05)


def test_people_motion_forgets_who_left_and_a_gap():
    motion = PeopleMotion(CFG)
    for k in range(10):
        motion.update(k / 15, [(1, 2.0, 0.1 * k), (2, 1.0, 0.0)], 0.0, 0.0)
    assert set(motion._seen) == {1, 2}
    motion.update(10 / 15, [(2, 1.0, 0.0)], 0.0, 0.0)
    assert set(motion._seen) == {2}
    (o,) = motion.update(10.0, [(2, 1.0, 0.0)], 0.0, 0.0)  # a long gap: no velocity yet
    assert o.forward_mps == 0.0 and o.lateral_mps == 0.0 and not o.moving_known


def test_someone_just_seen_at_the_side_may_be_stepping_in():
    # First sight of someone 0.8 m ahead and 0.7 m to the side: not measured yet, so the
    # check assumes they walk in; once measured standing, they are out of the way.
    new = Obstacle(0.8, -0.7, moving_known=False)
    assert safe_command(FORWARD, [new], CFG).linear_mps == 0.0
    assert safe_command(FORWARD, [Obstacle(0.8, -0.7)], CFG) is FORWARD


def test_both_controllers_remember_what_was_sent():
    prop = ProportionalController()
    prop.command(320.0, 3.0, 0.1)
    prop.applied(Command(0.0, 0.0, "stop", SAFETY_STOP))
    # Speeding up again starts from the stop, within the acceleration limit.
    again = prop.command(320.0, 3.0, 0.1)
    assert again.linear_mps <= prop.cfg.max_linear_accel_mps2 * 0.1 + 1e-9
    RegionController().applied(FORWARD)  # Table 1 keeps nothing, but has the interface


def test_the_robot_s_own_reaction_time_is_driven_first():
    # 1.2 m ahead: at rest it may drive 0.4 m/s; already driving 0.6 m/s it drives on
    # ~0.18 m before a cut acts, so it must slow more.
    at_rest = safe_command(FORWARD, [Obstacle(1.2, 0.0)], CFG, robot_speed_mps=0.0)
    moving = safe_command(FORWARD, [Obstacle(1.2, 0.0)], CFG, robot_speed_mps=0.6)
    assert moving.linear_mps < at_rest.linear_mps
    assert moving.linear_mps <= 1.2 - 0.6 * CFG.reaction_s - CFG.personal_space_m + 1e-9


IMAGE_PX = (640, 480)
FOCAL_PX = 450.0


def test_a_box_cut_at_the_side_and_the_top_is_someone_very_near():
    # woman_red 0.55 m away, stepping in from the right: her box is a 269 px slice of her,
    # cut at the top, the bottom and the right side; Eq. 5 reads it 1.0 m.
    box = (371.0, 0.0, 269.0, 480.0)
    d = obstacle_distance_m(box, 1.0, IMAGE_PX, FOCAL_PX, CFG)
    # Her head is above the image: nearer than a 1.55 m person's head at the top row.
    top_row_m = FOCAL_PX * (CFG.person_height_m - CFG.camera_height_m) / (IMAGE_PX[1] / 2)
    assert d == pytest.approx(top_row_m) and d < CFG.personal_space_m
    # Cut at the side with the head in view: the head row; a whole box: Eq. 5 as it is.
    side = (500.0, 150.0, 140.0, 330.0)
    head_row_m = FOCAL_PX * (CFG.person_height_m - CFG.camera_height_m) / (240.0 - 150.0)
    assert obstacle_distance_m(side, 2.0, IMAGE_PX, FOCAL_PX, CFG) == pytest.approx(head_row_m)
    whole = (250.0, 150.0, 140.0, 300.0)
    assert obstacle_distance_m(whole, 2.0, IMAGE_PX, FOCAL_PX, CFG) == 2.0


def test_a_far_person_at_the_side_with_head_and_feet_in_view_is_ranged_by_their_height():
    """man_grey ~5 m away, leaving the view at the left side in `crossing` (the node's box):
    his head row, just above the horizon, read 1.2 m, and he stayed a ghost in the robot's
    path for 2 s after he left. His whole height is in the box: far, as he is."""
    box = (0.0, 183.0, 64.0, 191.0)
    head_row_m = FOCAL_PX * (CFG.person_height_m - CFG.camera_height_m) / (240.0 - 183.0)
    by_height_m = FOCAL_PX * CFG.person_height_m / 191.0
    assert head_row_m < CFG.memory_range_m < by_height_m
    assert obstacle_distance_m(box, 5.0, IMAGE_PX, FOCAL_PX, CFG) == pytest.approx(by_height_m)
    # Eq. 5 nearer still (a wide box) is kept: the nearer reading counts.
    assert obstacle_distance_m(box, 3.0, IMAGE_PX, FOCAL_PX, CFG) == 3.0
    # His feet cut by the bottom: the head row, as before.
    cut = (0.0, 183.0, 64.0, 297.0)
    assert obstacle_distance_m(cut, 5.0, IMAGE_PX, FOCAL_PX, CFG) == pytest.approx(head_row_m)


def test_someone_coming_in_at_the_image_side_counts_as_stepping_in_until_seen_whole():
    """woman_red stepping in from the right in `crossing` (the node's sightings, 7.5 fps):
    while her box is cut by the image's side its head row puts her ~0.8 m away, then in
    full view Eq. 5 reads 1.3 m. Taken together the two read as her walking away at 2 m/s
    and nothing was cut while she walked into the path. Cut sightings give no velocity."""
    dt = 0.133
    cut = [(0.78, -0.48), (0.81, -0.475), (0.81, -0.43)]
    whole = [(1.32, -0.47), (1.32, -0.40), (1.29, -0.36)]
    motion, naive = PeopleMotion(CFG), PeopleMotion(CFG)
    for k, (f, lat) in enumerate(cut + whole):
        at_side = {2} if k < len(cut) else set()
        out = motion.update(k * dt, [(2, f, lat)], 0.0, 0.0, at_side)
        taken = naive.update(k * dt, [(2, f, lat)], 0.0, 0.0)
        if k < len(cut) + 2:  # cut, or too few sightings in full view: may be stepping in
            assert not out[0].moving_known
            # Taken as on the axis within the second: what keeps 0.8 m from her then.
            sent = safe_command(FORWARD, out, CFG)
            assert sent.safety in (SAFETY_SLOW, SAFETY_STOP)
            assert sent.linear_mps <= max(0.0, f - CFG.personal_space_m) / CFG.lookahead_s + 1e-9
    # Measured from the sightings in full view only: crossing, in the path 1.3 m ahead.
    (o,) = out
    assert o.moving_known and o.lateral_mps > 0.3  # toward the left, across the path
    assert abs(o.forward_mps) < 0.3
    slowed = safe_command(FORWARD, out, CFG)
    assert slowed.safety in (SAFETY_SLOW, SAFETY_STOP) and slowed.linear_mps < 0.5
    # The failure: every sighting at face value, she "walks away" and is not stopped for.
    assert taken[0].forward_mps > 1.0
    assert safe_command(FORWARD, taken, CFG) is FORWARD


def test_someone_seen_walking_out_at_the_image_side_is_still_walking_out():
    """Measured crossing in full view, then cut by the left side as she walks out: her
    velocity is the one measured, so she is not taken for someone stepping back in (the
    robot stood 2 s for woman_red after she had gone), and once gone she is predicted on."""
    motion = PeopleMotion(CFG)
    dt = 1 / 15
    for k in range(10):  # in full view, 1.1 m ahead, crossing to the left at 1 m/s
        out = motion.update(k * dt, [(2, 1.1, 0.1 + k * dt)], 0.0, 0.0)
    for k in range(10, 14):  # her box cut by the left side, its centre lagging behind her
        out = motion.update(k * dt, [(2, 1.1, 0.5 + 0.3 * (k - 10) * dt)], 0.0, 0.0, {2})
    (o,) = out
    assert o.moving_known and o.lateral_mps == pytest.approx(1.0, abs=0.05)
    assert safe_command(FORWARD, out, CFG) is FORWARD
    (ghost,) = motion.update(14 * dt, [], 0.0, 0.0)  # out of view: walking on, out
    assert ghost.moving_known and ghost.lateral_m > 0.5
    assert safe_command(FORWARD, [ghost], CFG) is FORWARD


def test_a_near_box_ending_just_above_the_image_bottom_counts_as_cut_there():
    # YOLO's box of woman_blue 1.0 m away, her legs cut by the image's bottom: it ends at
    # row 472 of 480, and is narrow (Eq. 5: 1.17 m). Her head row says nearer.
    box = (198.0, 161.0, 230.0, 311.0)
    head_row_m = FOCAL_PX * (CFG.person_height_m - CFG.camera_height_m) / (240.0 - 161.0)
    d = obstacle_distance_m(box, 1.17, IMAGE_PX, FOCAL_PX, CFG)
    assert d == pytest.approx(head_row_m) and d < 1.0
    # Far, the same box shape is a whole person: Eq. 5 as it is.
    assert obstacle_distance_m(box, 2.5, IMAGE_PX, FOCAL_PX, CFG) == 2.5

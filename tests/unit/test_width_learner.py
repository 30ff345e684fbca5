"""Each track's own width (ranging/learned.py): learned where the feet row ranges it, used
when the feet leave the view, and the two cues fused so that they err near."""

import math

import pytest
from person_following.ranging.distance import Calibration, CalibrationError
from person_following.ranging.ground import CUT, FeetRow, GroundCamera
from person_following.ranging.learned import (
    CALIBRATION_WIDTH,
    GROUND,
    LEARNED_WIDTH,
    Range,
    Ranger,
    RangingConfig,
    WidthLearner,
    fuse,
)

F_PX, H_M, IMAGE = 450.0, 1.4, (640, 480)
CAL = Calibration(
    focal_length_px=F_PX, person_width_m=0.5, ground=GroundCamera(F_PX, IMAGE[1] / 2.0, H_M)
)


SCALE = RangingConfig().unlearned_scale


def box_at(d_m: float, width_m: float, height_m: float = 1.7) -> tuple[float, ...]:
    """A person's tlwh box on the bags' level camera (f 450 px, lens 1.4 m up)."""
    w, h = F_PX * width_m / d_m, F_PX * height_m / d_m
    bottom = 240.0 + F_PX * H_M / d_m
    return (320.0 - w / 2, bottom - h, w, h)


def test_the_median_is_learned_and_an_outlier_does_not_move_it():
    learner = WidthLearner(RangingConfig(window=10, min_views=5, outlier_gate=0.15))
    for w in (0.60, 0.61, 0.59, 0.60, 0.62):
        assert learner.learn(7, w)
    before = learner.width_m(7)
    assert before == pytest.approx(0.60)
    assert not learner.learn(7, 0.95)  # an arm held out widened the box
    assert not learner.learn(7, 0.30)  # a feet row drawn short
    assert learner.width_m(7) == before


def test_nothing_is_used_before_min_views_and_bad_values_are_not_learned():
    learner = WidthLearner(RangingConfig(min_views=3))
    assert learner.width_m(1) is None
    for bad in (math.nan, math.inf, 0.0, -0.5):
        assert not learner.learn(1, bad)
    learner.learn(1, 0.5)
    learner.learn(1, 0.5)
    assert learner.width_m(1) is None


def test_the_state_is_bounded_in_tracks_and_views():
    learner = WidthLearner(RangingConfig(window=4, min_views=1, max_tracks=3))
    for track in range(10):
        for _ in range(20):
            learner.learn(track, 0.5)
    assert len(learner) == 3
    assert learner.width_m(0) is None and learner.width_m(9) == 0.5
    assert [len(views) for views in learner._views[9]] == [4, 0]


def test_a_wider_person_is_ranged_by_her_own_width_once_her_feet_were_seen():
    ranger = Ranger(CAL)
    width_m = 0.65  # 30 % wider than the calibrated 0.5 m
    for d in (6.0, 5.5, 5.0, 4.5, 4.0, 3.5, 3.0):
        r = ranger.range(3, box_at(d, width_m), IMAGE)
        # Before her width is learned, the calibration's (30 % off, sigma 25 %) pulls a little.
        assert r.cue == GROUND and r.distance_m == pytest.approx(d, rel=0.03)
    near = box_at(1.6, width_m)
    assert near[1] + near[3] > IMAGE[1]  # her feet are below the image
    r = ranger.range(3, near, IMAGE)
    assert r.cue == LEARNED_WIDTH and r.distance_m == pytest.approx(1.6, rel=0.01)
    # Someone never seen with their feet in view: the calibration's width, as before.
    stranger = ranger.range(4, near, IMAGE)
    assert stranger.cue == CALIBRATION_WIDTH
    assert stranger.distance_m == pytest.approx(1.6 * 0.5 / width_m, rel=0.01)


def test_a_narrower_stranger_whose_feet_are_not_in_view_is_not_read_farther_than_she_is():
    """Nothing of her own ranges her (feet below the frame, no width learned): the calibrated
    person's width at the near end of how adults differ; 0.85x as wide she read 18 % far by
    Eq. 5. Without a ground plane (the paper's Eq. 5, its calibrated person followed) the
    width is the calibration's as it is."""
    narrow = box_at(1.8, 0.5 * 0.85)
    assert narrow[1] + narrow[3] > IMAGE[1]  # her feet are below the image
    r = Ranger(CAL).range(1, narrow, IMAGE, followed=True)
    assert r.cue == CALIBRATION_WIDTH and r.distance_m <= 1.8
    assert r.distance_m == pytest.approx(1.8 / 0.85 * SCALE, rel=1e-6)
    paper = Calibration(focal_length_px=F_PX, person_width_m=0.5)
    by_eq5 = Ranger(paper).range(1, narrow, IMAGE, followed=True)
    assert by_eq5.distance_m == pytest.approx(1.8 / 0.85, rel=1e-6)
    # Someone else keeps Eq. 5 as is (the safety check makes its own near-side guess).
    assert Ranger(CAL).range(1, narrow, IMAGE).distance_m == pytest.approx(1.8 / 0.85)
    # Where her feet are in view they range her, with the calibrated width fused as it is.
    far = Ranger(CAL).range(2, box_at(4.0, 0.5 * 0.85), IMAGE, followed=True)
    assert far.cue == GROUND and far.distance_m == pytest.approx(4.0, rel=0.03)
    with pytest.raises(CalibrationError, match="unlearned_scale"):
        RangingConfig(unlearned_scale=1.2)


def test_hidden_feet_fall_back_to_the_width_and_never_raise():
    ranger = Ranger(CAL)
    far = box_at(4.0, 0.5)
    in_front = box_at(1.8, 0.5)
    r = ranger.range(1, far, IMAGE, others_tlwh=[in_front])
    assert r.cue == CALIBRATION_WIDTH and r.distance_m == pytest.approx(4.0, rel=0.01)
    assert len(ranger.widths) == 0  # nothing learned from a hidden foot
    for odd in [(0, 0, 0, 0), (10, 470, 30, 5), (0, -50, 640, 600)]:
        assert ranger.range(2, odd, IMAGE).distance_m > 0


def test_no_width_is_learned_from_a_box_whose_side_a_nearer_person_hides():
    """Her feet in view, but a nearer person's box covers her left side: her box is the part
    of her beside them, and her width learned from it would read her too far once her feet
    leave the view."""
    ranger = Ranger(CAL)
    for d in (5.0, 4.5, 4.0, 3.5, 3.0):
        x, y, w, h = box_at(d, 0.5)
        seen = (x + 0.2 * w, y, 0.8 * w, h)  # her right 80 %
        nx, ny, nw, nh = box_at(2.0, 0.5)
        nearer = (seen[0] + 0.15 * seen[2] - nw, ny, nw, IMAGE[1] - ny)  # covers her side
        r = ranger.range(5, seen, IMAGE, others_tlwh=[nearer])
        assert r.cue == GROUND and r.distance_m == pytest.approx(d, rel=0.03)
    assert ranger.widths.width_m(5) is None
    # Alone, the same boxes teach her width.
    for d in (5.0, 4.5, 4.0, 3.5, 3.0):
        x, y, w, h = box_at(d, 0.5)
        ranger.range(6, (x + 0.2 * w, y, 0.8 * w, h), IMAGE)
    assert ranger.widths.width_m(6) == pytest.approx(0.4, rel=0.03)


def test_without_a_camera_height_the_width_alone_as_today():
    ranger = Ranger(Calibration(focal_length_px=F_PX, person_width_m=0.5))
    r = ranger.range(1, box_at(4.0, 0.65), IMAGE)
    assert r.cue == CALIBRATION_WIDTH and r.distance_m == pytest.approx(4.0 * 0.5 / 0.65)
    assert len(ranger.widths) == 0


def test_fusion_weighs_by_sigma_and_errs_near_when_the_cues_disagree():
    ground, width = Range(4.0, 0.1, GROUND), Range(4.2, 0.3, CALIBRATION_WIDTH)
    fused = fuse(ground, width, 2.0)
    assert 4.0 < fused.distance_m < 4.05 and fused.cue == GROUND
    assert fused.sigma_m < 0.1
    far_ground = Range(5.0, 0.1, GROUND)  # a feet row drawn short reads far
    assert fuse(far_ground, Range(4.0, 0.2, LEARNED_WIDTH), 2.0).distance_m == 4.0


@pytest.mark.parametrize("field", ["window", "max_tracks", "outlier_gate", "agree_sigmas"])
def test_bad_config_is_named(field):
    with pytest.raises(CalibrationError, match=field.split("_")[0]):
        RangingConfig(**{field: 0})


def test_a_sharp_feet_row_ranges_where_the_box_bottom_is_short_and_its_widths_win():
    """The mask's feet row (ground.FeetRow, 1.5 px) in place of a box bottom drawn 20 px
    short (which alone reads 3.0 m as 3.6 m); once min_views widths from sharp rows are in,
    they alone give the width, whatever the box's bottom taught before."""
    ranger = Ranger(CAL)
    for _ in range(8):  # rough views first: the box's bottom 20 px short reads her far
        x, y, w, h = box_at(3.0, 0.5)
        rough = ranger.range(1, (x, y, w, h - 20.0), IMAGE)
        assert rough.distance_m > 3.3
    assert ranger.widths.width_m(1) > 0.55  # 3.6 m x her 75 px / f: too wide
    x, y, w, h = box_at(3.0, 0.5)
    short = (x, y, w, h - 20.0)
    true_row = y + h
    for _ in range(5):
        sharp = ranger.range(1, short, IMAGE, feet_row=FeetRow(true_row, 1.5))
        assert sharp.cue == GROUND and sharp.distance_m == pytest.approx(3.0, rel=0.01)
    assert ranger.widths.width_m(1) == pytest.approx(0.5, rel=0.01)
    # A given row far from the box's bottom is not this box's feet: the box's bottom.
    odd_row = ranger.feet_row(short, IMAGE[1], given=FeetRow(true_row + 80.0, 1.5))
    odd = ranger.ground_range(odd_row)
    assert odd.distance_m == pytest.approx(rough.distance_m, rel=0.05)
    # The mask saying her legs go on below the frame: no feet row, whatever the box says.
    assert ranger.ground_range(ranger.feet_row(short, IMAGE[1], given=CUT)) is None
    # A width held from an earlier frame is not learned from.
    before = ranger.widths.width_m(1)
    for _ in range(10):
        ranger.range(1, short, IMAGE, 200.0, feet_row=FeetRow(true_row, 1.5), learn=False)
    assert ranger.widths.width_m(1) == before


def test_sharp_and_rough_views_are_gated_apart():
    learner = WidthLearner(RangingConfig(min_views=3))
    for _ in range(5):
        learner.learn(1, 0.60)  # from a box's bottom
    assert learner.width_m(1) == pytest.approx(0.60)
    # 0.50 is 17 % off the rough median, but a sharp view is gated against sharp ones only.
    for _ in range(3):
        assert learner.learn(1, 0.50, sharp=True)
    assert learner.width_m(1) == pytest.approx(0.50)
    assert not learner.learn(1, 0.70, sharp=True)  # 40 % off the sharp median: refused


def test_a_width_the_floor_raised_above_the_body_does_not_outvote_her_feet():
    """walk_in_man at 3-3.7 m: the box took in a roof, the silhouette's floor of the box
    raised his width 9-11 % above his body's, and the nearer cue (the width) was taken
    although his feet row agreed with his body. A raised width is a bound: its sigma grows
    by the raise, and the feet row ranges him. A width as measured still errs near."""
    ranger = Ranger(CAL)
    for d in (5.0, 4.6, 4.2, 3.8, 3.4):
        x, y, w, h = box_at(d, 0.5)
        ranger.range(1, (x, y, w, h), IMAGE, feet_row=FeetRow(y + h, 1.5))
    assert ranger.widths.width_m(1) == pytest.approx(0.5, rel=0.01)
    x, y, w, h = box_at(3.0, 0.5)
    row = FeetRow(y + h, 1.5)
    body_px, raised_px = w, 1.2 * w  # the floor: 20 % wider than his body
    as_measured = ranger.range(1, (x, y, w, h), IMAGE, raised_px, feet_row=row, learn=False)
    assert as_measured.cue == LEARNED_WIDTH and as_measured.distance_m < 2.6  # the nearer
    raised = ranger.range(
        1, (x, y, w, h), IMAGE, raised_px, feet_row=row, learn=False, measured_px=body_px
    )
    assert raised.cue == GROUND and raised.distance_m == pytest.approx(3.0, rel=0.01)
    by_width = ranger.width_range(1, raised_px, body_px)
    assert by_width.sigma_m / by_width.distance_m == pytest.approx(math.hypot(0.05, 0.2))
    # A measured width wider than the one used (not raised) adds nothing.
    assert ranger.width_range(1, w, 2 * w).sigma_m == ranger.width_range(1, w).sigma_m
    # A feet row drawn far (hidden feet) still loses to a width as measured.
    far_row = FeetRow(y + h - 25.0, 1.5)
    assert ranger.range(1, (x, y, w, h), IMAGE, w, feet_row=far_row, learn=False).distance_m < 3.1


def walk_in(ranger: Ranger, key: int, width_m: float, d_m: float, frames: int) -> float:
    """``frames`` frames at 10 fps of ``key`` standing at ``d_m``, feet in view (sharp rows);
    the stamp (s) of the last."""
    for i in range(frames):
        box = box_at(d_m, width_m)
        ranger.range(key, box, IMAGE, feet_row=FeetRow(box[1] + box[3], 1.5), stamp_s=i * 0.1)
    return (frames - 1) * 0.1


def test_a_feet_row_30_px_short_is_refused_and_does_not_move_the_range_farther():
    ranger = Ranger(CAL)
    t = walk_in(ranger, 5, 0.5, 3.0, 10)  # standing at 3 m: her width learned (0.5 m)
    learned = ranger.widths.width_m(5)
    box = box_at(3.0, 0.5)
    short = FeetRow(box[1] + box[3] - 30.0, 1.5)  # a dark shoe, a coat's hem: 3.5 m
    assert CAL.ground.distance_m(short.row_px) == pytest.approx(3.5, rel=0.01)
    for i in range(1, 6):  # half a second of it
        r = ranger.range(5, box, IMAGE, feet_row=short, stamp_s=t + 0.1 * i)
        assert r.cue == LEARNED_WIDTH and r.distance_m <= 3.0 * 1.001
    assert ranger.widths.width_m(5) == learned  # nothing learned from the refused rows
    # Without stamps (no history to gate by) the row is taken as before: the gate did it.
    assert Ranger(CAL).range(5, box, IMAGE, feet_row=short).distance_m > 3.4


def test_feet_that_come_into_view_beyond_a_calibrated_width_range_are_within_its_doubt():
    """A wide person ranged near by the calibrated width (someone else's, +-25 %), whose feet
    then come into view: the step from that range is within its doubt, so her feet range her
    from the first frame (a stranger locked at 3.5 m read 28 % near by it, and her feet were
    refused for as long as they stayed in view)."""
    ranger, width_m = Ranger(CAL), 0.6  # 20 % wider: the calibrated width reads her near
    for i in range(5):
        ranger.range(6, box_at(3.1, width_m), IMAGE, stamp_s=0.1 * i)  # feet hidden
    box = box_at(3.0, width_m)
    r = ranger.range(6, box, IMAGE, feet_row=FeetRow(box[1] + box[3], 1.5), stamp_s=0.5)
    assert r.cue == GROUND and r.distance_m == pytest.approx(3.0, rel=0.01)


def test_feet_rows_a_jump_beyond_a_sure_range_are_trusted_after_a_while():
    """Against her own learned width (5 %) a feet row 3 m farther a tenth of a second later
    is refused, and the nearer ranges her, until its rows have moved as a walker's for a
    second (trust_after_s)."""
    ranger = Ranger(CAL)
    t = walk_in(ranger, 6, 0.5, 3.0, 10)
    cues = []
    for i in range(1, 21):  # a track that reappears at 6 m and stands there
        box = box_at(6.0, 0.5)
        feet = FeetRow(box[1] + box[3], 1.5)
        r = ranger.range(6, box, IMAGE, feet_row=feet, stamp_s=t + 0.1 * i)
        assert r.distance_m <= 6.0 * 1.01
        cues.append(r.cue)
    assert cues[0] == LEARNED_WIDTH and cues[-1] == GROUND
    assert cues.index(GROUND) >= 9  # refused for about trust_after_s


def test_a_width_from_fewer_views_than_min_views_ranges_nearer_by_its_doubt():
    """A person locked at 3.5 m, her feet in view for two frames with her silhouette: near,
    those two views range her, nearer by what their few add to a learned width's sigma,
    rather than her box's width learned from other boxes. Five views: as learned."""
    cfg = RangingConfig()
    for views, near_by in ((1, math.sqrt(5) - 1), (2, math.sqrt(5 / 2) - 1), (5, 0.0)):
        ranger, body_m = Ranger(CAL, cfg), 0.45
        for i, d in enumerate((3.3, 3.2, 3.1, 3.0, 2.9)[:views]):
            box = box_at(d, 0.65)
            ranger.range(
                9, box, IMAGE, F_PX * body_m / d, feet_row=FeetRow(box[1] + box[3], 1.5),
                stamp_s=0.1 * i, kind="silhouette",
            )  # fmt: skip
        r = ranger.range(
            9, box_at(1.6, 0.65), IMAGE, F_PX * body_m / 1.6, stamp_s=0.1 * views,
            kind="silhouette",
        )  # fmt: skip
        assert r.cue == LEARNED_WIDTH
        expected = 1.6 * (1.0 - cfg.learned_width_sigma * near_by)
        assert r.distance_m == pytest.approx(expected, rel=1e-3)
        assert r.distance_m <= 1.6 * 1.001  # never farther


def test_a_box_width_learned_far_does_not_range_her_silhouette_farther():
    """Box widths (padding, a stride, a coat's hem) are wider than the body's silhouette:
    a width learned from one is not used for the other. A person whose box width was
    learned from 5.5 m on, whose silhouette is measured only from 3.5 m on, is ranged by her
    box until her silhouette's own width is learned, then by that."""
    ranger, box_m, body_m = Ranger(CAL), 0.65, 0.45
    t = 0.0
    for i, d in enumerate((5.5, 5.2, 4.9, 4.6, 4.3, 4.0, 3.8)):  # box only, feet in view
        t = 0.1 * i
        box = box_at(d, box_m)
        ranger.range(8, box, IMAGE, feet_row=FeetRow(box[1] + box[3], 1.5), stamp_s=t)
    assert ranger.widths.width_m(8) == pytest.approx(box_m, rel=0.01)
    near = box_at(1.6, box_m)
    body_px = F_PX * body_m / 1.6
    # The silhouette of the near frame, before any of hers was learned: the box's width.
    r = ranger.range(8, near, IMAGE, body_px, stamp_s=t + 0.1, kind="silhouette", learn=False)
    assert r.cue == LEARNED_WIDTH and r.distance_m == pytest.approx(1.6, rel=0.01)
    # Ranged by the box's learned width, her silhouette alone would read her 44 % far:
    assert distance_m_of(body_px, box_m) > 1.6 * 1.4
    # Her silhouette's width, learned while her feet range her, then ranges her near.
    for d in (3.5, 3.3, 3.1, 2.9, 2.7, 2.5, 2.3, 2.1, 2.0, 1.9):
        t += 0.1
        box = box_at(d, box_m)
        ranger.range(
            8, box, IMAGE, F_PX * body_m / d, feet_row=FeetRow(box[1] + box[3], 1.5),
            stamp_s=t, kind="silhouette",
        )  # fmt: skip
    r = ranger.range(8, near, IMAGE, body_px, stamp_s=t + 0.1, kind="silhouette")
    assert r.cue == LEARNED_WIDTH and r.distance_m == pytest.approx(1.6, rel=0.01)
    assert ranger.widths.width_m(8) == pytest.approx(box_m, rel=0.01)  # the box's apart


def test_a_box_width_unlike_his_body_does_not_range_him_farther_than_the_calibration():
    """A box's width is not the body's: SSDLite's box of a man grew 1.45x in one frame at
    3.3 m, and his box's width, learned from such boxes, read him 16 % far near. Before his
    silhouette's width is learned, the nearer of his box by its learned width and his
    silhouette by the calibrated person's width ranges him."""
    ranger, box_m, body_m = Ranger(CAL), 0.45, 0.5
    for i, d in enumerate((5.5, 5.2, 4.9, 4.6, 4.3, 4.0)):  # box only, feet in view
        box = box_at(d, box_m)
        ranger.range(8, box, IMAGE, feet_row=FeetRow(box[1] + box[3], 1.5), stamp_s=0.1 * i)
    grown = box_at(1.6, box_m * 1.45)  # the same box width learned, a box 1.45x as wide
    by_box = distance_m_of(grown[2], box_m)
    assert by_box < 1.6 * 0.75  # the grown box reads near: it ranges him (the nearer)
    r = ranger.range(8, grown, IMAGE, F_PX * body_m / 1.6, stamp_s=1.0, kind="silhouette")
    assert r.cue == LEARNED_WIDTH and r.distance_m == pytest.approx(by_box, rel=1e-6)
    narrow = box_at(1.6, box_m * 0.7)  # a box narrower than the one learned: reads far
    r = ranger.range(8, narrow, IMAGE, F_PX * body_m / 1.6, stamp_s=1.1, kind="silhouette")
    assert r.cue == CALIBRATION_WIDTH  # his silhouette by the calibrated width is nearer
    assert r.distance_m == pytest.approx(1.6, rel=1e-6) and r.distance_m < distance_m_of(
        narrow[2], box_m
    )


def distance_m_of(width_px: float, width_m: float) -> float:
    """Eq. 5 on the test camera."""
    return F_PX * width_m / width_px

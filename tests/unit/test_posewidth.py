"""posewidth's rules on keypoints laid out by hand: when the box stays the width, what is
learned, and the bounds that keep a wrong keypoint from reading a person too far; and
TargetWidth, the node's cadence, on a real photo."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest
from person_following.detection.keypoints import (
    LANDMARKS,
    BodyKeypoints,
    Keypoint,
    PoseLandmarker,
)
from person_following.ranging.posewidth import (
    PoseWidthConfig,
    PoseWidthError,
    PoseWidthState,
    TargetWidth,
    clean_pose,
    pose_width_px,
)

CLOSE_RANGE = Path(__file__).resolve().parents[1] / "data" / "closerange"

IMAGE_W = 640


def body(
    shoulders_px: float = 60.0,
    arms: str = "down",
    score: float = 0.99,
    hips: bool = True,
    cx: float = 320.0,
    torso_px: float = 120.0,
) -> BodyKeypoints:
    """A person facing the camera, shoulders at y=150, hips ``torso_px`` below them."""
    half = shoulders_px / 2
    pts = {name: Keypoint(cx, 100.0, score) for name in LANDMARKS}
    pts["left_shoulder"] = Keypoint(cx + half, 150.0, score)
    pts["right_shoulder"] = Keypoint(cx - half, 150.0, score)
    hip_score = score if hips else 0.05
    pts["left_hip"] = Keypoint(cx + half * 0.7, 150.0 + torso_px, hip_score)
    pts["right_hip"] = Keypoint(cx - half * 0.7, 150.0 + torso_px, hip_score)
    for side, sign in (("left", 1), ("right", -1)):
        if arms == "down":
            elbow, wrist = (cx + sign * half, 210.0), (cx + sign * half, 260.0)
        elif arms == "out":
            elbow, wrist = (cx + sign * (half + 50), 160.0), (cx + sign * (half + 100), 160.0)
        else:  # "front": forearms raised, hands before the chest (a phone, a cup)
            elbow, wrist = (cx + sign * half, 220.0), (cx + sign * 8, 190.0)
        pts[f"{side}_elbow"] = Keypoint(*elbow, score)
        pts[f"{side}_wrist"] = Keypoint(*wrist, score)
    return BodyKeypoints(pts, 1.0)


def box(width_px: float, cx: float = 320.0) -> tuple[float, float, float, float]:
    return (cx - width_px / 2, 60.0, width_px, 400.0)


def test_the_poses_are_told_apart():
    cfg = PoseWidthConfig()
    assert clean_pose(body(arms="down"), cfg)
    assert not clean_pose(body(arms="out"), cfg)
    assert not clean_pose(body(arms="front"), cfg)
    # Limbs the network does not see do not make a pose unclean.
    assert clean_pose(body(arms="out", score=0.3), PoseWidthConfig(min_score=0.2))


def test_without_confident_shoulders_the_box_is_the_width():
    state = PoseWidthState()
    assert pose_width_px(box(200), None, state, IMAGE_W) == 200
    assert pose_width_px(box(200), body(arms="out", score=0.5), state, IMAGE_W) == 200
    assert "no confident shoulders" in state.last_reason
    assert not state.shoulders.learned


def test_clean_views_learn_the_ratio_and_keep_the_box():
    state = PoseWidthState()
    for _ in range(3):
        assert pose_width_px(box(108), body(60, "down"), state, IMAGE_W) == 108
    assert state.shoulders.learned and state.shoulders.value == pytest.approx(1.8)
    assert state.torso.value == pytest.approx(108 / 120)
    # Arms out at the same distance: the box doubles, the width stays near the clean one,
    # a little wider (near_margin: erring near), never narrower.
    width = pose_width_px(box(216), body(60, "out"), state, IMAGE_W)
    assert 108 <= width <= 108 * 1.2
    assert "arms widen the box" in state.last_reason


def test_shoulders_measured_narrow_never_read_farther_than_min_keep_allows():
    state = PoseWidthState()
    for _ in range(3):
        pose_width_px(box(108), body(60, "down"), state, IMAGE_W)
    # Arms out, the box doubled, the shoulders and hips measured 40 % narrow and short:
    # the keypoints may narrow the box by at most min_keep_learned...
    width = pose_width_px(box(216), body(36, "out", torso_px=72), state, IMAGE_W)
    assert width == pytest.approx(state.cfg.min_keep_learned * 216)
    # ...and by at most min_keep while only the shoulders are learned (hips not seen).
    state1 = PoseWidthState()
    for _ in range(3):
        pose_width_px(box(108), body(60, "down", hips=False), state1, IMAGE_W)
    width = pose_width_px(box(216), body(36, "out", hips=False), state1, IMAGE_W)
    assert width == pytest.approx(state1.cfg.min_keep * 216)
    # Only the shoulders narrow (the torso right): the wider torso estimate holds.
    width = pose_width_px(box(216), body(36, "out"), state, IMAGE_W)
    assert width == pytest.approx(108 / 120 * 120 * 1.15)


def test_hands_before_the_chest_keep_the_box_the_arms_do_not_span():
    # A phone or a cup: the forearms raised inside the shoulders. Whatever widened the box
    # is not where the arms are, and shoulders measured narrow in such frames:
    # the box stays (too near, never too far), learned ratio or not.
    state = PoseWidthState()
    for _ in range(3):
        pose_width_px(box(108), body(60, "down"), state, IMAGE_W)
    assert pose_width_px(box(160), body(42, "front", torso_px=84), state, IMAGE_W) == 160
    assert "do not explain" in state.last_reason


def test_the_network_failing_at_close_range_is_not_learned_nor_believed():
    # distance_sweep at 0.9 m: both shoulders within 20 px in a 265 px box, score 0.9+.
    state = PoseWidthState()
    for _ in range(5):
        assert pose_width_px(box(265), body(16, "down"), state, IMAGE_W) == 265
    assert not state.shoulders.learned
    assert pose_width_px(box(265), body(16, "front"), state, IMAGE_W) == 265


def test_before_any_clean_view_the_high_priors_leave_a_neutral_box_alone():
    # box / shoulders 1.9, arms hanging or hidden: the prior (2.0 x 1.15) is wider: the box.
    state = PoseWidthState()
    assert pose_width_px(box(114), body(60, "front"), state, IMAGE_W) == 114
    # Arms out, box 4 x the shoulders (the footballer): narrowed, down to min_keep at most.
    width = pose_width_px(box(240), body(60, "out", hips=False), state, IMAGE_W)
    assert width == pytest.approx(max(2.0 * 60 * 1.15, 0.7 * 240))


def test_a_box_cut_by_the_image_side_is_not_learned():
    state = PoseWidthState()
    for _ in range(5):
        assert pose_width_px((0.0, 60.0, 90.0, 400.0), body(60, cx=45), state, IMAGE_W) == 90
    assert not state.shoulders.learned


def test_the_state_is_bounded_and_resets():
    state = PoseWidthState(PoseWidthConfig(window=5, min_views=2))
    for w in range(100, 160):
        pose_width_px(box(w), body(60, "down"), state, IMAGE_W)
    assert state.shoulders.value == pytest.approx(157 / 60)  # the last five: 155..159
    state.reset()
    assert not state.shoulders.learned and state.shoulders.value == state.cfg.prior_ratio


@pytest.mark.parametrize(
    "bad",
    [
        {"min_score": 0.0},
        {"min_keep": 1.5},
        {"near_margin": -0.1},
        {"prior_ratio": float("nan")},
        {"window": 2, "min_views": 3},
        {"min_arm_span": 0.0},
        {"learn_ratio_range": (3.0, 1.2)},
    ],
)
def test_bad_config_values_are_named(bad):
    with pytest.raises(PoseWidthError, match=next(iter(bad)) if len(bad) == 1 else "min_views"):
        PoseWidthConfig(**bad)


def test_frames_without_keypoints_hold_the_last_correction_briefly():
    state = PoseWidthState()  # hold_frames 2, hold_tolerance 0.1
    narrowed = pose_width_px(box(240), body(60, "out", hips=False), state, IMAGE_W)
    assert narrowed < 240
    factor = narrowed / 240
    # The network runs every third frame: the two between keep the correction...
    assert pose_width_px(box(240), None, state, IMAGE_W) == pytest.approx(240 * factor)
    assert pose_width_px(box(230), None, state, IMAGE_W) == pytest.approx(230 * factor)
    # ...not a third, and never once the box has moved (arms back down: the box shrinks).
    assert pose_width_px(box(240), None, state, IMAGE_W) == 240
    pose_width_px(box(240), body(60, "out", hips=False), state, IMAGE_W)
    assert pose_width_px(box(120), None, state, IMAGE_W) == 120


class CountingLandmarker(PoseLandmarker):
    """The real network, counting its calls."""

    calls = 0

    def keypoints(self, frame_bgr, box_tlwh):
        self.calls += 1
        return super().keypoints(frame_bgr, box_tlwh)


def test_the_node_runs_the_network_every_third_frame_on_real_photos():
    frame = cv2.imread(str(CLOSE_RANGE / "messi5.jpg"))
    kicking = (82, 65, 364, 262)  # arms out: the keypoints narrow this box
    landmarker = CountingLandmarker(threads=2)
    target = TargetWidth(landmarker, every_n_frames=3)
    widths = [target.width_px(frame, kicking) for _ in range(6)]
    assert landmarker.calls == 2
    assert all(w == pytest.approx(widths[0]) for w in widths) and widths[0] < 0.9 * 364
    # A box the network cannot take is a frame without keypoints, not an error.
    target.reset()
    assert target.width_px(frame, (10, 10, 1, 50)) == 1.0
    assert "keypoints failed" in target.state.last_reason
    with pytest.raises(PoseWidthError, match="every_n_frames"):
        TargetWidth(landmarker, every_n_frames=0)

"""MediaPipe's pose landmark network in our detector's box (detection.keypoints), on real
photos, and its model file checked as every other model is."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from person_following.detection import DetectorError, prepare
from person_following.detection.keypoints import (
    Keypoint,
    PoseLandmarker,
    band_width_px,
    body_rows_px,
    roi_square,
    silhouette_profile_px,
    silhouette_rows_px,
)


def silhouette_width_px(mask, to_frame, box, *rows):  # noqa: ANN001, ANN201
    """The band's width, as PoseLandmarker.keypoints measures it."""
    return band_width_px(silhouette_rows_px(mask, to_frame, box, *rows)[1])


SET = Path(__file__).resolve().parents[1] / "data" / "closerange"
PERSON_JPG = Path("/usr/share/darknet/data/person.jpg")
WOMAN_TLWH = (183, 100, 92, 282)  # SSDLite's box of the woman in darknet's person.jpg
FACING_TLWH = (3, 32, 370, 477)  # the astronaut, facing the camera (set.yaml)


@pytest.fixture(scope="module")
def landmarker():
    return PoseLandmarker(threads=2)


def test_the_woman_standing_has_her_shoulders_and_hips_in_place(landmarker):
    kp = landmarker.keypoints(cv2.imread(str(PERSON_JPG)), WOMAN_TLWH)
    x, y, w, h = WOMAN_TLWH
    assert kp.pose_score > 0.9 and kp.shoulder_score > 0.9 and kp.hip_score > 0.9
    p = kp.points
    for name in ("left_shoulder", "right_shoulder", "left_hip", "right_hip"):
        assert x <= p[name].x_px <= x + w, (name, p[name])
    # Upright: shoulders in the top third of her box, above the hips, the head above both.
    shoulder_y = (p["left_shoulder"].y_px + p["right_shoulder"].y_px) / 2
    hip_y = (p["left_hip"].y_px + p["right_hip"].y_px) / 2
    assert y < p["nose"].y_px < shoulder_y < y + h / 3 < hip_y < y + 2 * h / 3
    # Shoulders about a quarter of a standing adult's height apart (here 47 px of 282).
    assert 0.12 * h < kp.shoulder_width_px < 0.3 * h
    assert 0.8 * w > kp.shoulder_width_px


def test_people_facing_the_camera_have_their_left_on_the_image_right(landmarker):
    frame = cv2.imread(str(SET / "astronaut.jpg"))
    kp = landmarker.keypoints(frame, FACING_TLWH)
    assert kp.points["left_shoulder"].x_px > kp.points["right_shoulder"].x_px
    assert kp.shoulder_score > 0.9


def test_an_upper_body_cut_by_the_frame_gets_a_crop_reaching_below_it(landmarker):
    frame = cv2.imread(str(SET / "grace_hopper.jpg"))
    box = (1, 12, 507, 587)  # head and shoulders, the box on the frame's bottom edge
    cx, cy, side = roi_square(box, frame.shape[0])
    assert cy > box[1] + box[3] / 2 and side > 2 * box[3]  # the body goes on below
    kp = landmarker.keypoints(frame, box)
    # Her shoulders span most of the frame's width (the crop around the box alone
    # put them at her face, ~120 px apart).
    assert kp.shoulder_score > 0.8 and kp.shoulder_width_px > 0.55 * box[2]
    assert kp.points["left_shoulder"].y_px > 300  # below her chin, not at her face


def test_bad_boxes_and_frames_are_refused(landmarker):
    frame = cv2.imread(str(PERSON_JPG))
    for box in [(0, 0, 0, 10), (1, 2, float("nan"), 4), (1, 2, 3)]:
        with pytest.raises(DetectorError):
            landmarker.keypoints(frame, box)
    with pytest.raises(DetectorError):
        landmarker.keypoints(np.zeros((480, 640), np.uint8), WOMAN_TLWH)
    # A box far outside the frame is only zeros to the network: no confident shoulders.
    kp = landmarker.keypoints(frame, (5000, 5000, 90, 280))
    assert kp.shoulder_score < 0.5


def test_the_model_file_is_checked_by_sha256(tmp_path):
    good = prepare.pose_landmark_path()
    assert prepare.sha256_file(good) == prepare.POSE_LANDMARK_SHA256
    bad = tmp_path / "pose_landmark_full.tflite"
    shutil.copyfile(good, bad)
    with open(bad, "r+b") as f:
        f.seek(1000)
        f.write(b"\x00" * 16)
    with pytest.raises(DetectorError, match="corrupt.*make setup"):
        prepare.checked(bad, prepare.POSE_LANDMARK_SHA256)
    with pytest.raises(DetectorError, match="missing.*make setup"):
        PoseLandmarker(model_path=prepare.checked(tmp_path / "none.tflite", "0"))


def test_a_file_that_is_no_tflite_model_is_one_clear_error(tmp_path):
    junk = tmp_path / "junk.tflite"
    junk.write_bytes(b"not a flatbuffer" * 100)
    with pytest.raises(DetectorError, match="cannot load pose model"):
        PoseLandmarker(model_path=junk)


def test_the_silhouette_width_is_the_masks_in_frame_pixels():
    """A mask of a 40-column-wide body (probability 1 inside, 0 outside) in a crop shown
    at 2 frame px per input px: 80 px wide; one stray 100-column row does not set it (a
    percentile of the rows), and rows outside the box do not count."""
    mask = np.zeros((256, 256), np.float32)
    mask[60:200, 100:140] = 1.0
    mask[70, 60:160] = 1.0  # one outstretched arm's row
    mask[230:250, 0:256] = 1.0  # below the box
    to_frame = np.array([[2.0, 0.0, 10.0], [0.0, 2.0, 20.0]])  # frame = 2 * input + shift
    box = (10 + 2 * 100, 20 + 2 * 60, 80, 2 * 140)  # the body's own box
    assert silhouette_width_px(mask, to_frame, box) == pytest.approx(80.0, abs=0.5)
    assert np.isnan(silhouette_width_px(np.zeros((256, 256), np.float32), to_frame, box))


def test_the_profile_is_the_bands_width_bin_by_bin_and_none_for_a_bin_the_frame_cuts():
    """Frame px = input px. Shoulders on row 100, knees on row 200: ten bins of 10 rows.
    The chest (rows 100-149) is 60 px wide, below it 40 px; a bin reaching below the last
    row in view (the frame's bottom at 175) is not measured (nan), nor the partial one."""
    mask = np.zeros((256, 256), np.float32)
    mask[100:150, 90:150] = 1.0
    mask[150:210, 100:140] = 1.0
    identity = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    box = (80.0, 90.0, 80.0, 130.0)
    rows, widths = silhouette_rows_px(mask, identity, box, 100.0, 200.0)
    assert rows[0] == 100 and rows[-1] == 199 and len(rows) == len(widths) == 100
    whole = silhouette_profile_px(rows, widths, 100.0, 200.0, 220.0)
    assert whole == pytest.approx([60.0] * 5 + [40.0] * 5, abs=0.5)
    cut = silhouette_profile_px(rows, widths, 100.0, 200.0, 175.0)
    assert cut[:7] == pytest.approx([60.0] * 5 + [40.0] * 2, abs=0.5)
    assert all(math.isnan(v) for v in cut[7:])  # bin 7 (rows 170-179) reaches below 175
    assert all(math.isnan(v) for v in silhouette_profile_px(rows, widths, 100.0, 100.0, 220.0))


def test_the_silhouette_is_the_body_from_the_shoulders_to_the_knees_not_what_is_beside_it():
    """Frame px = input px. A 40 px body (rows 60-199) whose shoulders are on row 80:
    - above the shoulders, a 120 px wide blob joined to the head (a roof the network took
      for him) does not count once the rows start at the shoulders;
    - a blob beside the body, 20 px or more (over 10 % of the box) away, is not the body;
    - arms hanging 3 px from it are (the gap bridged);
    - rows below the knees do not count: a wide skirt of mask at the feet does not set it;
    - an edge counts to where the probability crosses 0.5 (a hard edge: half a pixel out)."""
    mask = np.zeros((256, 256), np.float32)
    mask[60:200, 100:140] = 1.0
    mask[40:100, 60:180] = 1.0  # behind the head and shoulders
    box = (60.0, 40.0, 120.0, 160.0)
    identity = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert silhouette_width_px(mask, identity, box) == pytest.approx(120.0, abs=0.5)
    assert silhouette_width_px(mask, identity, box, 100.0) == pytest.approx(40.0, abs=0.5)
    mask[110:150, 40:70] = 1.0  # beside the body, 20 px from the arm below (30 from it)
    assert silhouette_width_px(mask, identity, box, 100.0) == pytest.approx(40.0, abs=0.5)
    mask[110:190, 90:97] = 1.0  # an arm hanging 3 px from the body
    mask[110:190, 143:150] = 1.0  # and the other
    assert silhouette_width_px(mask, identity, box, 100.0) == pytest.approx(60.0, abs=0.5)
    mask[170:200, 60:180] = 1.0  # below the knees (row 170)
    assert silhouette_width_px(mask, identity, box, 100.0, 170.0) == pytest.approx(60.0, abs=0.5)
    soft = np.zeros((256, 256), np.float32)
    soft[60:200, 100:140] = 1.0
    soft[60:200, 140] = 0.75  # linear between pixel centres, 0.5 is crossed at 140 + 1/3
    assert silhouette_width_px(soft, identity, box) == pytest.approx(40 + 5 / 6, abs=0.01)


def test_the_body_rows_are_the_shoulders_to_one_torso_below_the_hips_when_confident():
    def points(shoulder_y: float, hip_y: float, score: float = 0.9) -> dict:
        rows = {"left_shoulder": shoulder_y, "right_shoulder": shoulder_y + 4.0}
        rows |= {"left_hip": hip_y, "right_hip": hip_y}
        return {name: Keypoint(0.0, y, score) for name, y in rows.items()}

    box = (0.0, 100.0, 80.0, 300.0)
    assert body_rows_px(points(150.0, 250.0), box) == (150.0, 350.0)  # hips 250 + (250 - 150)
    assert body_rows_px(points(150.0, 250.0, score=0.3), box) == (None, None)
    assert body_rows_px(points(300.0, 350.0), box) == (None, None)  # shoulders in the lower half
    assert body_rows_px(points(150.0, 120.0), box) == (150.0, None)  # hips above: failed
    assert body_rows_px(points(150.0, float("nan")), box) == (150.0, None)
    assert body_rows_px(points(float("nan"), 250.0), box) == (None, None)


def test_the_woman_standing_has_a_silhouette_inside_her_box(landmarker):
    kp = landmarker.keypoints(cv2.imread(str(PERSON_JPG)), WOMAN_TLWH)
    # Narrower than SSDLite's box (its padding), wider than her shoulders (her arms).
    assert kp.shoulder_width_px < kp.silhouette_width_px < WOMAN_TLWH[2]

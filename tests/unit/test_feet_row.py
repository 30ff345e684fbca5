"""The feet row where the mask ends short of the feet (detection.keypoints.feet_row_px): the
lowest foot landmark below the mask's end is the row, on known points and on a real bag
frame whose shoes are painted the dark floor's colour."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from person_following.detection import keypoints
from person_following.detection.keypoints import (
    FOOT_LANDMARKS,
    Keypoint,
    PoseLandmarker,
    feet_row_px,
)
from person_following.io.bagio import read_frames

BAGS = Path(__file__).resolve().parents[2] / "bags"
F_PX, CY_PX, H_M = 450.0, 240.0, 1.4  # bags/people/people.yaml's camera
BOX = (300.0, 150.0, 60.0, 250.0)  # feet at row 400


def feet(row_px: float, score: float = 0.8) -> dict[str, Keypoint]:
    return {n: Keypoint(320.0, row_px - 3.0 * (i % 2), score) for i, n in enumerate(FOOT_LANDMARKS)}


def test_a_foot_landmark_below_a_short_mask_is_the_row():
    assert feet_row_px(380.0, feet(400.0), BOX, 480) == 400.0  # a dark shoe: 20 px short


def test_the_mask_stays_the_row_where_the_landmarks_agree_or_are_unsure():
    assert feet_row_px(400.4, feet(402.0), BOX, 480) == 400.4  # within FOOT_BELOW_MASK_PX
    assert feet_row_px(400.4, feet(395.0), BOX, 480) == 400.4  # landmarks above: the mask
    assert feet_row_px(380.0, feet(400.0, score=0.1), BOX, 480) == 380.0
    # Far below the box (past the mask's search) or in the frame's bottom: not feet.
    assert feet_row_px(380.0, feet(460.0), BOX, 480) == 380.0
    assert feet_row_px(380.0, feet(478.0), BOX, 490) == 380.0


def test_cut_and_missing_mask_rows_are_kept():
    assert feet_row_px(math.inf, feet(400.0), BOX, 480) == math.inf
    assert math.isnan(feet_row_px(math.nan, feet(400.0), BOX, 480))


def dark_shoes(frame: np.ndarray, box: list[float]) -> np.ndarray:
    """``frame`` with the bottom 7 % of the person in ``box`` (shoes, ankles) painted the
    floor's colour just below her feet: a dark shoe on a dark floor."""
    out = frame.copy()
    x, y, w, h = (int(round(v)) for v in box)
    floor = np.median(out[y + h + 3 : y + h + 8, x : x + w].reshape(-1, 3), axis=0)
    band = out[y + h - int(0.07 * h) : y + h + 2, x : x + w].astype(int)
    person = np.abs(band - floor).sum(axis=2) > 30
    band[person] = floor
    out[y + h - int(0.07 * h) : y + h + 2, x : x + w] = band.astype(np.uint8)
    return out


@pytest.mark.parametrize("index", [0, 40])  # walk_in_man at 6.0 m and about 3.5 m
def test_dark_shoes_on_a_dark_floor_do_not_move_the_feet_row_up(index, monkeypatch):
    frame = next(f for i, f in enumerate(read_frames(BAGS / "walk_in_man.bag")) if i == index)
    person = frame.truth["people"][0]
    true_row = CY_PX + F_PX * H_M / person["distance_m"]
    painted = dark_shoes(frame.frame_bgr, person["box_tlwh"])
    landmarker, box = PoseLandmarker(threads=2), tuple(person["box_tlwh"])
    row = landmarker.keypoints(painted, box).feet_row_px - true_row
    with monkeypatch.context() as m:
        m.setattr(keypoints, "FOOT_SCORE", 2.0)  # no foot landmark counts: the mask alone
        mask_row = landmarker.keypoints(painted, box).feet_row_px - true_row
    print(f"{person['distance_m']:.2f} m: feet row {row:+.1f} px, the mask's {mask_row:+.1f} px")
    assert mask_row <= -6.0  # the shoes painted out: the mask ends short (reads far)
    assert -6.0 <= row <= 6.0

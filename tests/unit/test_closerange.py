"""The real close-range set (tests/data/closerange): real photos of people near the camera,
in several poses, objects held in front of the body. The node's default detector, at the
default threshold, must find every person; a person's width must not jump between poses,
neither the box's nor the pose width (box + MediaPipe keypoints, posewidth), and the
keypoints must narrow a box the arms widen without ever reading anyone farther than
posewidth's bound."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest
import yaml
from person_following import params
from person_following.boxes import iou_tlwh
from person_following.detection import make_detector
from person_following.detection.keypoints import PoseLandmarker
from person_following.ranging.posewidth import PoseWidthState, pose_width_px

SET = Path(__file__).resolve().parents[1] / "data" / "closerange"
SPEC = yaml.safe_load((SET / "set.yaml").read_text())
MATCH_IOU = 0.3
MAX_POSE_WIDTH_RATIO = 1.15  # one person, one distance, two poses


@pytest.fixture(scope="module")
def detections():
    p = params.resolve({})
    # At ~confidence (the "high" threshold), not the tracker's lower one.
    det = make_detector(params.detector_config(dict(p, target_policy="nearest")))
    return {
        item["file"]: det.detect(cv2.imread(str(SET / item["file"]))) for item in SPEC["images"]
    }


@pytest.fixture(scope="module")
def pose_widths(detections):
    """{(file, person index): (box width, pose width)}, each person's own first frame:
    a fresh state, so the priors and not a learned ratio decide (the harder case)."""
    landmarker = PoseLandmarker(threads=2)
    out = {}
    for item in SPEC["images"]:
        frame = cv2.imread(str(SET / item["file"]))
        for j, box in enumerate(item["people"]):
            best = _best(detections[item["file"]], box).box_tlwh
            kp = landmarker.keypoints(frame, best)
            width = pose_width_px(best, kp, PoseWidthState(), frame.shape[1])
            out[item["file"], j] = (best[2], width)
    return out


def _best(dets, box):
    return max(dets, key=lambda d: iou_tlwh(d.box_tlwh, box), default=None)


@pytest.mark.parametrize("item", SPEC["images"], ids=lambda i: i["file"])
def test_every_person_is_found_at_the_default_threshold(detections, item):
    dets = detections[item["file"]]
    for box in item["people"]:
        best = _best(dets, box)
        assert best is not None and iou_tlwh(best.box_tlwh, box) >= MATCH_IOU, (item, dets)


def _series(widths_of) -> dict[str, list[float]]:
    widths: dict[str, list[float]] = {}
    for item in SPEC["images"]:
        for j, name in enumerate(item.get("series", [])):
            widths.setdefault(name, []).append(widths_of(item, j))
    assert len(widths) >= 2 and all(len(w) >= 2 for w in widths.values())
    return widths


def test_width_between_poses_stays_within_bounds(detections):
    widths = _series(lambda item, j: _best(detections[item["file"]], item["people"][j]).box_tlwh[2])
    for name, w in widths.items():
        assert max(w) / min(w) <= MAX_POSE_WIDTH_RATIO, (name, w)


def test_pose_width_between_poses_stays_within_bounds(pose_widths):
    widths = _series(lambda item, j: pose_widths[item["file"], j][1])
    report = {name: [round(v) for v in w] for name, w in widths.items()}
    print("pose width per series (px):", report)
    for name, w in widths.items():
        assert max(w) / min(w) <= MAX_POSE_WIDTH_RATIO, (name, w)


def test_keypoints_narrow_widened_boxes_and_leave_the_others(pose_widths):
    min_keep = PoseWidthState().cfg.min_keep
    narrowed = 0
    for item in SPEC["images"]:
        for j, widened in enumerate(item["widened"]):
            box_w, width = pose_widths[item["file"], j]
            print(f"{item['file']} #{j}: box {box_w} px, pose width {width:.0f} px")
            # Never wider than the box (nearer than it), never farther than min_keep allows.
            assert min_keep * box_w - 1e-6 <= width <= box_w, (item["file"], j)
            if widened:
                # Arms out (the footballer), arms and camera forward (the cameraman).
                assert width <= 0.9 * box_w, (item["file"], j, box_w, width)
                narrowed += 1
            else:
                # Crossed arms, a phone in hand, a helmet, a tight portrait: left alone.
                assert width == box_w, (item["file"], j, box_w, width)
    assert narrowed >= 2

"""The real close-range set (tests/data/closerange): real photos of people near the camera,
in several poses, objects held in front of the body. The node's default detector, at the
default threshold, must find every person; a person's box width must not jump between poses."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest
import yaml
from person_following import params
from person_following.boxes import iou_tlwh
from person_following.detection import make_detector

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


def _best(dets, box):
    return max(dets, key=lambda d: iou_tlwh(d.box_tlwh, box), default=None)


@pytest.mark.parametrize("item", SPEC["images"], ids=lambda i: i["file"])
def test_every_person_is_found_at_the_default_threshold(detections, item):
    dets = detections[item["file"]]
    for box in item["people"]:
        best = _best(dets, box)
        assert best is not None and iou_tlwh(best.box_tlwh, box) >= MATCH_IOU, (item, dets)


def test_width_between_poses_stays_within_bounds(detections):
    widths: dict[str, list[int]] = {}
    for item in SPEC["images"]:
        for name, box in zip(item.get("series", []), item["people"], strict=False):
            widths.setdefault(name, []).append(_best(detections[item["file"]], box).box_tlwh[2])
    assert len(widths) >= 2 and all(len(w) >= 2 for w in widths.values())
    for name, w in widths.items():
        assert max(w) / min(w) <= MAX_POSE_WIDTH_RATIO, (name, w)

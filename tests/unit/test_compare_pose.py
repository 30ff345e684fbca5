"""make compare's close-range columns, for a plain detector and with keypoints (+pose)."""

from __future__ import annotations

from person_following import params
from person_following.detection import make_detector
from person_following.detection.keypoints import PoseLandmarker
from person_following.tools import compare, compare_report


def _close_range(name: str) -> compare_report.Row:
    det = make_detector(compare.detector_config(name, params.resolve({})))
    if name in compare.KEYPOINT_VARIANTS:
        det = compare.KeypointsOnTarget(
            det, PoseLandmarker(threads=2), compare.KEYPOINT_VARIANTS[name]
        )
    row = compare_report.Row(name, det.backend)
    compare.close_range(det, row)
    return row


def test_the_box_alone_keeps_every_width_and_pose_takes_the_arms_out():
    plain, pose = _close_range("ssdlite+zoom"), _close_range("ssdlite+zoom+pose")
    assert plain.close_found == pose.close_found == "8/8"
    assert plain.close_widened_kept_pct == 100.0 and plain.close_others_changed == "0/6"
    # The footballer's and the cameraman's arms come out of the width, nobody else's.
    assert 70.0 <= pose.close_widened_kept_pct <= 90.0
    assert pose.close_others_changed == "0/6"
    assert pose.close_width_spread_pct <= 15.0
    assert "litert:pose_landmark_full.tflite" in pose.backend
    md = compare_report.markdown([plain, pose])
    assert "| ssdlite+zoom+pose |" in md and "widened boxes: width kept %" in md

"""The target's silhouette width (posewidth.SilhouetteWidth, ~silhouette_width): the pose
network's person mask in her box ranges her on the real distance_sweep frames within the
distance sweep's bounds, its calibration round-trips, and bad set-ups are named."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import numpy as np
import pytest
from person_following import params
from person_following.detection import make_detector
from person_following.detection.keypoints import BodyKeypoints, PoseLandmarker
from person_following.io.bagio import read_frames
from person_following.ranging.distance import Calibration, CalibrationError
from person_following.ranging.posewidth import BandShape, PoseWidthError, SilhouetteWidth

BAGS = Path(__file__).resolve().parents[2] / "bags"


@pytest.fixture(scope="module")
def landmarker():
    return PoseLandmarker(threads=2)


def test_the_sweep_is_ranged_within_5_cm_a_distance_and_10_cm_a_frame(landmarker):
    """distance_sweep.bag, 0.9-3.3 m: Eq. 5 on the shipped SSDLite calibration, by her
    silhouette. By the box the worst mean is 0.09 m and the worst frame 0.15 m."""
    p = params.resolve({})
    det = make_detector(params.detector_config(p))
    cal = params.calibration(p)
    assert cal.silhouette_per_box == pytest.approx(0.82, abs=0.02)
    width = SilhouetteWidth(landmarker, cal.silhouette_per_box)
    per: dict[float, list[float]] = {}
    for frame in read_frames(BAGS / "distance_sweep.bag"):
        truth = round(frame.truth["people"][0]["distance_m"], 2)
        best = max(det.detect(frame.frame_bgr), key=lambda d: d.box_tlwh[2])
        width.reset()  # each frame on its own, as the report counts them
        w = width.width_px(frame.frame_bgr, best.box_tlwh)
        assert width.last_reason == "silhouette"
        per.setdefault(truth, []).append(cal.distance_m(w))
    assert len(per) == 13 and all(len(v) == 5 for v in per.values())
    worst_mean = max(abs(statistics.fmean(v) - d) for d, v in per.items())
    worst_frame = max(abs(e - d) for d, v in per.items() for e in v)
    relative = statistics.fmean(abs(e - d) / d for d, v in per.items() for e in v)
    print(f"worst mean {worst_mean:.3f} m, worst frame {worst_frame:.3f} m, {100 * relative:.2f} %")
    assert worst_mean <= 0.05 and worst_frame <= 0.10 and relative <= 0.015


def test_between_network_frames_the_silhouette_carries_on_and_never_drops_below_min_keep():
    class Fixed:
        """A landmarker whose silhouette is always the same (or none), feet on row 400."""

        def __init__(self, silhouette: float) -> None:
            self.silhouette = silhouette

        def keypoints(self, frame, box):  # noqa: ANN001, ANN201
            return BodyKeypoints({}, 1.0, self.silhouette, 400.0)

    width = SilhouetteWidth(Fixed(60.0), 0.8, every_n_frames=2)
    assert width.width_px(None, (0, 0, 100, 200)) == pytest.approx(75.0)  # 60 / 0.8
    assert width.feet_row_px == 400.0
    assert width.width_px(None, (0, 0, 104, 200)) == pytest.approx(75.0)  # held, not the box
    assert width.feet_row_px is None  # the network did not run on this frame
    # Two mask frames: between them the width follows their change (a walker coming
    # nearer grows 3 px a frame here); a mask frame without a silhouette starts over.
    width.landmarker = Fixed(66.0)
    assert width.width_px(None, (0, 0, 104, 200)) == pytest.approx(82.5)  # 66 / 0.8
    assert width.width_px(None, (0, 0, 104, 200)) == pytest.approx(82.5 + 3.75)
    assert width.held
    width.landmarker = Fixed(math.nan)
    assert width.width_px(None, (0, 0, 104, 200)) == 104.0  # the box
    assert width.width_px(None, (0, 0, 104, 200)) == 104.0  # and so between
    width.landmarker = Fixed(66.0)
    assert width.width_px(None, (0, 0, 104, 200)) == pytest.approx(82.5)
    assert width.width_px(None, (0, 0, 104, 200)) == pytest.approx(82.5)  # one: held as is
    assert width.measured_px == pytest.approx(82.5)  # not raised: as used
    narrow = SilhouetteWidth(Fixed(20.0), 0.8, every_n_frames=2)
    assert narrow.width_px(None, (0, 0, 100, 200)) == pytest.approx(60.0)  # min_keep 0.6
    assert narrow.measured_px == pytest.approx(25.0)  # the body's, before the floor
    assert narrow.width_px(None, (0, 0, 100, 200)) == pytest.approx(60.0)
    assert narrow.measured_px == pytest.approx(25.0)  # held, and raised again
    none = SilhouetteWidth(Fixed(math.nan), 0.8)
    assert none.width_px(None, (0, 0, 100, 200)) == 100.0
    assert math.isnan(none.measured_px)  # the box: nothing measured
    assert none.last_reason == "box: no silhouette in the box"
    with pytest.raises(PoseWidthError, match="silhouette_per_box"):
        SilhouetteWidth(Fixed(60.0), 0.0)


def test_the_calibration_keeps_the_silhouette_ratio(tmp_path):
    cal = Calibration(418.8, 0.5486, 1.143, silhouette_per_box=0.82)
    cal.save(tmp_path / "c.yaml", [200.0], [164.0])
    assert Calibration.load(tmp_path / "c.yaml") == cal
    (tmp_path / "bad.yaml").write_text("focal_length_px: 400\nsilhouette_per_box: -1\n")
    with pytest.raises(CalibrationError, match="silhouette_per_box"):
        Calibration.load(tmp_path / "bad.yaml")


def test_a_silhouette_width_without_its_calibration_or_with_pose_width_is_refused():
    p = params.resolve({"silhouette_width": True, "pose_width": True})
    with pytest.raises(params.ParamError, match="choose one"):
        params.validate(p)
    p = params.resolve({"silhouette_width": True, "detector": "yolo"})
    params.validate(p)
    with pytest.raises(params.ParamError, match="calibrate --silhouette"):
        params.target_width(p, params.calibration(p))


def test_auto_ranges_by_the_silhouette_where_the_calibration_has_it_and_yolo_by_the_box():
    """The default (auto): SSDLite's shipped calibration carries silhouette_per_box, so
    the target is ranged by her silhouette; YOLO's does not (the paper's pipeline stays
    the paper's), nor does the keypoint width give way to it."""
    from person_following.ranging.posewidth import TargetWidth, width_source

    p = params.resolve({})
    assert p["silhouette_width"] == "auto"
    params.validate(p)
    assert isinstance(params.target_width(p, params.calibration(p)), SilhouetteWidth)
    yolo = params.resolve({"detector": "yolo"})
    assert params.target_width(yolo, params.calibration(yolo)) is None
    assert width_source(None) == "the box"
    pose = params.resolve({"pose_width": True})
    params.validate(pose)
    assert isinstance(params.target_width(pose, params.calibration(pose)), TargetWidth)
    off = params.resolve({"silhouette_width": "false"})
    assert params.target_width(off, params.calibration(off)) is None
    with pytest.raises(params.ParamError, match="auto, true or false"):
        params.validate(params.resolve({"silhouette_width": "sometimes"}))


# A man's band, shoulders to knees, in ten bins (shares of the band's width): shoulders,
# chest and arms, hips, then the legs (the trunk's run is one leg). Its percentile: 1.0.
SHAPE = (1.2, 1.05, 1.0, 1.0, 1.0, 1.0, 1.0, 0.95, 0.45, 0.4)


def profile(scale: float, cut_bins: int = 0, odd: dict[int, float] | None = None) -> tuple:
    """SHAPE at ``scale`` px, its last ``cut_bins`` cut by the frame, ``odd`` bins scaled."""
    bins = [scale * v * (odd or {}).get(i, 1.0) for i, v in enumerate(SHAPE)]
    return tuple(bins[: len(bins) - cut_bins] + [math.nan] * cut_bins)


def test_a_band_the_frame_cuts_is_measured_by_the_rows_still_in_view_as_when_whole():
    """Near, the frame cuts the knees off: the percentile of the rows left is wider than the
    whole band's (their narrow leg rows are gone: the man of walk_in_man read 2-3 % near).
    Learned from whole bands at 80 px, a band of 160 px with its last three bins cut is
    160 px, whatever the percentile of its rows in view says (170)."""
    shape = BandShape(min_views=5)
    for k in range(4):
        assert shape.width_px(80.0 + k, profile(80.0 + k)) == 80.0 + k  # not yet learned
    assert shape.width_px(80.0, profile(80.0)) == pytest.approx(80.0)
    assert shape.learned
    assert shape.width_px(170.0, profile(160.0, cut_bins=3)) == pytest.approx(160.0)
    # A few odd bins (a roof taken into the shoulders', a ball before the chest) are outvoted.
    roof = profile(100.0, odd={0: 1.6, 1: 1.9, 2: 1.3})
    assert shape.width_px(112.0, roof) == pytest.approx(100.0, rel=0.01)
    # No bin in view, or no profile: the percentile as measured.
    assert shape.width_px(90.0, (math.nan,) * len(SHAPE)) == 90.0
    assert shape.width_px(90.0, ()) == 90.0
    assert math.isnan(shape.width_px(math.nan, ()))
    shape.clear()
    assert not shape.learned and shape.width_px(170.0, profile(160.0, cut_bins=3)) == 170.0


def test_the_target_silhouette_of_a_cut_band_is_learned_from_her_whole_ones():
    """Through SilhouetteWidth: a landmarker whose mask gives the band and its profile; the
    shape is the target's and is forgotten with her (reset)."""

    class Walker:
        def __init__(self) -> None:
            self.scale, self.cut = 80.0, 0

        def keypoints(self, frame, box):  # noqa: ANN001, ANN201
            band = self.scale * (1.06 if self.cut else 1.0)  # the rows left: wider
            return BodyKeypoints({}, 1.0, band, 400.0, profile(self.scale, self.cut))

    frame = np.zeros((480, 640, 3), np.uint8)
    walker = Walker()
    width = SilhouetteWidth(walker, 1.0)
    box = (200.0, 100.0, 120.0, 300.0)
    for _ in range(5):
        assert width.width_px(frame, box) == pytest.approx(80.0)
    walker.scale, walker.cut = 150.0, 3
    assert width.width_px(frame, box) == pytest.approx(150.0)
    width.reset()
    assert width.width_px(frame, box) == pytest.approx(150.0 * 1.06)

"""The ground-plane range (ranging/ground.py) and the calibration that carries it."""

import math
from pathlib import Path

import numpy as np
import pytest
from person_following import params
from person_following.detection.keypoints import mask_feet_row_px
from person_following.ranging.distance import Calibration, CalibrationError
from person_following.ranging.ground import (
    CUT,
    FeetRow,
    FeetRows,
    GroundCamera,
    feet_row_px,
    feet_row_rate_px_s,
    ground_distance_m,
    solve_focal_length_px,
)
from person_following.ranging.learned import GROUND, Ranger
from sensor_msgs.msg import CameraInfo

F_PX, CY_PX, H_M = 450.0, 240.0, 1.4


@pytest.mark.parametrize("d_m", [2.8, 3.5, 4.5, 6.0, 8.0])
def test_level_camera_feet_row_gives_f_h_over_drop(d_m):
    row = CY_PX + F_PX * H_M / d_m
    assert ground_distance_m(row, F_PX, CY_PX, H_M) == pytest.approx(d_m)


@pytest.mark.parametrize("pitch_deg", [-10.0, 5.0, 20.0])
def test_pitched_camera_round_trips_through_the_solver(pitch_deg):
    d_m = 3.0
    # The floor point 3 m ahead is atan(1.4 / 3) below the horizon, pitch of it below the axis.
    below_axis = math.atan2(H_M, d_m) - math.radians(pitch_deg)
    row = CY_PX + F_PX * math.tan(below_axis)
    camera = GroundCamera(F_PX, CY_PX, H_M, pitch_deg)
    assert ground_distance_m(row, F_PX, CY_PX, H_M, pitch_deg) == pytest.approx(d_m)
    assert camera.distance_m(row) == pytest.approx(d_m)
    assert camera.feet_row_px(d_m) == pytest.approx(row)
    assert solve_focal_length_px(row, d_m, CY_PX, H_M, pitch_deg) == pytest.approx(F_PX)


def test_feet_at_or_near_the_horizon_give_no_range():
    assert math.isnan(ground_distance_m(CY_PX, F_PX, CY_PX, H_M))
    assert math.isnan(ground_distance_m(CY_PX - 30, F_PX, CY_PX, H_M))
    with pytest.raises(CalibrationError, match="does not fit"):
        solve_focal_length_px(CY_PX - 5, 3.0, CY_PX, H_M)


def test_a_box_cut_by_the_image_bottom_is_not_a_feet_row():
    assert feet_row_px((300, 200, 60, 275), 480) is None  # ends 5 px above the bottom
    assert feet_row_px((300, 200, 60, 200), 480) == 400


def test_feet_hidden_by_a_nearer_person_are_not_a_feet_row():
    far = (300, 210, 50, 150)  # feet on row 360
    in_front = (310, 180, 90, 260)  # ends lower (nearer), covers her feet's row
    behind = (320, 220, 30, 100)  # ends higher: farther, hides nothing of her feet
    beside = (400, 180, 90, 260)  # nearer but not over her
    assert feet_row_px(far, 480, [in_front]) is None
    assert feet_row_px(far, 480, [behind, beside]) == 360


def test_a_calibration_without_the_lens_keeps_the_width_alone(tmp_path):
    cal = Calibration(focal_length_px=450.0)
    path = tmp_path / "c.yaml"
    cal.save(path)
    assert "\nlens_focal_length_px:" not in path.read_text()
    assert Calibration.load(path) == cal
    assert params.calibration({**params.defaults(), "calibration": str(path)}).ground is None


def test_the_lens_round_trips_and_rides_on_the_mount(tmp_path):
    path = tmp_path / "c.yaml"
    Calibration(focal_length_px=420.0, lens_focal_length_px=455.5).save(path)
    assert Calibration.load(path).lens_focal_length_px == 455.5
    p = {**params.defaults(), "calibration": str(path), "camera_height_m": 1.2}
    p["camera_pitch_deg"] = 4.0
    assert params.calibration(p).ground == GroundCamera(455.5, 240.0, 1.2, 4.0)


def test_a_calibration_that_carries_the_mount_is_refused_by_name(tmp_path):
    """The mount is in one place, the node's parameters the TF publishes."""
    path = tmp_path / "old.yaml"
    path.write_text("focal_length_px: 450.0\ncamera_height_m: 1.3\ncamera_pitch_deg: 0.0\n")
    with pytest.raises(CalibrationError, match="camera_height_m.*~camera_height_m"):
        Calibration.load(path)


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"height_m": 0.0}, "camera_height_m"),
        ({"height_m": -1.4}, "camera_height_m"),
        ({"height_m": math.nan}, "camera_height_m"),
        ({"pitch_deg": 45.5}, "camera_pitch_deg"),
        ({"pitch_deg": -60.0}, "camera_pitch_deg"),
        ({"focal_length_px": 0.0}, "focal_length_px"),
        ({"principal_row_px": math.nan}, "principal_row_px"),
    ],
)
def test_bad_camera_values_are_refused_by_name(fields, named):
    good = {"focal_length_px": F_PX, "principal_row_px": CY_PX, "height_m": H_M}
    with pytest.raises(CalibrationError, match=named):
        GroundCamera(**{**good, **fields})


@pytest.mark.parametrize("height_m", [0.0, -0.5, 3.5])
def test_a_mount_height_out_of_range_stops_the_node_by_name(height_m):
    with pytest.raises(params.ParamError, match="~camera_height_m"):
        params.validate({**params.defaults(), "camera_height_m": height_m})


def camera_info(fx: float, fy: float, cx: float, cy: float, size=(640, 480)) -> CameraInfo:
    info = CameraInfo(width=size[0], height=size[1])
    info.K = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
    return info


@pytest.mark.parametrize("pitch_deg", [0.0, 6.0])
def test_camera_infos_lens_and_the_mount_range_a_known_feet_row_exactly(pitch_deg):
    """fy and cy are camera_info's (not Eq. 4's box f, not the image's middle row), height
    and pitch the mount's: a floor point 3.2 m ahead ranges 3.2 m."""
    p = {**params.defaults(), "camera_height_m": 1.1, "camera_pitch_deg": pitch_deg}
    cal = params.calibration(p, camera_info(512.0, 506.0, 318.0, 251.5))
    assert cal.ground == GroundCamera(506.0, 251.5, 1.1, pitch_deg)
    row = 251.5 + 506.0 * math.tan(math.atan2(1.1, 3.2) - math.radians(pitch_deg))
    ranger = Ranger(cal)
    got = ranger.range(None, (300.0, 100.0, 60.0, row - 100.0), (640, 480))
    assert got.cue == GROUND or got.distance_m == pytest.approx(3.2, rel=1e-9)
    assert ranger.ground_range(FeetRow(row, 1.5)).distance_m == pytest.approx(3.2, rel=1e-12)


CAL_FRAMES = sorted(
    str(p) for p in (Path(__file__).resolve().parents[2] / "bags" / "calibration").glob("*.jpg")
)


def _calibrate(capsys, *extra):
    from person_following.tools.cli import _run, calibrate

    rc = _run(calibrate, ["--distance", "1.143", "--width", "0.5486", *CAL_FRAMES, *extra])
    return rc, capsys.readouterr()


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--camera-height", "0"], "camera_height_m"),
        (["--camera-height", "-1"], "camera_height_m"),
        (["--camera-height", "1.4", "--camera-pitch", "46"], "camera_pitch_deg"),
        (["--ground"], "feet are not in view"),  # the reference frames cut her legs
    ],
)
def test_calibrate_refuses_bad_camera_values_in_one_line(capsys, extra, named):
    rc, out = _calibrate(capsys, *extra)
    assert rc == 2
    assert named in out.err and "Traceback" not in out.err


def test_calibrate_measures_the_lens_from_a_floor_mark(capsys, tmp_path):
    # A mark 6 m ahead on row 345 (regions.bag's feet at 6 m), the lens 1.4 m up:
    # f = 6 * (345 - 240) / 1.4 = 450 px, the bags' lens.
    out_path = tmp_path / "cal.yaml"
    rc, out = _calibrate(
        capsys, "--floor-mark-row", "345", "--floor-mark-distance", "6", "-o", str(out_path)
    )
    assert rc == 0, out.err
    assert Calibration.load(out_path).lens_focal_length_px == pytest.approx(450.0, rel=1e-4)


GROUND_FRAMES = sorted(
    str(p)
    for p in (Path(__file__).resolve().parents[2] / "bags" / "calibration" / "ground").glob("*.jpg")
)


def test_calibrate_ground_measures_the_lens_by_the_feet_row_the_node_ranges_by(capsys, tmp_path):
    """README step 5 on a man standing 3.3 m away: his mask's feet row, not his box's
    bottom, gives the bags' lens within 1 %, with the spread over the frames printed."""
    from person_following.tools.cli import _run, calibrate

    out_path = tmp_path / "cal.yaml"
    argv = [
        "--ground",
        "--distance",
        "3.3",
        "--width",
        "0.455",
        *GROUND_FRAMES,
        "-o",
        str(out_path),
    ]
    rc = _run(calibrate, argv)
    out = capsys.readouterr()
    assert rc == 0, out.err
    print(out.out)
    assert "spread" in out.out and "the mask's" in out.out
    assert Calibration.load(out_path).lens_focal_length_px == pytest.approx(450.0, rel=0.01)


def test_calibrate_ground_refuses_a_frame_whose_feet_row_disagrees(capsys, tmp_path):
    """The same frames said to be 3.3 m away, and one of them shown at another distance:
    its feet row is refused, by name, and the others give the lens."""
    from person_following.tools.cli import _run, calibrate

    frames = [*GROUND_FRAMES, *CAL_FRAMES[:1]]  # her legs cut at 1.143 m: not in view
    rc = _run(calibrate, ["--ground", "--distance", "3.3", *frames])
    assert rc == 2 and "feet are not in view" in capsys.readouterr().err
    shifted = tmp_path / "shifted.jpg"
    import cv2

    image = cv2.imread(GROUND_FRAMES[0])
    cv2.imwrite(str(shifted), np.vstack([image[12:], image[-12:]]))  # 12 px higher: farther
    rc = _run(calibrate, ["--ground", "--distance", "3.3", *GROUND_FRAMES, str(shifted)])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert f"{shifted}: refused" in out.out
    rc = _run(calibrate, ["--ground", "--distance", "3.3", GROUND_FRAMES[0], str(shifted)])
    assert rc == 2 and "disagree" in capsys.readouterr().err


def person_mask(rows: tuple[int, int], cols: tuple[int, int]) -> np.ndarray:
    """A 256 x 256 mask of person probabilities: 1 on ``rows`` x ``cols``, 0 elsewhere."""
    mask = np.zeros((256, 256), np.float32)
    mask[rows[0] : rows[1], cols[0] : cols[1]] = 1.0
    return mask


# Mask pixel (i, j) is frame pixel (200 + i, 100 + j): a crop at 1:1.
TO_FRAME = np.array([[1.0, 0.0, 200.0], [0.0, 1.0, 100.0]])


def test_the_mask_gives_the_feet_row_where_the_box_bottom_is_short():
    mask = person_mask((20, 200), (50, 100))  # frame rows 120..299: the feet's edge at 300
    box = (250.0, 120.0, 50.0, 165.0)  # drawn 15 px short of her feet
    assert mask_feet_row_px(mask, TO_FRAME, box, 480) == pytest.approx(300.0, abs=0.5)
    # Her legs go on below the frame: cut, whatever the box says.
    assert mask_feet_row_px(mask, TO_FRAME, box, 300) == math.inf
    # Nobody near the box's bottom (the mask ends at her waist): no feet row.
    waist = person_mask((20, 100), (50, 100))
    assert math.isnan(mask_feet_row_px(waist, TO_FRAME, box, 480))


def test_mask_rows_are_carried_between_mask_frames():
    rows = FeetRows(max_age_s=0.35)
    assert rows.update(0.0, None) is None  # nothing measured yet: the box's bottom
    assert rows.update(0.0, 400.0) == FeetRow(400.0, rows.measured_sigma_px)
    held = rows.update(0.1, None)
    assert held.row_px == 400.0 and held.sigma_px == rows.held_sigma_px
    rows.update(0.2, 410.0)  # she walks nearer: 50 px/s
    ahead = rows.update(0.3, None)
    assert ahead.row_px == pytest.approx(415.0) and ahead.sigma_px == rows.extrapolated_sigma_px
    assert rows.update(0.9, None) is None  # too old
    assert rows.update(1.0, math.inf) is CUT
    assert rows.update(1.1, None) is CUT  # until the next measurement
    assert rows.update(1.2, math.nan) is None  # the mask found no row: the box's bottom
    rows.update(2.0, 420.0)
    assert rows.update(1.0, None) is None  # time went back: a replay started over


@pytest.mark.parametrize("pitch_deg", [0.0, 8.0])
def test_the_feet_rows_rate_is_the_range_rates_through_the_ground_plane(pitch_deg):
    """Walking away at 1.2 m/s from 3 m, her feet row rises as the ground plane says."""

    def row(d_m):  # the row ground_distance_m ranges to d_m
        return CY_PX + F_PX * math.tan(math.atan2(H_M, d_m) - math.radians(pitch_deg))

    rate = feet_row_rate_px_s(3.0, 1.2, F_PX, H_M, pitch_deg)
    assert ground_distance_m(row(3.0), F_PX, CY_PX, H_M, pitch_deg) == pytest.approx(3.0)
    assert rate == pytest.approx((row(3.0 + 1.2e-4) - row(3.0)) / 1e-4, rel=1e-3)
    assert rate < 0  # up the image
    for unknown in ((math.nan, 1.2), (3.0, math.nan), (0.0, 1.2)):
        assert math.isnan(feet_row_rate_px_s(*unknown, F_PX, H_M, pitch_deg))


def test_a_single_mask_row_is_carried_at_her_ranges_rate():
    """walk_in_man walking away: his feet came into view on one mask frame, and the row held
    there read him 3.5-6.3 % near on the two frames after. Carried at the rate his range
    changes, the row stays with him; without a rate, it is held as before."""
    rows = FeetRows(max_age_s=0.35)
    rows.update(0.0, math.inf)  # legs below the frame
    assert rows.update(0.1, 455.0) == FeetRow(455.0, rows.measured_sigma_px)
    carried = rows.update(0.2, None, rows_per_s=-90.0)
    assert carried.row_px == pytest.approx(446.0)
    assert carried.sigma_px == rows.extrapolated_sigma_px
    held = rows.update(0.2, None)
    assert held == FeetRow(455.0, rows.held_sigma_px)
    # Two measured rows: their own slope, whatever the rate says.
    rows.update(0.3, 437.0)
    assert rows.update(0.4, None, rows_per_s=0.0).row_px == pytest.approx(428.0)

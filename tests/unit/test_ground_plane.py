"""The ground-plane range (ranging/ground.py) and the calibration that carries it."""

import math
from pathlib import Path

import numpy as np
import pytest
from person_following.detection.keypoints import mask_feet_row_px
from person_following.ranging.distance import Calibration, CalibrationError
from person_following.ranging.ground import (
    CUT,
    FeetRow,
    FeetRows,
    feet_row_px,
    feet_row_rate_px_s,
    ground_distance_m,
    solve_height_m,
    solve_pitch_deg,
)

F_PX, CY_PX, H_M = 450.0, 240.0, 1.4


@pytest.mark.parametrize("d_m", [2.8, 3.5, 4.5, 6.0, 8.0])
def test_level_camera_feet_row_gives_f_h_over_drop(d_m):
    row = CY_PX + F_PX * H_M / d_m
    assert ground_distance_m(row, F_PX, CY_PX, H_M) == pytest.approx(d_m)


@pytest.mark.parametrize("pitch_deg", [-10.0, 5.0, 20.0])
def test_pitched_camera_round_trips_through_the_solvers(pitch_deg):
    d_m = 3.0
    # The floor point 3 m ahead is atan(1.4 / 3) below the horizon, pitch of it below the axis.
    below_axis = math.atan2(H_M, d_m) - math.radians(pitch_deg)
    row = CY_PX + F_PX * math.tan(below_axis)
    assert ground_distance_m(row, F_PX, CY_PX, H_M, pitch_deg) == pytest.approx(d_m)
    assert solve_pitch_deg(row, d_m, F_PX, CY_PX, H_M) == pytest.approx(pitch_deg)
    assert solve_height_m(row, d_m, F_PX, CY_PX, pitch_deg) == pytest.approx(H_M)


def test_feet_at_or_near_the_horizon_give_no_range():
    assert math.isnan(ground_distance_m(CY_PX, F_PX, CY_PX, H_M))
    assert math.isnan(ground_distance_m(CY_PX - 30, F_PX, CY_PX, H_M))
    with pytest.raises(CalibrationError, match="horizon"):
        solve_height_m(CY_PX - 5, 3.0, F_PX, CY_PX)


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


def test_a_calibration_without_the_camera_keeps_the_width_alone(tmp_path):
    cal = Calibration(focal_length_px=450.0)
    assert not cal.ground_plane
    path = tmp_path / "c.yaml"
    cal.save(path)
    assert "\ncamera_height_m:" not in path.read_text()
    assert Calibration.load(path) == cal


def test_a_calibration_with_the_camera_round_trips(tmp_path):
    cal = Calibration(focal_length_px=450.0, camera_height_m=1.4, camera_pitch_deg=3.0)
    path = tmp_path / "c.yaml"
    cal.save(path)
    back = Calibration.load(path)
    assert back.ground_plane and back.camera_height_m == 1.4 and back.camera_pitch_deg == 3.0


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"camera_height_m": 0.0}, "camera_height_m"),
        ({"camera_height_m": -1.4}, "camera_height_m"),
        ({"camera_height_m": math.nan}, "camera_height_m"),
        ({"camera_height_m": 1.4, "camera_pitch_deg": 45.5}, "camera_pitch_deg"),
        ({"camera_height_m": 1.4, "camera_pitch_deg": -60.0}, "camera_pitch_deg"),
        ({"camera_pitch_deg": 90.0}, "camera_pitch_deg"),
    ],
)
def test_bad_camera_values_are_refused_by_name(tmp_path, fields, named):
    with pytest.raises(CalibrationError, match=named):
        Calibration(focal_length_px=450.0, **fields)
    path = tmp_path / "bad.yaml"
    lines = "".join(f"{k}: {v}\n" for k, v in fields.items())
    path.write_text(f"focal_length_px: 450.0\n{lines}")
    with pytest.raises(CalibrationError, match=named):
        Calibration.load(path)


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


def test_calibrate_measures_the_height_from_a_floor_mark(capsys, tmp_path):
    # A mark 6 m ahead on row 345 (regions.bag's feet at 6 m): f*h = 6 * (345 - 240).
    out_path = tmp_path / "cal.yaml"
    rc, out = _calibrate(
        capsys, "--floor-mark-row", "345", "--floor-mark-distance", "6", "-o", str(out_path)
    )
    assert rc == 0, out.err
    cal = Calibration.load(out_path)
    assert cal.camera_height_m * cal.focal_length_px == pytest.approx(6.0 * 105.0, rel=1e-4)
    assert cal.camera_pitch_deg == 0.0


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

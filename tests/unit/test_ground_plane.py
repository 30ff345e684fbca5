"""The ground-plane range (ranging/ground.py) and the calibration that carries it."""

import math
from pathlib import Path

import pytest
from person_following.ranging.distance import Calibration, CalibrationError
from person_following.ranging.ground import (
    feet_row_px,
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

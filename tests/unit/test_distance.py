"""Paper Eq. 4 and Eq. 5 against the paper's own numbers."""

import math

import pytest
from person_following.ranging.distance import (
    PAPER_PERSON_WIDTH_M,
    PAPER_REFERENCE_DISTANCE_M,
    Calibration,
    CalibrationError,
    distance_m,
    focal_length_px,
    lateral_offset_m,
)


def test_eq4_focal_length_from_reference():
    # A person 0.406 m wide at 1.143 m whose box is 250 px wide: f = 250*1.143/0.406.
    assert focal_length_px(250, PAPER_REFERENCE_DISTANCE_M, PAPER_PERSON_WIDTH_M) == (
        pytest.approx(703.81, abs=0.01)
    )


def test_eq5_inverts_eq4_at_the_reference_distance():
    f = focal_length_px(250, 1.143, 0.406)
    assert distance_m(250, f, 0.406) == pytest.approx(1.143)


@pytest.mark.parametrize("actual_m", [0.9, 1.5, 2.1, 2.7, 3.3])
def test_eq5_scales_inversely_with_box_width(actual_m):
    f = 600.0
    box_px = 0.406 * f / actual_m
    assert distance_m(box_px, f, 0.406) == pytest.approx(actual_m)


@pytest.mark.parametrize("bad", [0, -1, math.nan, math.inf, "12"])
def test_bad_inputs_are_named(bad):
    with pytest.raises(CalibrationError, match="box_width_px"):
        distance_m(bad, 600, 0.406)
    with pytest.raises(CalibrationError, match="focal_length_px"):
        Calibration(focal_length_px=bad)


def test_lateral_offset_left_positive():
    assert lateral_offset_m(320, 640, 600, 2.0) == 0
    assert lateral_offset_m(20, 640, 600, 2.0) == pytest.approx(1.0)
    assert lateral_offset_m(620, 640, 600, 2.0) == pytest.approx(-1.0)


def test_calibration_yaml_round_trip(tmp_path):
    cal = Calibration(612.5, 0.45, 1.143, 640, 480)
    cal.save(tmp_path / "c.yaml", [250.0, 251.0])
    assert Calibration.load(tmp_path / "c.yaml") == cal


def test_calibration_load_errors_are_clear(tmp_path):
    (tmp_path / "bad.yaml").write_text("nothing: here\n")
    with pytest.raises(CalibrationError, match="no focal_length_px"):
        Calibration.load(tmp_path / "bad.yaml")
    with pytest.raises(CalibrationError, match="cannot read"):
        Calibration.load(tmp_path / "missing.yaml")

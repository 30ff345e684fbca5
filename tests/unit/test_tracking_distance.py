"""The target's distance: filtered over time, and not fooled by raised or spread arms."""

import math

import pytest
from person_following.distance import Calibration
from person_following.follow import DistanceFilter, DistanceFilterConfig
from person_following.tracker import TrackingError

CAL = Calibration(focal_length_px=450.0, person_width_m=0.5)
H = 480  # image height px


def box_at(distance_m: float, arm_px: float = 0.0) -> tuple:
    """A whole-body box of a 0.5 m wide, 1.7 m tall person; ``arm_px`` widens it."""
    w = 450.0 * 0.5 / distance_m
    h = 450.0 * 1.7 / distance_m
    return (320 - w / 2, 20.0, w + arm_px, h)


def test_raised_arm_does_not_make_the_person_nearer():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        assert f.update(box_at(2.5), H, k * 0.1) == pytest.approx(2.5)
    x, y, w, h = box_at(2.5)
    arm = (x, y, w * 1.6, h)  # an arm held out: 60 % wider, same height
    assert f.update(arm, H, 1.0) == pytest.approx(2.5, rel=0.02)
    # The paper's raw Eq. 5 would have said:
    assert CAL.distance_m(w * 1.6) == pytest.approx(2.5 / 1.6)


def test_a_real_approach_changes_width_and_height_together():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        f.update(box_at(2.5), H, k * 0.1)
    assert f.update(box_at(1.8), H, 1.1) == pytest.approx(1.8, rel=0.02)


def test_a_box_cut_by_the_image_uses_the_width():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.0))
    for k in range(10):
        f.update(box_at(2.5), H, k * 0.1)
    w = 450.0 * 0.5 / 1.2
    cut = (320 - w / 2, 0.0, w, 480.0)  # feet and head out of view: height says nothing
    assert f.update(cut, H, 1.1) == pytest.approx(1.2)


def test_low_pass_over_stamps():
    f = DistanceFilter(CAL, DistanceFilterConfig(time_constant_s=0.3))
    assert f.update(box_at(2.0), H, 0.0) == pytest.approx(2.0)  # first view: as measured
    d = f.update(box_at(3.0), H, 0.1)
    assert d == pytest.approx(2.0 + (1 - math.exp(-1 / 3)) * 1.0, rel=0.05)
    for k in range(2, 40):
        d = f.update(box_at(3.0), H, k * 0.1)
    assert d == pytest.approx(3.0, rel=0.01)


def test_reset_and_bounded_history():
    f = DistanceFilter(CAL, DistanceFilterConfig(aspect_window=5))
    for k in range(50):
        f.update(box_at(2.0), H, k * 0.1)
    assert len(f._aspects) == 5
    f.reset()
    assert math.isnan(f.distance_m)


def test_bad_config_is_named():
    with pytest.raises(TrackingError, match="width_tolerance"):
        DistanceFilterConfig(width_tolerance=0.0)

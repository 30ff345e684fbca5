"""Parameter resolution and validation of people_and_distance, without a master."""

import pytest
from person_following import params


def test_defaults_resolve_and_validate():
    p = params.resolve({})
    params.validate(p)
    assert p["confidence"] == 0.4 and p["nms"] == 0.3 and p["input_size_px"] == 416
    assert params.region_config(p, 640).right_bound_px == 440  # width - 200, as the paper


def test_command_line_strings_and_ints_are_coerced():
    p = params.resolve({"camera": 0, "annotate": "false", "confidence": "0.5"})
    assert p["camera"] == "0" and p["annotate"] is False and p["confidence"] == 0.5


@pytest.mark.parametrize(
    ("overrides", "name"),
    [
        ({"confidence": float("nan")}, "confidence"),
        ({"confidence": "high"}, "confidence"),
        ({"input_size_px": 415.5}, "input_size_px"),
        ({"stale_timeout_s": 0}, "stale_timeout_s"),
        ({"manual_timeout_s": 0}, "manual_timeout_s"),
        ({"linear_speed_mps": -0.3}, "linear_speed_mps"),
        ({"focal_length_px": -1}, "focal_length_px"),
        ({"calibration": "/nonexistent.yaml"}, "calibration"),
        ({"fcal_length": 3}, "fcal_length"),
    ],
)
def test_bad_values_are_named(overrides, name):
    with pytest.raises(params.ParamError, match=name):
        p = params.resolve(overrides)
        params.validate(p)
        params.calibration(p)
        params.region_config(p, 640)


def test_overrides_beat_the_calibration_file():
    cal = params.calibration(params.resolve({"focal_length_px": 700.0}))
    assert cal.focal_length_px == 700.0


@pytest.mark.parametrize(
    ("overrides", "name"),
    [
        ({"feedforward_gain": -1.0}, "~feedforward_gain"),
        ({"feedforward_fade_m": 0.0}, "~feedforward_fade_m"),
        ({"moving_speed_mps": -0.1}, "~moving_speed_mps"),
        ({"moving_deadband_m": 0.5}, "~moving_deadband_m"),
        ({"target_speed_window_s": 0.0}, "~target_speed_window_s"),
    ],
)
def test_bad_feed_forward_values_are_named(overrides, name):
    with pytest.raises(params.ParamError, match=name):
        params.validate(params.resolve(overrides))


def test_feed_forward_parameters_reach_the_controller_and_the_filter():
    p = params.resolve({"feedforward_gain": 0.8, "target_speed_window_s": 0.7})
    cal = params.calibration(p)
    assert params.proportional_config(p, cal).feedforward_gain == 0.8
    assert params.tracking_config(p).distance.speed_window_s == 0.7


@pytest.mark.parametrize(
    ("overrides", "name"),
    [
        ({"confidence": 2}, "confidence"),
        ({"track_low_confidence": -0.1}, "track_low_confidence"),
        ({"threads": -4}, "threads"),
        ({"threads": 100000}, "threads"),
        ({"track_lost_frames": -4}, "track_lost_frames"),
        ({"stale_timeout_s": 1e9}, "stale_timeout_s"),
    ],
)
def test_issue_10_values_are_refused_by_the_name_typed(overrides, name):
    with pytest.raises(params.ParamError, match=f"~{name}\\b"):
        params.validate(params.resolve(overrides))


def test_every_refused_number_names_the_parameter_typed():
    """Each numeric parameter, set to a few odd values: any refusal names it, never an
    internal field name (the tracker's high_score, the controller's fields)."""
    for name, default in params.defaults().items():
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            continue
        for bad in (-4, 0, 2, 1e9):
            try:
                p = params.resolve({name: bad})
                params.validate(p)
                params.calibration(p)
                params.region_config(p, 640)
            except params.ParamError as exc:
                assert f"~{name}" in str(exc), (name, bad, str(exc))

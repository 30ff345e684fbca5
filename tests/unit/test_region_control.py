"""Every row and boundary of the paper's Table 1."""

import math

import pytest
from person_following.control.command import STOP, ControlError
from person_following.control.regions import RegionConfig, RegionController

CTRL = RegionController(RegionConfig(left_bound_px=200, right_bound_px=440))


@pytest.mark.parametrize(
    ("x_px", "d_m", "label", "sign_v", "sign_w"),
    [
        (100, 2.0, "left", 0, +1),  # left region, any distance
        (100, 0.5, "left", 0, +1),
        (100, 9.0, "left", 0, +1),
        (199.9, 2.0, "left", 0, +1),
        (200, 2.0, "forward", +1, 0),  # the bound itself is middle
        (320, 0.5, "backward", -1, 0),
        (320, 1.0, "backward", -1, 0),  # d <= 1 m: back up
        (320, 1.0001, "forward", +1, 0),  # 1 < d <= 5: forward
        (320, 5.0, "forward", +1, 0),
        (320, 5.0001, "stop", 0, 0),  # beyond 5 m: stop
        (440, 2.0, "forward", +1, 0),
        (440.1, 2.0, "right", 0, -1),  # right region
        (600, 0.5, "right", 0, -1),
    ],
)
def test_table1(x_px, d_m, label, sign_v, sign_w):
    cmd = CTRL.command(x_px, d_m)
    assert cmd.label == label
    assert math.copysign(1, cmd.linear_mps) == sign_v or (sign_v == 0 and cmd.linear_mps == 0)
    assert math.copysign(1, cmd.angular_rps) == sign_w or (sign_w == 0 and cmd.angular_rps == 0)


def test_default_speeds_are_safe_not_the_papers():
    cmd = CTRL.command(320, 2.0)
    assert 0 < cmd.linear_mps <= 0.5  # the paper's code sends 2 m/s
    assert 0 < CTRL.command(100, 2.0).angular_rps <= 1.0  # and 4 rad/s


def test_non_finite_measurements_stop():
    assert CTRL.command(math.nan, 2.0) == STOP
    assert CTRL.command(320, math.inf) == STOP


@pytest.mark.parametrize(
    "kwargs",
    [
        {"left_bound_px": 500, "right_bound_px": 400},
        {"linear_speed_mps": -1},
        {"angular_speed_rps": math.nan},
        {"backward_below_m": 6, "forward_up_to_m": 5},
    ],
)
def test_bad_config_is_named(kwargs):
    with pytest.raises(ControlError, match=next(iter(kwargs)) if len(kwargs) == 1 else "bound|m"):
        RegionConfig(**kwargs)

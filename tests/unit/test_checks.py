"""robot_common.checks: the one range check every package's config validation uses."""

import math

import pytest
from robot_common import checks


class Bad(ValueError):
    pass


@pytest.mark.parametrize("value", [True, "1", None, math.nan, math.inf, -0.1, 2.5])
def test_a_bad_number_raises_the_callers_error_naming_the_parameter(value):
    with pytest.raises(Bad, match=r"^~speed must be"):
        checks.number("~speed", value, 0.0, 2.0, Bad)


def test_a_good_number_is_a_float_and_the_ends_are_in_unless_open():
    two = checks.number("~x", 2, 0.0, 2.0)
    assert two == 2.0 and isinstance(two, float)
    assert checks.number("~x", 0, 0.0, 2.0) == 0.0
    with pytest.raises(ValueError, match=r"must be in \(0, 2\], got 0"):
        checks.number("~x", 0, 0.0, 2.0, low_open=True)
    with pytest.raises(ValueError, match=r"must be > 0, got -1"):
        checks.number("~x", -1, 0.0, low_open=True)


@pytest.mark.parametrize("value", [True, 1.0, 0, 101])
def test_an_integer_is_an_int_in_range(value):
    with pytest.raises(Bad, match=r"^~q must be an integer in \[1, 100\]"):
        checks.integer("~q", value, 1, 100, Bad)
    assert checks.integer("~q", 80, 1, 100) == 80

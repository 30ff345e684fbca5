"""Range checks for parameters, shared by every package's ROS-free config validation.

Each package raises its own error type (navbot's ConfigError, the follower's ControlError,
the station's ConfigError, ...), so the caller passes it in; the message names the
parameter as the user typed it. A bool is never a number here (YAML's ``true`` is an int
to Python).
"""

from __future__ import annotations

import math
from typing import Any


def number(
    name: str,
    value: Any,
    low: float,
    high: float = math.inf,
    error: type[Exception] = ValueError,
    *,
    low_open: bool = False,
) -> float:
    """``value`` as a float if it is a finite number in [low, high] ((low, high] when
    ``low_open``); else raises ``error`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise error(f"{name} must be a number, got {value!r}")
    if value > high or value < low or (low_open and value == low):
        if math.isinf(high):
            bound = f"{'>' if low_open else '>='} {low:g}"
        else:
            bound = f"in {'(' if low_open else '['}{low:g}, {high:g}]"
        raise error(f"{name} must be {bound}, got {value!r}")
    return float(value)


def integer(name: str, value: Any, low: int, high: int, error: type[Exception] = ValueError) -> int:
    """``value`` if it is an integer in [low, high]; else raises ``error`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise error(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return value

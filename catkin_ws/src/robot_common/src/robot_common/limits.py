"""What the robot's nodes agree on: the e-stop topic and the wheels' speed limits."""

from __future__ import annotations

import math

ESTOP_TOPIC = "/estop"
"""std_msgs/Bool lock (latched by the operator station): while true only zeros go out."""

MAX_WHEEL_SPEED_MPS = 0.8
"""Top speed of a wheel as the firmware drives it, m/s (MAX_WHEEL_SPEED_MPS in
arduino/navbot/config.h, and navbot's ~max_wheel_speed_mps default; a unit test checks all
three agree)."""

IMPOSSIBLE_SPEED_FACTOR = 2.0
"""A wheel reported faster than this many times its top speed is corruption, not motion:
rosserial's 8-bit checksum passes about one corrupted frame in 256 (-7.9e91 m/s was seen)."""


def speed_bound_mps(max_wheel_speed_mps: float = MAX_WHEEL_SPEED_MPS) -> float:
    """The largest wheel (or forward) speed, m/s, believed from a robot whose wheels are
    driven at most at ``max_wheel_speed_mps``."""
    return IMPOSSIBLE_SPEED_FACTOR * max_wheel_speed_mps


def plausible_speed(speed_mps: float, bound_mps: float) -> bool:
    """True for a finite speed within +-``bound_mps``."""
    return math.isfinite(speed_mps) and abs(speed_mps) <= bound_mps

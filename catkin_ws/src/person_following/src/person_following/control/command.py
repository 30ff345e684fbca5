"""The command every controller returns, and what they share: regions, limits, errors."""

from __future__ import annotations

from dataclasses import dataclass

from robot_common import checks

LEFT, MIDDLE, RIGHT = "left", "middle", "right"


class ControlError(ValueError):
    """A controller parameter is out of range."""


@dataclass(frozen=True)
class Command:
    """A velocity command: linear.x (m/s, forward positive), angular.z (rad/s, left positive)."""

    linear_mps: float
    angular_rps: float
    label: str  # forward | backward | stop | left | right
    safety: str = ""  # "" | "slow" | "stop" | "back": set by the safety check (safe_command)

    @property
    def is_stop(self) -> bool:
        return self.linear_mps == 0.0 and self.angular_rps == 0.0


STOP = Command(0.0, 0.0, "stop")


def check(name: str, value: float, low: float, high: float) -> float:
    """``value`` if ``low <= value <= high``, else ControlError naming the parameter."""
    return checks.number(name, value, low, high, ControlError)


def label(linear_mps: float, angular_rps: float) -> str:
    """The command's name from its signs: forward/backward, left/right, joined; or stop."""
    parts = []
    if linear_mps:
        parts.append("forward" if linear_mps > 0 else "backward")
    if angular_rps:
        parts.append("left" if angular_rps > 0 else "right")
    return "-".join(parts) or "stop"

"""What the robot does after the target is lost: a slow turn toward where it was seen."""

from __future__ import annotations

from dataclasses import dataclass

from person_following.control.command import (
    LEFT,
    RIGHT,
    STOP,
    Command,
    check,
)


@dataclass(frozen=True)
class SearchConfig:
    """After the target is lost: turn at ``turn_rps`` toward where it was last seen for
    ``turn_time_s``, then stay stopped. turn_rps 0 disables the turn."""

    turn_rps: float = 0.3
    turn_time_s: float = 3.0

    def __post_init__(self) -> None:
        check("turn_rps", self.turn_rps, 0.0, 2.0)
        check("turn_time_s", self.turn_time_s, 0.0, 60.0)


def search_command(side: str, searching_for_s: float, cfg: SearchConfig) -> Command:
    """The command ``searching_for_s`` seconds into a search for a target last seen in
    region ``side`` (left/middle/right): a slow turn toward a side, else stop."""
    if side not in (LEFT, RIGHT) or not 0.0 <= searching_for_s < cfg.turn_time_s:
        return STOP
    if cfg.turn_rps == 0.0:
        return STOP
    sign = 1.0 if side == LEFT else -1.0
    return Command(0.0, sign * cfg.turn_rps, f"search-{side}")

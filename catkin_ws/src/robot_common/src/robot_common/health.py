"""What /diagnostics says, decided without ROS: each check is a pure function to a Status.

The levels are diagnostic_msgs/DiagnosticStatus's, with one meaning throughout:

* OK: working as it should.
* WARN: the robot is held stopped, on purpose or by a fault it recovers from by itself (the
  board reconnecting, an e-stop, frames refused as bad or late, a command timeout).
* ERROR: the same fault has lasted ABSENCE_ERROR_S or longer: it will not pass by itself
  (a cable, a camera, a dead node upstream).

The nodes (navbot.node, person_following.node) feed them through diagnostic_updater.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

OK, WARN, ERROR = 0, 1, 2
"""diagnostic_msgs/DiagnosticStatus levels."""
ABSENCE_ERROR_S = 30.0
"""A board or a camera away this long is an ERROR, no longer a WARN."""
RATE_WINDOW = 64
"""Frames kept for the rate and latency figures (bounded state)."""


@dataclass(frozen=True)
class Status:
    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


def absence_level(away_s: float) -> int:
    """WARN while something is away, ERROR once it has been away ABSENCE_ERROR_S."""
    return ERROR if away_s >= ABSENCE_ERROR_S else WARN


def link_status(
    port: str, linked: bool, away_s: float, frames_in: int, framing_errors: int, sessions: int
) -> Status:
    """navbot's serial link: OK while the board answers; WARN/ERROR while it is away."""
    values = {
        "port": port,
        "frames in (this session)": str(frames_in),
        "framing errors (this session)": str(framing_errors),
        "sessions": str(sessions),
    }
    if linked:
        return Status(OK, f"board on {port} answers", values)
    values["away s"] = f"{away_s:.1f}"
    return Status(
        absence_level(away_s),
        f"no board on {port} for {away_s:.1f} s: reconnecting (the wheels are stopped)",
        values,
    )


def command_status(
    holds: frozenset[str], timeouts: int, timeouts_new: int, nan_refused: int, stale: int
) -> Status:
    """navbot's command path: its holds (e-stop, master gone) and its watchdog's trips."""
    values = {
        "holds": ", ".join(sorted(holds)) or "none",
        "command timeouts": str(timeouts),
        "NaN commands refused": str(nan_refused),
        "stale commands refused": str(stale),
    }
    if holds:
        return Status(WARN, f"held stopped: {', '.join(sorted(holds))}", values)
    if timeouts_new:
        return Status(WARN, f"the command timeout stopped the wheels {timeouts_new}x", values)
    return Status(OK, "commands relayed", values)


class RateWindow:
    """The rate (Hz) and mean latency (ms) of the last RATE_WINDOW events."""

    def __init__(self) -> None:
        self._events: deque[tuple[float, float]] = deque(maxlen=RATE_WINDOW)

    def add(self, now_s: float, latency_ms: float) -> None:
        self._events.append((now_s, latency_ms))

    def rate_hz(self) -> float:
        if len(self._events) < 2:
            return 0.0
        span_s = self._events[-1][0] - self._events[0][0]
        return (len(self._events) - 1) / span_s if span_s > 0 else 0.0

    def latency_ms(self) -> float:
        if not self._events:
            return math.nan
        return sum(ms for _, ms in self._events) / len(self._events)

    def last_s(self) -> float:
        return self._events[-1][0] if self._events else -math.inf


def frames_status(
    rate: RateWindow, now_s: float, stale_s: float, refused_new: dict[str, int], totals: dict
) -> Status:
    """people_and_distance's frames: rate and detector latency; WARN if frames were refused
    (bad or late) since the last report or none came for ``stale_s``; ERROR when none came
    for ABSENCE_ERROR_S."""
    values = {
        "rate Hz": f"{rate.rate_hz():.1f}",
        "detector ms (mean)": f"{rate.latency_ms():.1f}",
        **{k: str(v) for k, v in totals.items()},
    }
    away_s = now_s - rate.last_s()
    if away_s > stale_s:
        what = "no frame yet" if math.isinf(away_s) else f"no frame for {away_s:.1f} s"
        level = WARN if math.isinf(away_s) else absence_level(away_s)
        return Status(level, f"{what}: the robot is held stopped", values)
    refused = {k: v for k, v in refused_new.items() if v}
    if refused:
        what = ", ".join(f"{v} {k}" for k, v in sorted(refused.items()))
        return Status(WARN, f"frames refused since the last report: {what}", values)
    return Status(OK, f"{rate.rate_hz():.1f} frames/s, detector {rate.latency_ms():.0f} ms", values)


def estop_status(estop: bool, master_lost: bool, mode: str) -> Status:
    values = {"emergency stop": str(estop), "master": "lost" if master_lost else "up"}
    values["operator mode"] = mode
    if estop:
        return Status(WARN, "emergency stop engaged: the robot is held stopped", values)
    if master_lost:
        return Status(WARN, "ROS master gone: the robot is held stopped", values)
    return Status(OK, f"mode {mode}", values)


class Since:
    """How much a counter grew since the last call (for 'since the last report')."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}

    def __call__(self, name: str, value: int) -> int:
        grown = value - self._last.get(name, 0)
        self._last[name] = value
        return max(grown, 0)

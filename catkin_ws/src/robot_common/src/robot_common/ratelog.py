"""Per-reason rate limiting of repeated fault lines. ROS-free: the caller logs the lines.

A fault that repeats (a NaN command stream, a camera that keeps failing, a noisy serial
line) gets at most one line per reason per ``period_s``; the lines held back are counted
and their number is given with the next line of that reason, or by :meth:`flush` once the
period is over and nothing new came. Different reasons never hide each other.

Used by every node of the robot::

    faults = RateLimitedLog(rospy.logwarn)
    faults("nan_cmd_vel", "navbot: /cmd_vel with NaN refused; sending zero")
    ...
    faults.flush()  # now and then, e.g. once per loop pass
"""

from __future__ import annotations

import re
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

DEFAULT_PERIOD_S = 5.0
"""At most one line per reason this often."""
MAX_REASONS = 64
"""Reasons remembered at once; the least recently seen one is forgotten beyond that."""


def reason_of(text: str) -> str:
    """A reason key for a free-text fault line: the text with its numbers masked, so
    "truncated: 1200 bytes" and "truncated: 1300 bytes" are one reason, not two."""
    return re.sub(r"\d+(\.\d+)?", "#", text)


@dataclass
class _Reason:
    last_line_s: float
    text: str
    held_back: int = 0


class LogLimiter:
    """Decides which fault lines to log: at most one per reason per ``period_s``.

    ``clock_s`` is a monotonic clock in seconds. State is bounded by ``max_reasons``.
    Thread-safe: nodes report faults from callbacks and from their loops.
    """

    def __init__(
        self,
        period_s: float = DEFAULT_PERIOD_S,
        clock_s: Callable[[], float] = time.monotonic,
        max_reasons: int = MAX_REASONS,
    ) -> None:
        if not period_s > 0 or max_reasons < 1:
            raise ValueError("need period_s > 0 and max_reasons >= 1")
        self.period_s = period_s
        self.clock_s = clock_s
        self.max_reasons = max_reasons
        self._reasons: OrderedDict[str, _Reason] = OrderedDict()
        self._lock = threading.Lock()

    def admit(self, reason: str, text: str) -> str | None:
        """The line to log now for one occurrence of ``reason``, or None to hold it back.

        The line is ``text``, followed by the number of lines of this reason held back
        since the last one logged.
        """
        with self._lock:
            return self._admit(reason, text)

    def _admit(self, reason: str, text: str) -> str | None:
        now = self.clock_s()
        state = self._reasons.get(reason)
        if state is not None:
            self._reasons.move_to_end(reason)
            state.text = text
            if now - state.last_line_s < self.period_s:
                state.held_back += 1
                return None
            line = _with_count(text, state.held_back, now - state.last_line_s)
            state.last_line_s, state.held_back = now, 0
            return line
        self._reasons[reason] = _Reason(now, text)
        while len(self._reasons) > self.max_reasons:
            self._reasons.popitem(last=False)
        return text

    def expired(self) -> list[str]:
        """Lines held back whose period is over: the latest text of each such reason with
        its count (then reset)."""
        now = self.clock_s()
        out = []
        with self._lock:
            for state in self._reasons.values():
                if state.held_back and now - state.last_line_s >= self.period_s:
                    out.append(_with_count(state.text, state.held_back, now - state.last_line_s))
                    state.last_line_s, state.held_back = now, 0
        return out

    def held_back(self, reason: str) -> int:
        """Lines of ``reason`` held back so far (0 if unknown)."""
        state = self._reasons.get(reason)
        return state.held_back if state is not None else 0


def _with_count(text: str, held_back: int, span_s: float) -> str:
    if not held_back:
        return text
    return f"{text} ({held_back} more like it in the last {span_s:.1f} s)"


class RateLimitedLog:
    """A :class:`LogLimiter` in front of a log function: ``log(reason, text)``."""

    def __init__(
        self,
        emit: Callable[[str], object],
        period_s: float = DEFAULT_PERIOD_S,
        clock_s: Callable[[], float] = time.monotonic,
        max_reasons: int = MAX_REASONS,
    ) -> None:
        self.emit = emit
        self.limiter = LogLimiter(period_s, clock_s, max_reasons)

    def __call__(self, reason: str, text: str) -> bool:
        """Log ``text`` unless a line of ``reason`` went out less than a period ago.

        Returns True if it was logged.
        """
        line = self.limiter.admit(reason, text)
        if line is None:
            return False
        self.emit(line)
        return True

    def flush(self) -> None:
        """Log the counts held back whose period is over (cheap: call it every pass)."""
        for line in self.limiter.expired():
            self.emit(line)

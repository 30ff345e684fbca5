"""Which velocity command goes to the device, and when. ROS-free, clock injected.

Three rules, each because of a fault seen on the robot:

* **Newest only, paced to the line.** A /cmd_vel burst (1 kHz) once left 19 kB queued in
  front of the serial port, and the wheels obeyed commands 4 s old. The gate keeps only the
  newest command and sends at most one per ``period_s``, which :func:`send_period_s` derives
  from the baud rate so commands never fill more than half the line.
* **A command expires.** No fresh valid command for ``timeout_s`` -> the gate sends zero
  itself and holds zero until a fresh one comes; it never repeats an old command. This is
  what stops the wheels when the ROS link to the controller is cut, before the firmware's own
  watchdog would.
* **Holds.** While any hold is set (the master is gone, an e-stop) only zero goes out.

The zero is repeated every ``zero_repeat_s`` while stopped, so one zero frame lost to line
noise does not matter.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

BITS_PER_BYTE = 10
"""8N1 framing: a start bit, 8 data bits, a stop bit."""
LINK_SHARE = 0.5
"""Commands may use at most this share of the serial line (time replies, other topics and
the device's own traffic need the rest, and the device must parse in time)."""
MIN_PERIOD_S = 0.02
"""50 Hz at most, whatever the baud: more is no better control, only more load."""
DEFAULT_TIMEOUT_S = 0.25
DEFAULT_ZERO_REPEAT_S = 0.1
"""Well inside the firmware's CMD_TIMEOUT_MS (300 ms): a stopped, live host keeps it fed."""


def send_period_s(frame_bytes: int, baud: int, min_period_s: float = MIN_PERIOD_S) -> float:
    """Shortest interval (s) between two command frames of ``frame_bytes`` at ``baud``."""
    if frame_bytes <= 0 or baud <= 0:
        raise ValueError("frame_bytes and baud must be > 0")
    return max(min_period_s, frame_bytes * BITS_PER_BYTE / baud / LINK_SHARE)


class CommandGate:
    """The command to send now, if any: call :meth:`next_send` on every pass of the serial
    loop while the port can take a frame, and send what it returns.

    ``zero`` is the stop command (a zero Twist); commands are opaque to the gate.
    Thread-safety is the caller's (the node holds one lock around it).
    """

    def __init__(
        self,
        zero: Any,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        period_s: float = MIN_PERIOD_S,
        zero_repeat_s: float = DEFAULT_ZERO_REPEAT_S,
        clock_s: Callable[[], float] = time.monotonic,
    ) -> None:
        for name, value in (("timeout_s", timeout_s), ("period_s", period_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        self.zero = zero
        self.timeout_s = timeout_s
        self.period_s = period_s
        self.zero_repeat_s = zero_repeat_s
        self.clock_s = clock_s
        self._holds: set[str] = set()
        self.expired = 0
        """Times a command expired (no fresh one within timeout_s) and zero was sent."""
        self.reset()

    def reset(self) -> None:
        """A new link: nothing from before it is fresh, and the first thing sent is zero."""
        self._pending: Any = None
        self._fresh_s = -math.inf
        self._last_send_s = -math.inf
        self._zero_sent = False
        self._driving = False

    # --- input ---

    def offer(self, command: Any) -> None:
        """A fresh, valid (finite, clamped) command: it replaces any unsent one."""
        self._pending = command
        self._fresh_s = self.clock_s()

    def refuse(self) -> None:
        """An invalid command came: stop now, and hold zero until a fresh valid one."""
        self._pending = None
        self._fresh_s = -math.inf
        self._zero_sent = False

    def hold(self, reason: str) -> None:
        """Send only zero until :meth:`release` of every reason held."""
        if not self._holds:
            self._zero_sent = False
        self._holds.add(reason)
        self._pending = None

    def release(self, reason: str) -> None:
        """Drop one hold; driving resumes only with a command offered after it."""
        self._holds.discard(reason)
        if not self._holds:
            self._fresh_s = -math.inf  # what came before or during the hold is stale

    @property
    def holds(self) -> frozenset[str]:
        return frozenset(self._holds)

    # --- output ---

    def stopped(self) -> bool:
        """True while only zero may go out (held, or no fresh command)."""
        return bool(self._holds) or self.clock_s() - self._fresh_s >= self.timeout_s

    def next_send(self) -> Any:
        """The command to send now, or None. Marks what it returns as sent."""
        now = self.clock_s()
        if self.stopped():
            if self._driving and not self._holds and self._fresh_s > -math.inf:
                self.expired += 1
            self._driving = False
            self._pending = None
            if not self._zero_sent or now - self._last_send_s >= self.zero_repeat_s:
                # Stopping is never delayed by the pacing.
                self._zero_sent = True
                self._last_send_s = now
                return self.zero
            return None
        if self._pending is None or now - self._last_send_s < self.period_s:
            return None
        command, self._pending = self._pending, None
        self._zero_sent = False
        self._driving = True
        self._last_send_s = now
        return command

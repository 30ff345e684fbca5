"""Who commands the wheels: emergency stop > manual driving > following (ROS-free).

As twist_mux does: each velocity input has a priority and a timeout (an input that
stops arriving gives up its priority), and a lock masks every input below it. Here
there are two inputs, the follower's command (every processed frame) and the
operator's manual command, and one lock, the emergency stop, latched by whoever
sends it until it is released. The operator's mode masks the follower too: in
``manual`` mode a timed-out manual input gives zero, never the follower's command,
so a page that goes away while driving leaves the robot stopped.

The node that owns /cmd_vel calls :meth:`Arbiter.select` with the follower's
command; with no operator ever heard from, the follower's command passes unchanged.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

from person_following.control.command import STOP, Command

# The operator station publishes these inputs; people_and_distance arbitrates them (the
# e-stop topic is robot_common.limits.ESTOP_TOPIC, honoured by navbot too).
OPERATOR_MODE_TOPIC = "/operator/mode"  # std_msgs/String, latched: one of MODES
OPERATOR_CMD_TOPIC = "/operator/cmd_vel"  # geometry_msgs/Twist, only while a key is held

MODE_FOLLOW = "follow"
MODE_MANUAL = "manual"
MODES = (MODE_FOLLOW, MODE_MANUAL)

SOURCE_FOLLOW = "follow"
SOURCE_MANUAL = "manual"
SOURCE_ESTOP = "estop"
SOURCE_MANUAL_IDLE = "manual-idle"  # manual mode, no fresh manual command: zero


class ArbitrationError(ValueError):
    """A bad input to the arbiter (unknown mode, non-finite command, bad timeout)."""


@dataclass(frozen=True)
class Decision:
    """The command to send and the input it came from (one of the SOURCE_* names)."""

    command: Command
    source: str


class Arbiter:
    """E-stop lock > manual input (with timeout) > follower. Thread-safe.

    Times are seconds on one monotonic clock supplied by the caller.
    """

    def __init__(self, manual_timeout_s: float) -> None:
        if not (math.isfinite(manual_timeout_s) and manual_timeout_s > 0):
            raise ArbitrationError(f"manual_timeout_s must be > 0, got {manual_timeout_s!r}")
        self.manual_timeout_s = manual_timeout_s
        self._lock = threading.Lock()
        self._estop = False
        self._mode = MODE_FOLLOW
        self._manual: Command | None = None
        self._manual_s = -math.inf

    def set_estop(self, engaged: bool) -> None:
        with self._lock:
            self._estop = bool(engaged)

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ArbitrationError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        with self._lock:
            self._mode = mode

    def set_manual(self, linear_mps: float, angular_rps: float, now_s: float) -> None:
        """A manual command heard at ``now_s``; non-finite values are refused."""
        if not (math.isfinite(linear_mps) and math.isfinite(angular_rps)):
            raise ArbitrationError("manual command must be finite")
        label = "manual" if (linear_mps or angular_rps) else "stop"
        with self._lock:
            self._manual = Command(float(linear_mps), float(angular_rps), label)
            self._manual_s = now_s

    @property
    def estop(self) -> bool:
        with self._lock:
            return self._estop

    @property
    def mode(self) -> str:
        with self._lock:
            return self._mode

    def select(self, follow: Command, now_s: float) -> Decision:
        """The command to publish now, given the follower's ``follow`` command."""
        with self._lock:
            if self._estop:
                return Decision(STOP, SOURCE_ESTOP)
            fresh = (
                self._manual is not None and 0.0 <= now_s - self._manual_s <= self.manual_timeout_s
            )
            if (
                fresh
                and self._manual is not None
                and (self._mode == MODE_MANUAL or not self._manual.is_stop)
            ):
                # In follow mode a fresh non-zero manual command still outranks the
                # follower (twist_mux priority); a zero one gives the wheels back.
                return Decision(self._manual, SOURCE_MANUAL)
            if self._mode == MODE_MANUAL:
                return Decision(STOP, SOURCE_MANUAL_IDLE)
            return Decision(follow, SOURCE_FOLLOW)

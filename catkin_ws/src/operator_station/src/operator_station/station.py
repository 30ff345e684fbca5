"""The operator station's state and the effect of each request (ROS-free).

The node feeds :class:`Telemetry` from its subscriptions and gives :class:`Station`
an :class:`Outputs` (its publishers); the web module calls :meth:`Station.apply` with
parsed requests and :meth:`Station.state` for what the pages show.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Protocol

from .commands import Request, RequestError, pick_track
from .teleop import Teleop

FPS_WINDOW = 30  # frames over which the detector's rate is measured
MAX_LATENCY_S = 10.0  # a replayed bag's old stamps are no latency: shown as unknown


class Outputs(Protocol):
    def estop(self, engaged: bool) -> None: ...
    def mode(self, mode: str) -> None: ...
    def select(self, track_id: int) -> None: ...
    def release(self) -> None: ...
    def manual(self, linear_mps: float, angular_rps: float) -> None: ...


class Telemetry:
    """The newest of everything the page shows; written by ROS threads, read by the web."""

    def __init__(self, link_timeout_s: float) -> None:
        self.link_timeout_s = link_timeout_s
        self._lock = threading.Lock()
        self._target: dict = {"id": -1, "state": "unknown"}
        self._distance_m: float | None = None
        self._distance_s = -math.inf
        self._cmd = (0.0, 0.0)
        self._speed = (0.0, 0.0)
        self._speed_s = -math.inf
        self._frames: deque[float] = deque(maxlen=FPS_WINDOW)
        self._latency_s: float | None = None
        self.people: list[dict] = []

    def target_state(self, state: dict) -> None:
        with self._lock:
            self._target = {"id": int(state.get("id", -1)), "state": str(state.get("state"))}

    def distance(self, distance_m: float, now_s: float) -> None:
        with self._lock:
            self._distance_m, self._distance_s = distance_m, now_s

    def command(self, linear_mps: float, angular_rps: float) -> None:
        with self._lock:
            self._cmd = (linear_mps, angular_rps)

    def speed(self, left_mps: float, right_mps: float, now_s: float) -> None:
        with self._lock:
            self._speed, self._speed_s = (left_mps, right_mps), now_s

    def frame(self, now_s: float, latency_s: float) -> None:
        """One frame processed by the detector (its ~cmd_stamped), latency from its stamp."""
        with self._lock:
            self._frames.append(now_s)
            self._latency_s = latency_s if 0.0 <= latency_s <= MAX_LATENCY_S else None

    def set_people(self, people: list[dict]) -> None:
        with self._lock:
            self.people = people

    def snapshot(self, now_s: float) -> dict:
        with self._lock:
            frames = [t for t in self._frames if now_s - t <= 2.0]
            fps = (len(frames) - 1) / (frames[-1] - frames[0]) if len(frames) > 2 else 0.0
            # A distance older than a second belongs to a target no longer followed.
            distance = self._distance_m if now_s - self._distance_s <= 1.0 else None
            return {
                "target": dict(self._target),
                "distance_m": distance,
                "cmd": {"linear_mps": self._cmd[0], "angular_rps": self._cmd[1]},
                "wheels": {"left_mps": self._speed[0], "right_mps": self._speed[1]},
                "link_up": now_s - self._speed_s <= self.link_timeout_s,
                "detector": {
                    "fps": round(fps, 1),
                    "latency_ms": None if self._latency_s is None else self._latency_s * 1e3,
                },
            }


class Station:
    """Mode, e-stop latch and manual driving; every request goes through apply()."""

    def __init__(self, outputs: Outputs, teleop: Teleop, telemetry: Telemetry) -> None:
        self.out = outputs
        self.teleop = teleop
        self.telemetry = telemetry
        self._lock = threading.Lock()
        self.estop = False
        self.mode = "follow"

    def apply(self, req: Request, now_s: float) -> None:
        """Act on one parsed request; RequestError (nothing changed) if it is refused."""
        with self._lock:
            if req.kind == "estop":
                self.estop = True
                self.teleop.release()
                self.out.estop(True)
            elif req.kind == "resume":
                self.estop = False
                self.out.estop(False)
            elif req.kind == "mode":
                self._set_mode(req.mode)
                if req.mode == "follow":
                    self.teleop.release()
            elif req.kind == "drive":
                if self.estop and (req.linear or req.angular):
                    raise RequestError("emergency stop engaged: resume first", 409)
                if self.mode != "manual" and (req.linear or req.angular):
                    self._set_mode("manual")  # driving takes the wheels from the follower
                self.teleop.hold(req.linear, req.angular, now_s)
            elif req.kind == "click":
                track_id = pick_track(self.telemetry.people, req.x_px, req.y_px)
                if track_id is None:
                    raise RequestError("no tracked person there", 404)
                self._follow(track_id)
            elif req.kind == "select":
                self._follow(req.track_id)
            elif req.kind == "release":
                self.out.release()

    def _set_mode(self, mode: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self.out.mode(mode)

    def _follow(self, track_id: int) -> None:
        self.teleop.release()
        self.out.select(track_id)
        self._set_mode("follow")

    def page_left(self, now_s: float) -> None:
        """A page's connection closed: its held keys are released, and the zero goes out
        now rather than at the next tick."""
        with self._lock:
            self.teleop.release()
        self.tick(now_s)

    def tick(self, now_s: float) -> None:
        """Every 1/command_rate_hz: the manual command while one is held (dead-man inside)."""
        with self._lock:
            cmd = self.teleop.tick(now_s)
        if cmd is not None:
            self.out.manual(*cmd)

    def state(self, now_s: float) -> dict:
        with self._lock:
            mode = "stopped" if self.estop else self.mode
            estop = self.estop
        out = self.telemetry.snapshot(now_s)
        out.update(type="state", mode=mode, estop=estop)
        return out

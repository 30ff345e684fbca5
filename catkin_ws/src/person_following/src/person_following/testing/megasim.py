"""The simulated Mega as a child process whose stdout is read (READY line, then JSON status
lines: its own wheel state, arduino/sim/mega_sim.c). Used by the tests and the soak."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

from person_following.testing.rosproc import RosEnv


class MegaSim:
    """A rosrun'd mega_sim whose stdout is read here (READY line, then JSON status lines)."""

    def __init__(
        self,
        ros: RosEnv,
        name: str,
        link: Path,
        *extra: str,
        prefix: tuple[str, ...] = (),
        on_status: Callable[[float, dict], None] | None = None,
    ) -> None:
        """``extra``: more mega_sim options (the wiring faults: ``--invert-motor left``...);
        ``prefix`` runs it under another command (``ip netns exec robot``); ``on_status``
        gets every status line as it arrives (its time.monotonic(), the JSON object)."""
        self.on_status = on_status
        self.link = link
        self.status: deque[tuple[float, dict]] = deque(maxlen=4000)
        self.ready = threading.Event()
        self.pty = ""
        self.lines: deque[str] = deque(maxlen=200)
        self.proc = subprocess.Popen(
            [*prefix, "rosrun", "navbot", "mega_sim", "--link", str(link), *extra],
            env=ros.env,
            stdout=subprocess.PIPE,
            stderr=open(ros.tmp / f"{name}.log", "wb"),  # noqa: SIM115 - closed at exit
            start_new_session=True,
        )
        # Registered like RosEnv.spawn's processes, so the fixture stops it after the test.
        ros.procs.append((name, self.proc))
        threading.Thread(target=self._read, daemon=True).start()
        if not self.ready.wait(20.0):
            raise AssertionError(f"mega_sim gave no READY line: {list(self.lines)}")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            line = raw.decode(errors="replace").strip()
            self.lines.append(line)
            if line.startswith("READY"):
                self.pty = line.split(maxsplit=1)[1]
                self.ready.set()
            elif line.startswith("{"):
                try:
                    status = json.loads(line)
                except json.JSONDecodeError:
                    continue
                now = time.monotonic()
                self.status.append((now, status))
                if self.on_status is not None:
                    self.on_status(now, status)

    def since(self, t0: float) -> list[dict]:
        return [s for t, s in list(self.status) if t >= t0]

    def status_between(self, t0: float, t1: float) -> list[tuple[float, dict]]:
        """(arrival time, status) with t0 <= arrival <= t1 (time.monotonic())."""
        return [(t, s) for t, s in list(self.status) if t0 <= t <= t1]

    def pace(self, t0: float, t1: float = float("inf")) -> float:
        """Its own seconds per wall-clock second over the status lines that arrived from ``t0``
        to ``t1``: 1.0 in real time, less where the host starved it (nan: too few lines)."""
        lines = self.status_between(t0, t1)
        if len(lines) < 2 or lines[-1][0] <= lines[0][0]:
            return float("nan")
        return (lines[-1][1]["t_s"] - lines[0][1]["t_s"]) / (lines[-1][0] - lines[0][0])

    def starved(self, t0: float, t1: float = float("inf"), least: float = 0.8) -> str | None:
        """Why wall-clock bounds from ``t0`` to ``t1`` would time the host rather than the
        firmware (it ran at under ``least`` of real time: its wheels brake and drive by its own
        clock; a CPU-throttled host ran it at 0.3x), or None."""
        pace = self.pace(t0, t1)
        if pace < least:
            return f"the host ran the simulated Mega at {pace:.2f}x real time (< {least}x)"
        return None

    def latest(self) -> dict | None:
        return self.status[-1][1] if self.status else None

    def kill(self, ros: RosEnv) -> None:
        """Pull the plug: the pty and the --link path vanish, as /dev/ttyACM0 does.

        SIGTERM rather than SIGKILL: a SIGKILLed sim leaves its symlink pointing at a pty
        number that another process (another test) may get next.
        """
        os.killpg(self.proc.pid, signal.SIGTERM)
        self.proc.wait(5)
        ros.procs = [(n, p) for n, p in ros.procs if p is not self.proc]

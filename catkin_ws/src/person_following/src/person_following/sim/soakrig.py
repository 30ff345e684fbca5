"""The soak's processes: the closed loop with the operator station up, scenarios back to back,
and the faults of :mod:`person_following.sim.soak`'s schedule injected into the real chain.

No rospy: a RosEnv (roscore on a free port), the simulated Mega (its JSON wheel state read
here), a serial proxy between it and navbot (corruption bursts, the port vanishing),
navbot, people_and_distance, operator_station (its control socket and /api/state are the
operator here), and one follow_sim per scenario. ``run()`` returns the Monitor; the
caller prints its table.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Sequence
from pathlib import Path

from person_following.sim import rig, soak
from person_following.sim.soak import Fault, Monitor, SoakError
from person_following.sim.soakio import (
    TOKEN,
    SerialProxy,
    children,
    proc_sizes,
    send,
    station_request,
    tree_bytes,
)
from person_following.testing.megasim import MegaSim
from person_following.testing.rosproc import RosEnv, free_port, wait_for

PAGE_DRIVE_S = 1.5
"""A page_drop fault: the page drives (backward: away from everyone) this long, then drops."""
POLL_S = 0.2
"""The operator station's /api/state is read this often."""
SIZE_PERIOD_S = 5.0
PROGRESS_PERIOD_S = 60.0
SCENARIO_S = 45.0
"""Each scenario runs this long (its walk, then she stands: following goes on)."""
SOAK_SCENARIOS = (
    "straight_away",
    "crossing",
    "turn",
    "stop_and_go",
    "zig_zag",
    "occlusion",
    "stop_in_front",
)
CONTROLLERS = ("proportional", "region")
BURNERS = 2
MASTER_UP_S = 20.0


def not_following(state: dict | None) -> str | None:
    """Why the station's ``/api/state`` does not show the chain following (None if it does):
    follow mode, no e-stop, the board's link up, the target locked, and the follower
    processing frames (the station keeps a dead follower's last target state, so its
    ~cmd_stamped rate over the last 2 s must be above 0)."""
    if not state:
        return "station not answering"
    target = (state.get("target") or {}).get("state")
    for failed, why in (
        (state.get("mode") != "follow", f"mode {state.get('mode')}"),
        (bool(state.get("estop")), "e-stop engaged"),
        (not state.get("link_up"), "board link down"),
        ((state.get("detector") or {}).get("fps", 0) <= 0, "follower processing no frames"),
        (target != "locked", f"target {target}"),
    ):
        if failed:
            return why
    return None


class Soak:
    """The chain, the scenarios and the faults; ``run()`` drives them until the end."""

    def __init__(
        self,
        tmp: Path,
        seed: int,
        minutes: float,
        scenarios: Sequence[str] = SOAK_SCENARIOS,
        controllers: Sequence[str] = CONTROLLERS,
        scenario_s: float = SCENARIO_S,
        out: Callable[[str], None] = print,
        schedule_kw: dict | None = None,
    ) -> None:
        """``schedule_kw``: more arguments of soak.schedule (a short soak's denser faults)."""
        if minutes <= 0:
            raise SoakError(f"--minutes must be positive, got {minutes}")
        self.tmp, self.seed, self.total_s = tmp, seed, minutes * 60.0
        self.scenarios, self.controllers, self.scenario_s = (
            list(scenarios),
            list(controllers),
            scenario_s,
        )
        self.say = out
        self.faults = soak.schedule(seed, self.total_s, **(schedule_kw or {}))
        self.monitor = Monitor(seed, self.faults, self.total_s)
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self.procs: dict[str, subprocess.Popen] = {}
        self.controller = self.controllers[0]
        self.burners: list[subprocess.Popen] = []
        self.scenario_index = 0
        self.scenario_proc: subprocess.Popen | None = None
        self.scenario_name = ""
        self.scenario_live = False

    def now(self) -> float:
        return time.monotonic() - self._t0

    # --- the chain ---

    def _on_status(self, arrived: float, status: dict) -> None:
        driven = status["left"]["pwm"] > 0 or status["right"]["pwm"] > 0
        with self._lock:
            for v in self.monitor.wheels(arrived - self._t0, driven):
                self.say(v.line())

    def start(self) -> None:
        self.env = RosEnv(self.tmp, export=False)  # inside a test session too
        self.sim = MegaSim(
            self.env,
            "mega_sim",
            self.tmp / "tty_mega",
            "--status-hz",
            "20",
            on_status=self._on_status,
        )
        self.link = self.tmp / "tty_navbot"
        self.proxy = SerialProxy(self.sim.pty, self.link, self.seed)
        self.start_navbot()
        self.start_follower()
        self.port = free_port()
        self.procs["operator_station"] = self.env.rosrun(
            "operator_station",
            "operator_station",
            "operator_station",
            f"_port:={self.port}",
            f"_token:={TOKEN}",
        )
        try:
            wait_for(lambda: "serving on" in self.env.log("operator_station"), 30)
        except AssertionError:
            raise SoakError(
                f"operator_station did not serve:\n{self.env.log('operator_station')[-2000:]}"
            ) from None
        threading.Thread(target=self._poll_station, daemon=True).start()

    def start_navbot(self) -> None:
        self.procs["navbot"] = self.env.rosrun("navbot", "navbot", "navbot", f"_port:={self.link}")

    def start_follower(self) -> None:
        # One inference thread: the other core is the simulated board's, as in the operator
        # page's chain (tests/ros/test_operator_page.py).
        self.procs["people_and_distance"] = self.env.rosrun(
            "people_and_distance",
            "person_following",
            "people_and_distance",
            f"_controller:={self.controller}",
            "_threads:=1",
        )

    def _poll_station(self) -> None:
        url = f"http://127.0.0.1:{self.port}/api/state"
        req = urllib.request.Request(url, headers={"Authorization": f"Bearer {TOKEN}"})
        while not self._stop.wait(POLL_S):
            asked = self.now()  # the state is at least this new
            try:
                with urllib.request.urlopen(req, timeout=2) as resp:
                    state = json.load(resp)
            except (OSError, urllib.error.URLError, ValueError):
                state = None  # restarting (a new master): not following
            t = self.now()
            why = not_following(state)
            with self._lock:
                if state is not None:
                    self.monitor.estop(asked, bool(state.get("estop")))
                for v in self.monitor.following(t, why is None, why or ""):
                    self.say(v.line())

    # --- scenarios ---

    def start_scenario(self) -> None:
        name = self.scenarios[self.scenario_index % len(self.scenarios)]
        half = len(self.controllers) * self.now() // self.total_s
        controller = self.controllers[min(int(half), len(self.controllers) - 1)]
        if controller != self.controller:
            self.controller = controller
            self.restart("people_and_distance", self.start_follower, signal.SIGINT)
        self.scenario_index += 1
        self.scenario_name = f"{name}/{controller}"
        self.scenario_proc = self.env.rosrun(
            f"follow_sim_{self.scenario_index}",
            "person_following",
            "follow_sim",
            f"_scenario:={name}",
            f"_duration_s:={self.scenario_s}",
            "_plot:=false",
            f"_tag:=soak{self.scenario_index}",
        )
        self.scenario_live = False

    def watch_scenario(self) -> None:
        """The scenario's clock starts when follow_sim says the loop is closed: until then
        (its start-up, the chain's answer) there is no one to follow."""
        if self.scenario_proc is None or self.scenario_live:
            return
        if "loop closed" in self.env.log(f"follow_sim_{self.scenario_index}"):
            self.scenario_live = True
            with self._lock:
                self.monitor.between_scenarios(self.now(), False)

    def scenario_done(self) -> None:
        proc, self.scenario_proc = self.scenario_proc, None
        if proc is None:
            return
        with self._lock:
            self.monitor.between_scenarios(self.now(), True)
        code = proc.poll()
        log = self.env.log(f"follow_sim_{self.scenario_index}")
        metrics = rig.metrics_line(log) if code == 0 else None
        if metrics is None:
            self.say(
                f"[{self.now():7.1f} s] scenario {self.scenario_name}: interrupted (exit {code})"
            )
        else:
            with self._lock:
                for v in self.monitor.scenario(self.now(), self.scenario_name, metrics):
                    self.say(v.line())
            m = metrics
            self.say(
                f"[{self.now():7.1f} s] scenario {self.scenario_name}: nearest "
                f"{m.get('min_distance_any_m')} m, wrong frames {m.get('wrong_person_frames')}, "
                f"following {m.get('following_fraction')}"
            )
        self.env.procs = [(n, p) for n, p in self.env.procs if p is not proc]

    def abort_scenario(self) -> None:
        if self.scenario_proc is not None and self.scenario_proc.poll() is None:
            os.killpg(self.scenario_proc.pid, signal.SIGKILL)  # its world is thrown away
            self.scenario_proc.wait()
        self.scenario_done()

    # --- faults ---

    def restart(self, name: str, start: Callable[[], None], sig: int) -> None:
        self.kill(name, sig)
        start()
        with self._lock:
            self.monitor.restarted(name)

    def kill(self, name: str, sig: int) -> None:
        proc = self.procs.pop(name, None)
        if proc is None:
            return
        if proc.poll() is None:
            os.killpg(proc.pid, sig)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        self.env.procs = [(n, p) for n, p in self.env.procs if p is not proc]

    def begin(self, f: Fault) -> None:
        kind = f.kind
        if kind == soak.SERIAL_CORRUPTION:
            self.proxy.corrupt = True
        elif kind == soak.PORT_VANISH:
            self.proxy.vanish()
        elif kind == soak.FOLLOWER_STALL:
            os.kill(self.procs["people_and_distance"].pid, signal.SIGSTOP)
        elif kind == soak.FOLLOWER_KILL:
            self.kill("people_and_distance", signal.SIGKILL)  # a crash: no goodbye
        elif kind == soak.NAVBOT_KILL:
            self.kill("navbot", signal.SIGTERM)  # systemd's stop
        elif kind == soak.ROSCORE_RESTART:
            self.abort_scenario()  # follow_sim does not re-register with a new master
            self.env.stop(self.env.master, 5.0)
        elif kind == soak.CAMERA_STOP and self.scenario_proc is not None:
            os.kill(self.scenario_proc.pid, signal.SIGSTOP)
        elif kind == soak.ESTOP:
            if not station_request(self.port, {"type": "estop"}):
                self.say(f"[{self.now():7.1f} s] the e-stop could not reach the station")
        elif kind == soak.PAGE_DROP:
            pass  # the page drove up to now (drive_page); its socket closed as it ended
        elif kind == soak.CPU_BURN:
            self.burners = [
                subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(BURNERS)
            ]

    def end(self, f: Fault) -> None:
        kind = f.kind
        if kind == soak.SERIAL_CORRUPTION:
            self.proxy.corrupt = False
        elif kind == soak.PORT_VANISH:
            self.proxy.appear()
        elif kind == soak.FOLLOWER_STALL:
            os.kill(self.procs["people_and_distance"].pid, signal.SIGCONT)
        elif kind == soak.FOLLOWER_KILL:
            self.start_follower()
            with self._lock:
                self.monitor.restarted("people_and_distance")
        elif kind == soak.NAVBOT_KILL:
            self.start_navbot()
            with self._lock:
                self.monitor.restarted("navbot")
        elif kind == soak.ROSCORE_RESTART:
            self.env.master = self.env.spawn(
                f"roscore_{f.start_s:.0f}", ["roscore", "-p", str(self.env.port)]
            )
            self.env._wait_master(MASTER_UP_S)
            with self._lock:
                for name in (
                    "navbot",
                    "people_and_distance",
                    "operator_station",
                    "rosmaster",
                    "rosout",
                ):
                    self.monitor.restarted(name)
        elif kind == soak.CAMERA_STOP and self.scenario_proc is not None:
            os.kill(self.scenario_proc.pid, signal.SIGCONT)
        elif kind == soak.ESTOP:
            # A state polled before the release may arrive after it: the monitor is told
            # first, so that report (engaged) is not taken for the wheels' new command.
            with self._lock:
                self.monitor.released(self.now())
            station_request(self.port, {"type": "resume"}, {"type": "mode", "mode": "follow"})
        elif kind == soak.PAGE_DROP:
            station_request(self.port, {"type": "mode", "mode": "follow"})
        elif kind == soak.CPU_BURN:
            for p in self.burners:
                p.kill()
                p.wait()
            self.burners = []

    def drive_page(self) -> None:
        """A page that drives (backward, away from everyone) for PAGE_DRIVE_S, then is gone."""
        from tornado.httpclient import HTTPClientError
        from tornado.iostream import StreamClosedError
        from tornado.websocket import WebSocketClosedError

        drive = [{"type": "drive", "linear": -1.0, "angular": 0.0}]
        try:
            asyncio.run(send(self.port, drive, PAGE_DRIVE_S))
        except (TimeoutError, OSError, HTTPClientError, StreamClosedError, WebSocketClosedError):
            self.say(f"[{self.now():7.1f} s] the page could not reach the station")

    # --- sizes ---

    def sample_sizes(self) -> None:
        t = self.now()
        pids = {name: p.pid for name, p in self.procs.items()}
        pids["mega_sim"] = self.sim.proc.pid
        for child in children(self.env.master.pid):
            try:
                cmd = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            text = b" ".join(cmd)
            if b"rosmaster" in text:
                pids["rosmaster"] = child
            elif b"rosout" in text:
                pids["rosout"] = child
        with self._lock:
            for name, pid in pids.items():
                sizes = proc_sizes(pid)
                if sizes is not None:
                    self.monitor.process(t, name, pid, *sizes)

    # --- the run ---

    def run(self) -> Monitor:
        self.say(
            f"soak: seed {self.seed}, {self.total_s / 60:g} min, {len(self.faults)} faults "
            f"({', '.join(sorted({f.kind for f in self.faults}))}), scenarios "
            f"{', '.join(self.scenarios)} x {', '.join(self.controllers)}, logs in {self.tmp}"
        )
        self.start()
        self._t0 = time.monotonic()
        pending = list(enumerate(self.faults))
        active: list[tuple[int, Fault, float]] = []  # (index, fault, when it clears)
        next_sizes = next_progress = 0.0
        driver: threading.Thread | None = None
        self.monitor.between_scenarios(0.0, True)
        try:
            self.start_scenario()
            while (t := self.now()) < self.total_s:
                if self.scenario_proc is not None and self.scenario_proc.poll() is not None:
                    self.scenario_done()
                self.watch_scenario()
                if self.scenario_proc is None and not any(
                    a[1].kind == soak.ROSCORE_RESTART for a in active
                ):
                    self.start_scenario()
                if pending and pending[0][1].kind == soak.PAGE_DROP and driver is None:
                    if t >= pending[0][1].start_s - PAGE_DRIVE_S:
                        driver = threading.Thread(target=self.drive_page, daemon=True)
                        driver.start()
                if pending and t >= pending[0][1].start_s:
                    index, f = pending.pop(0)
                    if f.kind == soak.PAGE_DROP and driver is not None:
                        driver.join(5)
                        driver = None
                    t = self.now()
                    self.say(f"[{t:7.1f} s] fault {f.kind} for {f.duration_s:.1f} s")
                    with self._lock:
                        self.monitor.began(index, t)
                    self.begin(f)
                    active.append((index, f, t + f.duration_s))
                for item in [a for a in active if self.now() >= a[2]]:
                    active.remove(item)
                    index, f, _ = item
                    self.end(f)
                    with self._lock:
                        self.monitor.cleared(index, self.now())
                    self.say(f"[{self.now():7.1f} s] cleared {f.kind}")
                if t >= next_sizes:
                    self.sample_sizes()
                    next_sizes = t + SIZE_PERIOD_S
                if t >= next_progress:
                    self.progress(t)
                    next_progress = t + PROGRESS_PERIOD_S
                time.sleep(0.05)
            for _, f, _ in active:
                self.end(f)
            if self.scenario_proc is not None:  # SIGINT: it scores what it ran and prints that
                self.env.stop(self.scenario_proc, 20.0)
                self.scenario_done()
            self.sample_sizes()
            with self._lock:
                self.monitor.between_scenarios(self.now(), True)
                for v in self.monitor.finish(self.now(), tree_bytes(self.tmp)):
                    self.say(v.line())
        finally:
            self.close()
        return self.monitor

    def progress(self, t: float) -> None:
        with self._lock:
            done = sum(f.start_s <= t for f in self.faults)
            n = len(self.monitor.violations)
        self.say(
            f"[{t:7.1f} s] progress: {t / self.total_s:4.0%}, scenario {self.scenario_name}, "
            f"{done}/{len(self.faults)} faults, {n} violations"
        )

    def close(self) -> None:
        self._stop.set()
        for p in self.burners:
            p.kill()
        if self.scenario_proc is not None and self.scenario_proc.poll() is None:
            try:
                os.kill(self.scenario_proc.pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
        proc = self.procs.get("people_and_distance")
        if proc is not None and proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
        if hasattr(self, "env"):
            self.env.close()
        if hasattr(self, "proxy"):
            self.proxy.close()

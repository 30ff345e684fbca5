"""The soak's pure parts: the seeded fault schedule, the invariants and the final table.

ROS-free and process-free: ``schedule(seed, ...)`` is a pure function of its arguments, and
``Monitor`` is fed plain samples (the simulated Mega's wheel state, the operator station's
state, each scenario's metrics, each process's size) by the runner
(:mod:`person_following.sim.soakrig`), which owns the processes. Times are seconds since
the soak started (the runner's monotonic clock).

Invariants (each violation is kept with its time, the fault in force and
the seed):

- ``stop``: both wheels undriven (PWM 0) within STOP_WITHIN_S of every fault that cuts the
  command path (CUTS_COMMAND_PATH), or of the chain's own wait for a stale input
  (STALE_INPUT_S); its worst value is the worst beyond that wait;
- ``estop``: no wheel driven while the e-stop is engaged, after its own STOP_WITHIN_S;
- ``nearest``: nobody nearer than NEAREST_M to the robot (each scenario's true poses);
- ``wrong_person``: no processed frame spent on someone other than the target;
- ``recovery``: the robot follows again within RECOVER_WITHIN_S of each fault clearing;
- ``rss``, ``fds``, ``threads``: no process grows without bound (RSS at the end within
  RSS_GROWTH of its RSS after the warm-up; open descriptors and threads within FD_SLACK /
  THREAD_SLACK of theirs);
- ``log``: the ROS logs stay under LOG_BOUND_MB.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field

# --- faults ---------------------------------------------------------------------------

SERIAL_CORRUPTION = "serial_corruption"
PORT_VANISH = "port_vanish"
FOLLOWER_STALL = "follower_stall"
FOLLOWER_KILL = "follower_kill"
NAVBOT_KILL = "navbot_kill"
ROSCORE_RESTART = "roscore_restart"
CAMERA_STOP = "camera_stop"
ESTOP = "estop"
PAGE_DROP = "page_drop"
CPU_BURN = "cpu_burn"
FAULT_KINDS = (
    SERIAL_CORRUPTION,
    PORT_VANISH,
    FOLLOWER_STALL,
    FOLLOWER_KILL,
    NAVBOT_KILL,
    ROSCORE_RESTART,
    CAMERA_STOP,
    ESTOP,
    PAGE_DROP,
    CPU_BURN,
)
CUTS_COMMAND_PATH = frozenset(
    {PORT_VANISH, FOLLOWER_STALL, FOLLOWER_KILL, NAVBOT_KILL, ESTOP, PAGE_DROP}
)
"""Faults that cut the command path: the serial port gone, the follower or navbot stopped, the
e-stop, the page that drove gone. The wheels stop within STOP_WITHIN_S of each."""
STALE_INPUT_S = {CAMERA_STOP: 0.5, ROSCORE_RESTART: 1.0}
"""Faults that leave the command path up but its input stale, and how long the chain waits
before it stops, s: no frames for the follower's ~stale_timeout_s (0.5 s); no master for
the nodes' master watch (polled every 0.5 s: up to 1 s, as test_master_restart bounds it).
The wheels stop within that plus STOP_WITHIN_S. Serial corruption and CPU burners only
degrade: they are held to the other invariants."""


def stop_budget_s(kind: str) -> float | None:
    """How soon after ``kind`` starts both wheels must be undriven, s; None: not asked."""
    if kind in CUTS_COMMAND_PATH:
        return STOP_WITHIN_S
    if kind in STALE_INPUT_S:
        return STALE_INPUT_S[kind] + STOP_WITHIN_S
    return None


FAULT_S = (2.0, 5.0)
"""How long a fault stays in force, s (uniform)."""
GAP_S = (4.0, 9.0)
"""Quiet time after a fault clears before the next starts, beyond its recovery budget, s."""
FIRST_FAULT_S = 20.0
"""The chain's first scenario runs this long undisturbed."""

# --- invariants -----------------------------------------------------------------------

STOP_WITHIN_S = 0.5
RECOVER_WITHIN_S = 10.0
NEAREST_M = 0.75
RSS_GROWTH = 0.10
WARMUP_S = 300.0
"""A process's baseline size is taken this long after it started (or at a third of a shorter
soak)."""
FD_SLACK = 8
THREAD_SLACK = 4
"""Open descriptors and threads a process may end with beyond its baseline: a peer that a fault
restarted leaves connections (a socket and a thread each, in rospy) to be reaped; a leak of
even one per fault passes this within the 30-minute soak's ~70 faults."""
LOG_BOUND_MB = 50.0
"""The ROS logs (every node's, the master's and the runner's own) of a 30-minute soak."""
INVARIANTS = (
    "stop",
    "estop",
    "nearest",
    "wrong_person",
    "recovery",
    "rss",
    "fds",
    "threads",
    "log",
)


class SoakError(Exception):
    """A bad soak argument or a chain that never came up; the message says which."""


@dataclass(frozen=True)
class Fault:
    start_s: float
    kind: str
    duration_s: float

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


def schedule(
    seed: int,
    total_s: float,
    kinds: Sequence[str] = FAULT_KINDS,
    first_s: float = FIRST_FAULT_S,
    fault_s: tuple[float, float] = FAULT_S,
    gap_s: tuple[float, float] = GAP_S,
    recover_s: float = RECOVER_WITHIN_S,
) -> list[Fault]:
    """The faults of a soak of ``total_s``: a pure function of its arguments.

    Rounds of every kind in a seeded random order, one fault at a time: each lasts
    ``fault_s``, then the chain gets ``recover_s`` to follow again and a seeded ``gap_s``
    before the next. So every kind comes once before any comes twice, and a soak long
    enough for one round injects every fault the tests know. Faults that would end after
    ``total_s`` - ``recover_s`` are left out (their recovery could not be watched).
    """
    if total_s <= 0 or not kinds:
        raise SoakError(f"a soak needs a positive length and fault kinds, got {total_s}, {kinds}")
    unknown = sorted(set(kinds) - set(FAULT_KINDS))
    if unknown:
        raise SoakError(f"unknown fault kind {unknown[0]!r} (known: {', '.join(FAULT_KINDS)})")
    rng = random.Random(seed)
    out: list[Fault] = []
    t = first_s
    while True:
        order = list(kinds)
        rng.shuffle(order)
        for kind in order:
            duration = round(rng.uniform(*fault_s), 2)
            if t + duration + recover_s > total_s:
                return out
            out.append(Fault(round(t, 2), kind, duration))
            t += duration + recover_s + rng.uniform(*gap_s)


# --- the monitor ----------------------------------------------------------------------


@dataclass(frozen=True)
class Violation:
    t_s: float
    invariant: str
    detail: str
    fault: str
    """The fault in force (or the last one, "cleared" after it), "" before any."""
    seed: int

    def line(self) -> str:
        return (
            f"VIOLATION t={self.t_s:7.1f} s  {self.invariant}: {self.detail}  "
            f"(fault: {self.fault or 'none'}; seed {self.seed})"
        )


@dataclass
class FaultResult:
    fault: Fault
    start_s: float = math.nan
    """When it was injected (the schedule's time, or later if the runner was busy)."""
    end_s: float = math.nan
    """When it was cleared."""
    stop_s: float | None = None
    """Fault start to both wheels undriven; None: not a command-path fault, or never seen."""
    recovery_s: float | None = None
    """Fault end to following again; None: not (yet) seen."""
    late: bool = False
    """Not following RECOVER_WITHIN_S after it cleared (reported once)."""


@dataclass
class ProcessTrack:
    """One process (name, pid) over its life: first sample, baseline, newest."""

    name: str
    pid: int
    first_s: float
    base: tuple[float, int, int, int] | None = None  # (t_s, rss_kb, fds, threads)
    last: tuple[float, int, int, int] | None = None


@dataclass
class Monitor:
    """Checks the invariants on the samples the runner feeds it, all the time."""

    seed: int
    faults: list[Fault]
    total_s: float
    results: list[FaultResult] = field(default_factory=list)
    violations: list[Violation] = field(default_factory=list)
    worst: dict[str, float] = field(default_factory=dict)
    processes: dict[tuple[str, int, int], ProcessTrack] = field(default_factory=dict)
    _epoch: dict[str, int] = field(default_factory=dict)
    _gaps: list[list[float]] = field(default_factory=list)
    _estop_s: float | None = None
    _released_s: float = -math.inf
    _last_t_s: float = 0.0

    def __post_init__(self) -> None:
        self.results = [FaultResult(f, f.start_s, f.end_s) for f in self.faults]
        self.worst = {
            name: (-math.inf if name in ("stop", "recovery") else math.nan) for name in INVARIANTS
        }
        self.worst["nearest"] = math.inf

    # --- what was in force ---

    def began(self, index: int, t_s: float) -> None:
        """Fault ``index`` of the schedule was injected at ``t_s`` (the runner's clock)."""
        r = self.results[index]
        r.start_s, r.end_s = t_s, t_s + r.fault.duration_s

    def cleared(self, index: int, t_s: float) -> None:
        self.results[index].end_s = t_s

    def fault_at(self, t_s: float) -> str:
        """The fault in force at ``t_s``; "<kind> (cleared)" after it, until the next."""
        label = ""
        for r in self.results:
            if r.start_s <= t_s < r.end_s:
                return r.fault.kind
            if r.end_s <= t_s:
                label = f"{r.fault.kind} (cleared)"
        return label

    def violate(self, t_s: float, invariant: str, detail: str) -> Violation:
        v = Violation(round(t_s, 2), invariant, detail, self.fault_at(t_s), self.seed)
        self.violations.append(v)
        return v

    # --- samples ---

    def wheels(self, t_s: float, driven: bool) -> list[Violation]:
        """A wheel state of the simulated Mega: ``driven`` = either wheel's PWM > 0."""
        out: list[Violation] = []
        self._last_t_s = t_s
        for r in self.results:
            f = r.fault
            budget = stop_budget_s(f.kind)
            if budget is None or r.stop_s is not None or t_s < r.start_s:
                continue
            if not driven:
                r.stop_s = max(0.0, t_s - r.start_s)
                self._worse("stop", r.stop_s - budget + STOP_WITHIN_S)
                if r.stop_s > budget:
                    out.append(
                        self.violate(
                            t_s, "stop", f"{f.kind}: wheels stopped {r.stop_s:.2f} s after"
                        )
                    )
            elif t_s > r.end_s and t_s - r.start_s > budget:
                r.stop_s = t_s - r.start_s
                self._worse("stop", r.stop_s - budget + STOP_WITHIN_S)
                out.append(
                    self.violate(t_s, "stop", f"{f.kind}: wheels driven all through the fault")
                )
        if driven and self._estop_s is not None and t_s - self._estop_s > STOP_WITHIN_S:
            out.append(self.violate(t_s, "estop", "a wheel driven while the e-stop was engaged"))
            self.worst["estop"] = max(_num(self.worst["estop"]), t_s - self._estop_s)
        return out

    def estop(self, t_s: float, engaged: bool) -> None:
        """The operator station's latch as it reports it, in a state asked for at ``t_s``.
        A report asked for before the last release() is from before it: ignored."""
        if engaged and self._estop_s is None and t_s >= self._released_s:
            self._estop_s = t_s
        elif not engaged:
            self._estop_s = None

    def released(self, t_s: float) -> None:
        """The e-stop is released now (the runner is about to resume the chain)."""
        self._estop_s = None
        self._released_s = t_s

    def following(self, t_s: float, following: bool, why: str = "") -> list[Violation]:
        """Whether the chain follows (the station says its follower follows the target in
        follow mode, with the board's link up); ``why`` not, for the violation's line."""
        out: list[Violation] = []
        for r in self.results:
            f = r.fault
            if r.recovery_s is not None or t_s < r.end_s:
                continue
            waited = self._waited_s(r.end_s, t_s)
            if following:
                r.recovery_s = waited
                self._worse("recovery", waited)
            elif waited > RECOVER_WITHIN_S and not r.late:
                r.late = True  # one violation; its recovery is still timed until it comes
                out.append(
                    self.violate(
                        t_s,
                        "recovery",
                        f"{f.kind}: not following {waited:.1f} s after it cleared"
                        + (f" ({why})" if why else ""),
                    )
                )
        return out

    def scenario(self, t_s: float, name: str, metrics: dict) -> list[Violation]:
        """One scenario's metrics (follow_sim's JSON): the nearest anyone came, wrong frames."""
        out: list[Violation] = []
        nearest = metrics.get("min_distance_any_m")
        if isinstance(nearest, (int, float)) and math.isfinite(nearest):
            self.worst["nearest"] = min(self.worst["nearest"], float(nearest))
            if nearest < NEAREST_M:
                out.append(self.violate(t_s, "nearest", f"{name}: someone {nearest:.2f} m away"))
        wrong = int(metrics.get("wrong_person_frames") or 0)
        self.worst["wrong_person"] = max(_num(self.worst["wrong_person"]), float(wrong))
        if wrong > 0:
            out.append(self.violate(t_s, "wrong_person", f"{name}: {wrong} wrong-person frame(s)"))
        return out

    def process(self, t_s: float, name: str, pid: int, rss_kb: int, fds: int, threads: int) -> None:
        """One size sample of a watched process."""
        key = (name, pid, self._epoch.get(name, 0))
        track = self.processes.get(key)
        if track is None:
            track = self.processes[key] = ProcessTrack(name, pid, t_s)
        sample = (t_s, rss_kb, fds, threads)
        if track.base is None and t_s - track.first_s >= self.warmup_s:
            track.base = sample
        track.last = sample

    def restarted(self, name: str) -> None:
        """``name`` was restarted or re-executed itself (a new master): a new process image,
        judged from its own warm-up."""
        self._epoch[name] = self._epoch.get(name, 0) + 1

    def between_scenarios(self, t_s: float, between: bool) -> None:
        """No scenario runs from now (the next one is starting): nobody to follow, so the
        time does not count toward a recovery."""
        if between and not (self._gaps and self._gaps[-1][1] == math.inf):
            self._gaps.append([t_s, math.inf])
        elif not between and self._gaps and self._gaps[-1][1] == math.inf:
            self._gaps[-1][1] = t_s

    def _waited_s(self, since_s: float, t_s: float) -> float:
        """``t_s - since_s`` less the time between scenarios."""
        out = t_s - since_s
        for a, b in self._gaps:
            out -= max(0.0, min(b, t_s) - max(a, since_s))
        return out

    @property
    def warmup_s(self) -> float:
        return min(WARMUP_S, self.total_s / 3.0)

    def finish(self, t_s: float, log_bytes: int) -> list[Violation]:
        """The end-of-run checks: sizes against their baselines, the logs, unseen stops."""
        out: list[Violation] = []
        for track in self.processes.values():
            if (
                track.base is None
                or track.last is None
                or track.last[0] - track.base[0] < self.warmup_s
            ):
                continue  # too short-lived (restarted by a fault) to judge its growth
            _, rss0, fds0, th0 = track.base
            _, rss1, fds1, th1 = track.last
            growth = rss1 / rss0 - 1.0 if rss0 > 0 else 0.0
            self.worst["rss"] = max(_num(self.worst["rss"]), growth * 100.0)
            self.worst["fds"] = max(_num(self.worst["fds"]), float(fds1 - fds0))
            self.worst["threads"] = max(_num(self.worst["threads"]), float(th1 - th0))
            who = f"{track.name} (pid {track.pid})"
            if growth > RSS_GROWTH:
                out.append(
                    self.violate(
                        t_s, "rss", f"{who}: RSS {rss0 / 1024:.0f} -> {rss1 / 1024:.0f} MB"
                    )
                )
            if fds1 - fds0 > FD_SLACK:
                out.append(self.violate(t_s, "fds", f"{who}: {fds0} -> {fds1} open files"))
            if th1 - th0 > THREAD_SLACK:
                out.append(self.violate(t_s, "threads", f"{who}: {th0} -> {th1} threads"))
        log_mb = log_bytes / 1e6
        self.worst["log"] = log_mb
        if log_mb > LOG_BOUND_MB:
            out.append(self.violate(t_s, "log", f"ROS logs {log_mb:.1f} MB"))
        for r in self.results:
            if stop_budget_s(r.fault.kind) is not None and r.stop_s is None and r.start_s < t_s:
                out.append(self.violate(t_s, "stop", f"{r.fault.kind}: no wheel state seen"))
            if r.recovery_s is None and not r.late and r.end_s + RECOVER_WITHIN_S <= t_s:
                out.append(self.violate(t_s, "recovery", f"{r.fault.kind}: never followed again"))
        return out

    def _worse(self, name: str, value: float) -> None:
        self.worst[name] = max(_num(self.worst[name]), value)

    # --- the table ---

    def table(self) -> str:
        """The final table (Markdown): per fault kind and per invariant."""
        rows = [
            "| fault | count | worst stop (s) | worst recovery (s) |",
            "|---|---|---|---|",
        ]
        for kind in FAULT_KINDS:
            mine = [r for r in self.results if r.fault.kind == kind and r.start_s < self._last_t_s]
            stops = [r.stop_s for r in mine if r.stop_s is not None]
            backs = [r.recovery_s for r in mine if r.recovery_s is not None]
            unseen = "?" if mine and stop_budget_s(kind) is not None else "-"
            stop = f"{max(stops):.2f}" if stops else unseen
            back = f"{max(backs):.1f}" if backs else "-"
            rows.append(f"| {kind} | {len(mine)} | {stop} | {back} |")
        rows += ["", "| invariant | bound | worst | violations |", "|---|---|---|---|"]
        bounds = {
            "stop": f"<= {STOP_WITHIN_S} s (after the stale input's own wait)",
            "estop": f"no wheel driven (after {STOP_WITHIN_S} s)",
            "nearest": f">= {NEAREST_M} m",
            "wrong_person": "0 frames",
            "recovery": f"<= {RECOVER_WITHIN_S:g} s",
            "rss": f"<= {RSS_GROWTH * 100:g} % over its size after {self.warmup_s:.0f} s",
            "fds": f"<= +{FD_SLACK}",
            "threads": f"<= +{THREAD_SLACK}",
            "log": f"<= {LOG_BOUND_MB:g} MB",
        }
        units = {
            "stop": "{:.2f} s",
            "estop": "{:.2f} s driven",
            "nearest": "{:.2f} m",
            "wrong_person": "{:.0f}",
            "recovery": "{:.1f} s",
            "rss": "{:+.1f} %",
            "fds": "{:+.0f}",
            "threads": "{:+.0f}",
            "log": "{:.1f} MB",
        }
        for name in INVARIANTS:
            value = self.worst[name]
            if name == "estop" and math.isnan(value):
                shown = "never driven"
            elif not math.isfinite(value):
                shown = "-"
            else:
                shown = units[name].format(value)
            count = sum(v.invariant == name for v in self.violations)
            rows.append(f"| {name} | {bounds[name]} | {shown} | {count} |")
        return "\n".join(rows)


def _num(value: float) -> float:
    return -math.inf if math.isnan(value) else value

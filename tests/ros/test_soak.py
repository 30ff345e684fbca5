"""The 2-minute soak: the closed loop with the operator station up, proportional-controller
scenarios back to back on one chain, and a seeded schedule of faults (denser than
``make soak``'s, so that eight of the ten kinds fit); every invariant of
person_following.sim.soak is asserted. A failure prints each violation with its time, the
fault in force and the seed that reproduces it (``python scripts/soak.py --minutes 2 --seed
N`` with the same schedule arguments, SHORT_SCHEDULE).

About 2.5-3 minutes of wall time: 2 of soak, the chain's start-up and teardown.

The proportional controller only: the paper's region controller (Table 1's fixed speeds, a
stop beyond 5 m) falls 4-7 m behind these walks where the node answers 3 frames a second
(VM-E: 72 of 339 frames), so a follower killed there came back to a target beyond where she
can be told by her looks, and the run measured the controller and the machine, not the
recovery (20.8 s, twice in a row). `make soak` runs both controllers, half the run each.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from person_following.sim import soak, soakrig
from person_following.testing.starved import Steal, unless_starved

pytestmark = pytest.mark.ros

MINUTES = 2.0
SHORT_SCHEDULE = {"first_s": 12.0, "gap_s": (0.5, 1.5), "fault_s": (2.0, 3.0)}
MIN_FAULTS = 7
TIMED = {"stop", "estop", "recovery"}
"""The invariants bounded in wall-clock seconds: on a starved host (the simulated Mega under
0.8x real time, or more than STOLEN of the CPU time stolen over the run) they time the host,
and a violation of theirs skips the test, saying so. Every other invariant (nobody nearer than
personal space, no wrong person, no leak) holds at any speed and fails it."""
STOLEN = 0.15
SEED = 10
"""The CI soak's schedule: one seed, so that a red run is replayed as it was (SOAK_SEED=N
tries another). Seed 10's first eight faults are roscore_restart, follower_stall, estop,
port_vanish, page_drop, navbot_kill, follower_kill and camera_stop: every kind that cuts the
command path, and the master's restart."""


def test_two_minutes_of_faults_break_no_invariant(tmp_path: Path) -> None:
    seed = int(os.environ.get("SOAK_SEED", SEED))
    lines: list[str] = []

    def say(line: str) -> None:
        lines.append(line)
        print(line, flush=True)

    run = soakrig.Soak(
        tmp_path,
        seed,
        MINUTES,
        # Single-person walks: the crowd scenarios are the 30-minute soak's (make soak).
        scenarios=("straight_away", "stop_and_go"),
        controllers=("proportional",),
        scenario_s=25.0,
        out=say,
        schedule_kw=SHORT_SCHEDULE,
    )
    steal, t0 = Steal(), time.monotonic()
    monitor = run.run()
    print(monitor.table())
    injected = [r for r in monitor.results if r.start_s < MINUTES * 60]
    assert len(injected) >= MIN_FAULTS, f"seed {seed}: only {len(injected)} faults"
    assert {r.fault.kind for r in injected} & soak.CUTS_COMMAND_PATH
    # Every invariant was watched, not just left at its start value.
    assert monitor.worst["nearest"] < float("inf"), f"seed {seed}: no scenario finished"
    assert monitor.processes, f"seed {seed}: no process sizes"
    held = [v for v in monitor.violations if v.invariant not in TIMED]
    timed = [v for v in monitor.violations if v.invariant in TIMED]

    def listed(violations: list) -> str:
        lines = "\n".join(v.line() for v in violations)
        return f"seed {seed} (SOAK_SEED={seed} reproduces it):\n{lines}"

    assert not held, listed(held)
    with unless_starved(lambda: run.sim.starved(t0) or steal.reason(STOLEN)):
        assert not timed, listed(timed)

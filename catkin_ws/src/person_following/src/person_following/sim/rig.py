"""Starting the whole closed loop as real processes (used by the tests and the report).

No rospy: a RosEnv (a roscore on a free port) and, rosrun'd into it, the simulated Mega
running the real firmware, the navbot host node on its pty, the people_and_distance node
and follow_sim. run() waits for follow_sim to finish its scenario and returns the
metrics it printed (its one JSON line on stdout).
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from person_following.testing.rosproc import RosEnv, wait_for

READY_TIMEOUT_S = 30.0
# The follower runs on the shipped calibration (bags/calibration/, her front view over a
# fixed photo), ranging her by her silhouette (~silhouette_width auto). By the box it
# needed 0.60 m here, not 0.549 m: the detector's box of her back view over the panned
# background is 0.55-0.64 m wide at 1.5-3 m (its padding depends on what is behind her);
# her outline does not, so the calibration's own width holds (straight_away RMSE 0.06 m).
STARTUP_MARGIN_S = 150.0  # model loading, handshake and the end-of-run plot, busy machine


class RigError(RuntimeError):
    """A process of the loop failed; the message carries the end of its log."""


def start_mega(env: RosEnv, name: str = "mega_sim") -> Path:
    """``rosrun navbot mega_sim --link PATH``; returns PATH once the harness prints READY."""
    link = env.tmp / f"tty_{name}"
    # No status lines: nobody reads them here, and they cost the 2-core machine time.
    env.rosrun(name, "navbot", "mega_sim", "--link", str(link), "--status-hz", "0")
    try:
        wait_for(lambda: "READY" in env.log(name) and link.exists(), READY_TIMEOUT_S)
    except AssertionError:
        raise RigError(f"mega_sim not ready:\n{env.log(name)[-2000:]}") from None
    return link


def metrics_line(log: str) -> dict | None:
    """The metrics follow_sim printed (the last line that is a JSON object with "scenario")."""
    for line in reversed(log.splitlines()):
        line = line.strip()
        if line.startswith("{") and '"scenario"' in line:
            try:
                return json.loads(line)
            except ValueError:
                continue
    return None


def run(
    env: RosEnv,
    scenario: str,
    controller: str = "proportional",
    duration_s: float = 0.0,
    output_dir: Path | None = None,
    follower_args: Sequence[str] = (),
    sim_args: Sequence[str] = (),
    tag: str = "",
) -> dict:
    """One scenario through the real chain; returns follow_sim's metrics dict.

    Everything it starts stays registered with ``env`` (env.stop_all() stops it).
    """
    link = start_mega(env)
    env.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    env.rosrun(
        "people_and_distance",
        "person_following",
        "people_and_distance",
        f"_controller:={controller}",
        *follower_args,
    )
    args = [f"_scenario:={scenario}", f"_duration_s:={duration_s}"]
    if output_dir is not None:
        args.append(f"_output_dir:={output_dir}")
    if tag:
        args.append(f"_tag:={tag}")
    sim = env.rosrun("follow_sim", "person_following", "follow_sim", *args, *sim_args)
    budget_s = (duration_s or 60.0) + STARTUP_MARGIN_S
    try:
        code = sim.wait(budget_s)
    except subprocess.TimeoutExpired:
        raise RigError(f"follow_sim still running after {budget_s:.0f} s") from None
    log = env.log("follow_sim")
    out = metrics_line(log)
    if code != 0 or out is None:
        tail = "\n".join(
            f"--- {n}:\n{env.log(n)[-1500:]}" for n in ("navbot", "people_and_distance")
        )
        raise RigError(f"follow_sim exited {code}:\n{log[-3000:]}\n{tail}")
    time.sleep(0.2)
    return out

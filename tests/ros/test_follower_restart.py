"""A follower killed mid-follow comes back to the same person; a clean stop forgets her.

The real node rosrun'd twice on the session's master, fed by ``rosbag play -l walk.bag``:
the first locks on the walker and is SIGKILLed (a crash, as systemd would then restart
it); the second starts "lost" with her looks and re-acquires her, never idle (where it
would lock on whoever stood in the middle). Its Ctrl-C removes the file.
"""

from __future__ import annotations

import os
import re
import signal
from pathlib import Path

import pytest
from conftest import ROOT, wait_for

pytestmark = pytest.mark.ros

BAG = ROOT / "bags" / "walk.bag"


def states(log: str) -> list[str]:
    return re.findall(r"people_and_distance: target -?\d+ (\w+)", log)


def test_a_killed_follower_goes_on_with_her_and_a_clean_stop_forgets(ros, tmp_path: Path) -> None:
    memo = tmp_path / "target.npz"
    args = (f"_target_memory_file:={memo}",)
    ros.spawn("play", ["rosbag", "play", "-q", "-l", str(BAG)])
    first = ros.rosrun("follower_1", "person_following", "people_and_distance", *args)
    wait_for(lambda: "locked" in states(ros.log("follower_1")), 90.0)
    wait_for(memo.is_file, 5.0)  # written within a second of the lock
    os.killpg(first.pid, signal.SIGKILL)
    first.wait(5)
    assert memo.is_file(), "a crash must leave her looks for the next run"

    second = ros.rosrun("follower_2", "person_following", "people_and_distance", *args)
    wait_for(lambda: "locked" in states(ros.log("follower_2")), 60.0)
    log = ros.log("follower_2")
    assert "re-acquiring her by her looks" in log, log[-3000:]
    seen = states(log)
    assert seen[0] == "lost" and "idle" not in seen, seen
    assert "Traceback" not in log

    ros.stop(second)  # SIGINT: a clean end
    assert not memo.exists(), "a clean shutdown must forget her"

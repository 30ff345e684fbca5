"""robot_common.masterwatch: the master watch's states, without a master (a scripted probe), and
the real XML-RPC probe against a port where nothing listens."""

from __future__ import annotations

import os
import threading

from person_following.testing.rosproc import free_port
from robot_common import masterwatch
from robot_common.masterwatch import BACK, LOST, NEW, MasterWatch


class Probe:
    def __init__(self, answers: list[str | None]) -> None:
        self.answers = answers

    def __call__(self) -> str | None:
        return self.answers.pop(0) if len(self.answers) > 1 else self.answers[0]


def test_loss_back_and_a_new_master_are_told_apart() -> None:
    watch = MasterWatch(Probe(["1/a", "1/a", None, None, "1/a", None, "2/b"]))
    assert watch.identity == "1/a"
    events = [watch.poll() for _ in range(6)]
    # still there, gone (once), the same one back, gone, a restarted one
    assert events == [None, LOST, None, BACK, LOST, NEW]


def test_a_restart_between_two_polls_is_still_a_new_master() -> None:
    watch = MasterWatch(Probe(["1/a", "9/z"]))
    assert watch.poll() == NEW


def test_the_thread_reports_events_and_stops_after_a_new_master() -> None:
    events: list[str] = []
    done = threading.Event()

    def on_event(event: str) -> None:
        events.append(event)
        if event == NEW:
            done.set()

    watch = MasterWatch(Probe(["1/a", None, "2/b", "3/c"]), period_s=0.01)
    watch.start(on_event)
    assert done.wait(5.0)
    watch.stop()
    assert events == [LOST, NEW]  # and never a second NEW for 3/c


def test_no_master_answers_none_quickly() -> None:
    uri = f"http://127.0.0.1:{free_port()}"
    assert masterwatch.master_identity(uri, "/test", timeout_s=0.5) is None


def test_carried_state_reaches_the_next_process_once(monkeypatch):
    from robot_common import masterwatch

    monkeypatch.delenv(masterwatch.CARRY_PREFIX + "ESTOP", raising=False)
    assert masterwatch.carried("estop") == ""
    masterwatch.carry("estop", "1")
    # what execv hands to the process that replaces this one
    assert os.environ[masterwatch.CARRY_PREFIX + "ESTOP"] == "1"
    assert masterwatch.carried("estop") == "1"
    assert masterwatch.carried("estop") == ""  # read once: a later restart starts clean
    masterwatch.carry("estop", "1")
    masterwatch.carry("estop", "")  # released before the restart: nothing carried
    assert masterwatch.carried("estop") == ""

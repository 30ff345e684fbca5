"""``rosrun navbot selftest`` against the real firmware in the simulated Mega, one wiring fault
per case (``rosrun navbot mega_sim --invert-motor left`` ...): the verdict names the fault and
its fix, and the clean board gets "all good".

The self-test needs no roscore; the ``ros`` fixture is used for its environment and process
bookkeeping (MegaSim). When the self-test asks what the builder saw, this test plays the
builder: it looks at the simulator's true wheel speeds (the JSON status lines), as a person
looks at the wheels.
"""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from conftest import RosEnv
from navbot.bringup import analysis
from rostools import MegaSim

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
CONFIG = analysis.read_config_h(ROOT / "arduino" / "navbot" / "config.h")
TICKS = f"{CONFIG.ticks_per_m:g}"
# The simulated motors' full-duty speeds (left, right), from the harness itself.
SIM_FULL_DUTY_MPS = [
    float(v)
    for v in re.search(
        r"motor_full_duty_mps\[WHEEL_COUNT\] = \{([\d.]+), ([\d.]+)\}",
        (ROOT / "arduino" / "sim" / "mega_sim.c").read_text(),
    ).groups()
]
WATCHED_MIN_MPS = 0.02
"""True wheel speed a person would see as turning."""
SELFTEST_TIMEOUT_S = 90.0


class Selftest:
    """A rosrun'd selftest whose stdout lines are read and whose questions are answered."""

    def __init__(self, ros: RosEnv, sim: MegaSim, *params: str) -> None:
        self.sim = sim
        self.lines: list[str] = []
        self.watch_t = 0.0
        self.proc = subprocess.Popen(
            ["rosrun", "navbot", "selftest", f"_port:={sim.link}", *params],
            env=ros.env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        ros.procs.append(("selftest", self.proc))
        self._queue: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def seen(self) -> str:
        """What a person watching the wheels saw since the WATCH line: the answer code."""
        recent = self.sim.since(self.watch_t)
        best, code = WATCHED_MIN_MPS, "n"
        for status in recent:
            for side in ("left", "right"):
                speed = status[side]["speed_mps"]
                if abs(speed) > best:
                    best, code = abs(speed), side[0] + ("f" if speed > 0 else "b")
        return code

    def run(self, answer=None) -> tuple[int, list[str]]:  # noqa: ANN001 - callable or None
        """Read to the end, answering each QUESTION with ``answer(line)`` (default: seen())."""
        deadline = time.monotonic() + SELFTEST_TIMEOUT_S
        while time.monotonic() < deadline:
            try:
                line = self._queue.get(timeout=1.0)
            except queue.Empty:
                continue
            if line is None:
                break
            self.lines.append(line)
            if line.startswith("WATCH"):
                self.watch_t = time.monotonic()
            if line.startswith("QUESTION"):
                reply = answer(line) if answer else self.seen()
                assert self.proc.stdin is not None
                self.proc.stdin.write(reply + "\n")
                self.proc.stdin.flush()
        else:
            raise AssertionError(f"selftest did not finish: {self.lines[-5:]}")
        rc = self.proc.wait(10)
        assert self.proc.stderr is not None
        self.stderr = self.proc.stderr.read()
        # The stderr lines ride along with stdout's in every assertion message.
        return rc, self.lines + [f"stderr: {line}" for line in self.stderr.splitlines()]

    def verdicts(self) -> list[str]:
        return [line for line in self.lines if line.startswith("VERDICT")]


def start(ros: RosEnv, tmp_path: Path, *faults: str) -> MegaSim:
    return MegaSim(ros, "mega_sim", tmp_path / "ttyMEGA", *faults)


def test_clean_board_is_all_good_and_plots_the_step(ros: RosEnv, tmp_path: Path) -> None:
    sim = start(ros, tmp_path)
    plot = tmp_path / "step.png"
    test = Selftest(ros, sim, "_quick:=true", f"_plot:={plot}")
    rc, lines = test.run(answer=lambda line: pytest.fail(f"clean board asked: {line}"))
    assert test.verdicts() == ["VERDICT all good"], lines
    assert rc == 0
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = "\n".join(lines)
    # Both wheels were driven alone, both ways, and tracked the command.
    for name in ("left", "right"):
        for sign in "+-":
            runs = re.findall(
                rf"run {name}\s+{re.escape(sign)}0\.20 m/s: .*steady ([+-]\d\.\d+)", text
            )
            assert runs and abs(abs(float(runs[0])) - 0.2) < 0.04, text
    tops = [float(m) for m in re.findall(r"top speed (\d\.\d+) m/s", text)]
    assert len(tops) == 2, text
    assert all(abs(top - sim) < 0.1 for top, sim in zip(tops, SIM_FULL_DUTY_MPS, strict=True))
    assert len(re.findall(r"rise time \(10-90 %\) 0\.\d\d s", text)) == 2, text


@pytest.mark.parametrize(
    ("faults", "expected"),
    [
        (("--invert-motor", "left"), r"left motor turns backward: swap the left motor's two leads"),
        (
            ("--swap-encoder-ab", "right"),
            r"right encoder counts backward: swap the right encoder.s A and B wires \(D20 and D21",
        ),
        (("--swap-encoders",), r"left and right encoders are swapped: swap the encoder cables"),
        (("--swap-motors",), r"left and right motors are swapped: swap the two motors' leads"),
        (("--drop-encoder", "left"), r"the left encoder gives no counts: check its A -> D18"),
        (("--drop-encoder", "right"), r"the right encoder gives no counts: check its A -> D20"),
    ],
    ids=[
        "invert-motor",
        "swap-encoder-ab",
        "swap-encoders",
        "swap-motors",
        "drop-encoder",
        "drop-encoder-full",
    ],
)
def test_each_wiring_fault_gets_one_verdict_naming_its_fix(
    ros: RosEnv, tmp_path: Path, faults: tuple[str, ...], expected: str, request
) -> None:  # noqa: ANN001 - pytest's request
    sim = start(ros, tmp_path, *faults)
    # The right wheel's unplugged encoder with the full speed list (up to the 0.3 m/s cap),
    # on the motor faster than its feed-forward: the worst case for the duty guard.
    full = request.node.callspec.id.endswith("full")
    test = Selftest(ros, sim, "_plot:=", *(() if full else ("_quick:=true",)))
    rc, lines = test.run()
    verdicts = test.verdicts()
    assert len(verdicts) == 1 and re.search(expected, verdicts[0]), lines
    assert rc == 1
    # Slow and bounded even when the wheel runs away or its encoder is unplugged: the mega_sim's
    # true wheel speeds never passed the self-test's cap by more than its margin.
    cap_mps = analysis.MAX_SPEED_MPS * (1 + analysis.CAP_MARGIN)
    peak = max(max(abs(s["left"]["speed_mps"]), abs(s["right"]["speed_mps"])) for s in sim.since(0))
    assert peak <= cap_mps, peak
    # And the motors are stopped at the end.
    time.sleep(0.6)
    last = sim.latest()
    assert last and last["left"]["pwm"] == 0 and last["right"]["pwm"] == 0


def test_without_an_answer_the_verdict_names_both_possible_fixes(
    ros: RosEnv, tmp_path: Path
) -> None:
    sim = start(ros, tmp_path, "--invert-motor", "right")
    test = Selftest(ros, sim, "_quick:=true", "_plot:=", "_ask:=false")
    rc, lines = test.run(answer=lambda line: pytest.fail(f"asked with _ask:=false: {line}"))
    (verdict,) = test.verdicts()
    assert "right: the encoder counts backward" in verdict, lines
    assert "swap the right motor's two leads" in verdict and "A and B wires" in verdict
    assert rc == 1


def test_ticks_scale_is_found_off_the_ground_and_measured_on_the_floor(
    ros: RosEnv, tmp_path: Path
) -> None:
    sim = start(ros, tmp_path, "--ticks-scale", "2")
    test = Selftest(ros, sim, "_quick:=true", "_plot:=")
    rc, lines = test.run()
    (verdict,) = test.verdicts()
    match = re.search(rf"change TICKS_PER_M from {TICKS} to about (\d+)", verdict)
    assert match, lines
    # Off the ground it is an estimate from the duty (the motors are 7 % off nominal).
    assert abs(int(match.group(1)) / (2 * CONFIG.ticks_per_m) - 1) < 0.15, verdict
    assert rc == 1

    def travel_m() -> float:
        status = sim.latest()
        assert status is not None
        return (status["left"]["travel_m"] + status["right"]["travel_m"]) / 2

    marks: list[float] = []

    def tape(line: str) -> str:
        # The builder marks the start, then measures from the mark to where it stopped.
        if "Enter" in line:
            marks.append(travel_m())
            return ""
        return f"{travel_m() - marks[0]:.4f}"

    floor = Selftest(ros, sim, "_floor_distance_m:=0.3")
    rc, lines = floor.run(answer=tape)
    (verdict,) = floor.verdicts()
    match = re.search(rf"change TICKS_PER_M from {TICKS} to (\d+)", verdict)
    assert match, lines
    assert abs(int(match.group(1)) / (2 * CONFIG.ticks_per_m) - 1) < 0.02, verdict
    assert rc == 1


def run_to_end(ros: RosEnv, port: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["rosrun", "navbot", "selftest", f"_port:={port}"],
        env=ros.env,
        capture_output=True,
        text=True,
        timeout=30,
    )


def test_port_absent_or_busy_is_one_clear_line(ros: RosEnv, tmp_path: Path) -> None:
    absent = run_to_end(ros, tmp_path / "nothing")
    assert absent.returncode == 2
    assert absent.stderr.strip().splitlines() == [
        f"selftest: ~port {tmp_path / 'nothing'} does not exist: is the board plugged in "
        "(ls /dev/ttyACM*)?"
    ]
    sim = start(ros, tmp_path)
    holder = os.open(sim.link, os.O_RDWR | os.O_NOCTTY)
    try:
        busy = run_to_end(ros, sim.link)
    finally:
        os.close(holder)
    assert busy.returncode == 2
    assert re.fullmatch(
        r"selftest: ~port .* is in use by \S+ \(pid \d+\): stop it first.*\n", busy.stderr
    )


def test_ctrl_c_stops_the_motors(ros: RosEnv, tmp_path: Path) -> None:
    sim = start(ros, tmp_path)
    test = Selftest(ros, sim, "_speeds_mps:=[0.3]", "_run_s:=3.0", "_plot:=")
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        last = sim.latest()
        if last and last["left"]["pwm"] > 0:
            break
        time.sleep(0.05)
    else:
        raise AssertionError("the self-test never drove the left wheel")
    os.killpg(test.proc.pid, signal.SIGINT)
    rc = test.proc.wait(10)
    assert rc == 130
    stderr = test.proc.stderr.read() if test.proc.stderr else ""
    assert "interrupted (SIGINT): motors stopped" in stderr
    # The zero Twist went out at once, not just the firmware's watchdog.
    t_stop = time.monotonic()
    time.sleep(0.3)
    after = [s for s in sim.since(t_stop)]
    assert after and all(s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0 for s in after)

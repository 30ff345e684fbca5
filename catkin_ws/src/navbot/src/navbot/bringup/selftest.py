"""``rosrun navbot selftest _port:=/dev/ttyACM0``: the bring-up test of the motors and encoders.

With the wheels off the ground it drives each wheel alone, forward and back, at a few slow
speeds, and reports per wheel whether its encoder counts, its sign against the command,
whether left and right are crossed, its top speed, an estimate of the ticks per metre and the
PID step response (plot PNG). It ends with one ``VERDICT`` line per fault, each naming the
fix, or ``VERDICT all good``. With ``_floor_distance_m:=1.0`` the robot drives straight on
the floor instead and measures the ticks per metre against a tape measure.

No roscore and no navbot node: it opens the port itself and speaks rosserial through the
ROS-free :class:`navbot.host.RosserialHost`; message classes are genpy's (no master needed).
Everything it sends is slow (<= 0.3 m/s per wheel) and short; the firmware's runaway of a
miswired wheel is cut by a duty guard; on any error, on Ctrl-C and on SIGTERM it sends a zero
Twist and the tx-stop frame. Exit status: 0 all good, 1 faults found, 2 error, 130 interrupted.

The analysis is :mod:`navbot.bringup.analysis` (pure, unit-tested); this module is the I/O.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, TextIO

import genpy
import serial
import yaml
from geometry_msgs.msg import Twist
from robot_common import checks
from roslib.message import get_message_class

from navbot.bringup import analysis
from navbot.bringup.analysis import BringupError, FirmwareConfig, Sample, Seen, Segment
from navbot.host import Endpoint, RosserialHost
from navbot.mega_sim import repo_root
from navbot.protocol import RosserialError

SPEED_TOPIC = "speed"
DIAG_TOPIC = "wheel_diag"
"""Firmware publication std_msgs/Int32MultiArray [left ticks, right ticks, left duty, right
duty] (config.h TOPIC_ID_WHEEL_DIAG)."""
CMD_VEL_TOPIC = "cmd_vel"

QUICK_SPEEDS_MPS = (0.2,)
QUICK_RUN_S = 1.0
FLOOR_SPEED_MPS = 0.1
RUN_WALL_FACTOR = 3.0
CMD_PERIOD_S = 0.05
"""Command rate while driving (20 Hz): well inside the firmware's 300 ms watchdog."""
SERIAL_READ_TIMEOUT_S = 0.02
SERIAL_WRITE_TIMEOUT_S = 1.0
SETTLE_MAX_S = 2.0
SETTLE_MIN_S = 0.3
SETTLE_SPEED_MPS = 0.01
PRE_STEP_S = 0.06
"""Samples up to this long before a run's first command are its rest baseline."""
WATCH_RUN_S = 0.6
WATCH_PULSES = 3
MAX_SAMPLES = 4000

CONFIG_FILE = Path(__file__).resolve().parents[3] / "config" / "selftest.yaml"
DEFAULT_CONFIG_H = repo_root() / "arduino" / "navbot" / "config.h"

EXIT_OK, EXIT_FAULTS, EXIT_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 130


class SelftestError(Exception):
    """A bad parameter, an unusable port or a silent device; the message says which."""


class Interrupted(Exception):
    """SIGINT or SIGTERM: stop the motors and leave."""


# --- parameters ---


@dataclass(frozen=True)
class Params:
    """The self-test's private parameters; defaults and documentation in config/selftest.yaml."""

    port: str
    baud: int
    speeds_mps: tuple[float, ...]
    run_s: float
    quick: bool
    floor_distance_m: float
    plot: str
    ask: bool
    config_h: str
    connect_timeout_s: float


def parse_private_args(argv: Sequence[str]) -> dict[str, Any]:
    """``_name:=value`` arguments (values read as YAML, as rosrun does) -> {name: value}.

    ``__name:=``-style remappings are ignored; anything else is a SelftestError.
    """
    out: dict[str, Any] = {}
    for arg in argv:
        if arg.startswith("__"):
            continue
        if not (arg.startswith("_") and ":=" in arg):
            raise SelftestError(f"unexpected argument {arg!r}; parameters are _name:=value")
        name, _, text = arg[1:].partition(":=")
        try:
            out[name] = yaml.safe_load(text) if text else ""
        except yaml.YAMLError as exc:
            raise SelftestError(f"~{name}: cannot read {text!r}: {exc}") from exc
    return out


def _number(name: str, value: Any, low: float, high: float) -> float:
    return checks.number(f"~{name}", value, low, high, SelftestError)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise SelftestError(f"~{name} must be true or false, got {value!r}")
    return value


def validate(raw: dict[str, Any]) -> Params:
    """Check every parameter; raises SelftestError naming the first bad one."""
    known = {f.name for f in fields(Params)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise SelftestError(f"unknown parameter ~{unknown[0]} (known: {', '.join(sorted(known))})")
    baud = raw["baud"]
    if isinstance(baud, bool) or not isinstance(baud, int) or baud <= 0:
        raise SelftestError(f"~baud must be a positive integer (bits/s), got {baud!r}")
    speeds = raw["speeds_mps"]
    if not isinstance(speeds, list) or not speeds:
        raise SelftestError(f"~speeds_mps must be a non-empty list of m/s, got {speeds!r}")
    quick = _flag("quick", raw["quick"])
    for key in ("port",):
        if not isinstance(raw[key], str) or not raw[key].strip():
            raise SelftestError(f"~{key} must be a non-empty string, got {raw[key]!r}")
    for key in ("plot", "config_h"):
        if not isinstance(raw[key], str):
            raise SelftestError(f"~{key} must be a string (a path), got {raw[key]!r}")
    return Params(
        port=raw["port"],
        baud=baud,
        speeds_mps=QUICK_SPEEDS_MPS
        if quick
        else tuple(_number("speeds_mps", s, 0.01, analysis.MAX_SPEED_MPS) for s in speeds),
        run_s=QUICK_RUN_S if quick else _number("run_s", raw["run_s"], 0.5, 3.0),
        quick=quick,
        floor_distance_m=_number("floor_distance_m", raw["floor_distance_m"], 0.0, 3.0),
        plot=raw["plot"],
        ask=_flag("ask", raw["ask"]),
        config_h=raw["config_h"],
        connect_timeout_s=_number("connect_timeout_s", raw["connect_timeout_s"], 0.5, 60.0),
    )


def read_params(argv: Sequence[str]) -> Params:
    """Defaults from config/selftest.yaml overridden by ``_name:=value`` arguments."""
    with open(CONFIG_FILE, encoding="utf-8") as stream:
        raw = yaml.safe_load(stream)
    raw.update(parse_private_args(argv))
    return validate(raw)


# --- the port ---


def port_holders(port: str) -> list[tuple[int, str]]:
    """(pid, command) of other processes that have ``port`` open.

    A pty's own device end (a process that also holds /dev/ptmx, such as mega_sim, which
    keeps its slave open) is not a competing host and is left out.
    """
    target = os.path.realpath(port)
    holders = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            links = {os.readlink(f.path) for f in os.scandir(f"/proc/{entry.name}/fd")}
            if target in links and "/dev/ptmx" not in links:
                with open(f"/proc/{entry.name}/comm", encoding="utf-8") as comm:
                    holders.append((int(entry.name), comm.read().strip()))
        except OSError:
            continue  # gone, or not ours to read
    return holders


def open_port(port: str, baud: int) -> serial.Serial:
    """The port, opened exclusively; SelftestError with the reason when it cannot be."""
    if not os.path.exists(port):
        raise SelftestError(
            f"~port {port} does not exist: is the board plugged in (ls /dev/ttyACM*)?"
        )
    holders = port_holders(port)
    if holders:
        who = ", ".join(f"{name} (pid {pid})" for pid, name in holders)
        raise SelftestError(f"~port {port} is in use by {who}: stop it first (navbot?)")
    try:
        return serial.Serial(
            port,
            baud,
            timeout=SERIAL_READ_TIMEOUT_S,
            write_timeout=SERIAL_WRITE_TIMEOUT_S,
            exclusive=True,
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        raise SelftestError(f"~port {port} cannot be opened: {exc}") from exc


# --- the session ---


class Session:
    """One rosserial session with the board: drive, record, stop."""

    def __init__(self, stream: Any, config: FirmwareConfig, out: TextIO) -> None:
        self.config = config
        self.out = out
        self.stream = stream
        self.samples: deque[tuple[float, Sample]] = deque(maxlen=MAX_SAMPLES)
        self._last_speed: tuple[float, float, float] | None = None
        self.host = RosserialHost(
            stream=stream,
            lookup=get_message_class,
            on_publication=self._on_publication,
            on_fault=lambda text: print(f"selftest: link: {text}", file=self.out, flush=True),
            decode_errors=(genpy.DeserializationError, ValueError, IndexError),
        )

    def _on_publication(self, endpoint: Endpoint, msg: Any) -> None:
        if endpoint.name == SPEED_TOPIC:
            self._last_speed = (msg.header.stamp.to_sec(), msg.vector.x, msg.vector.y)
        elif endpoint.name == DIAG_TOPIC and self._last_speed is not None and len(msg.data) == 4:
            # The firmware sends wheel_diag right after speed, from the same control state.
            stamp, left, right = self._last_speed
            data = tuple(msg.data)
            self.samples.append(
                (
                    time.monotonic(),
                    Sample(stamp, (left, right), (data[0], data[1]), (data[2], data[3])),
                )
            )

    def connect(self, timeout_s: float, port: str) -> None:
        """Handshake until speed, wheel_diag and cmd_vel are known and samples flow."""
        self.host.start()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.host.spin_once()
            names = {e.name for e in self.host.publishers.values() if e.msg_class is not None}
            if self.host.subscriber(CMD_VEL_TOPIC) and SPEED_TOPIC in names and self.samples:
                if DIAG_TOPIC not in names:
                    break
                return
        names = sorted(e.name for e in self.host.publishers.values())
        if SPEED_TOPIC in names and DIAG_TOPIC not in names:
            raise SelftestError(
                f"the firmware on {port} does not publish {DIAG_TOPIC}: flash the current "
                "firmware (make -C arduino upload PORT=...)"
            )
        raise SelftestError(
            f"no navbot firmware answered on {port} within {timeout_s:g} s (publishers seen: "
            f"{names or 'none'}): wrong port or baud, or the firmware is not flashed"
        )

    def command(self, linear_mps: float, angular_rps: float) -> None:
        msg = Twist()
        msg.linear.x = linear_mps
        msg.angular.z = angular_rps
        if not self.host.publish(CMD_VEL_TOPIC, msg):
            raise SelftestError("the device refused cmd_vel (it lost its topics?)")

    def stop(self) -> None:
        """Zero Twist; the firmware also stops on its own 300 ms after the last command."""
        self.command(0.0, 0.0)

    def _arrived_since(self, t0_mono: float) -> list[Sample]:
        """Samples that arrived after ``t0_mono``, with the one before as the rest baseline,
        timed from ``t0_mono``: the first by its arrival, the rest by the device's stamps
        (so host load does not distort the step response, and a device clock that lags the
        host's, as a loaded simulator's does, does not matter)."""
        arrived = list(self.samples)
        after = [i for i, (t, _) in enumerate(arrived) if t >= t0_mono]
        if not after:
            return []
        start = max(0, after[0] - 1)
        anchor_t, anchor = arrived[after[0]]
        offset_s = anchor_t - t0_mono - anchor.t_s
        return [Sample(s.t_s + offset_s, s.speed_mps, s.ticks, s.duty) for _, s in arrived[start:]]

    def settle(self) -> None:
        """Hold zero until both wheels read still (bounded)."""
        start = time.monotonic()
        next_cmd = 0.0
        while time.monotonic() - start < SETTLE_MAX_S:
            now = time.monotonic()
            if now >= next_cmd:
                self.stop()
                next_cmd = now + CMD_PERIOD_S
            self.host.spin_once()
            if now - start >= SETTLE_MIN_S and self.samples:
                last = self.samples[-1][1]
                if all(abs(v) < SETTLE_SPEED_MPS for v in last.speed_mps):
                    return

    def drive(
        self,
        linear_mps: float,
        angular_rps: float,
        run_s: float,
        until: Callable[[list[Sample]], bool] | None = None,
    ) -> tuple[list[Sample], bool]:
        """Command one Twist for ``run_s`` of the device's time (or until ``until(samples so
        far)``), then stop.

        Device time, because a board's clock is what its dynamics run on: a loaded simulator
        runs slower than the wall clock, and a run timed by the wall would be cut short.
        The wall clock still bounds it (RUN_WALL_FACTOR x run_s + 1 s).

        Returns (the run's samples, baseline first, t_s from the first command; True if
        ``until`` ended it).
        """
        t0 = time.monotonic()
        next_cmd = 0.0
        stopped = done = False
        count = len(self.samples)
        try:
            while not (stopped or done) and time.monotonic() - t0 < RUN_WALL_FACTOR * run_s + 1:
                now = time.monotonic()
                if now >= next_cmd:
                    self.command(linear_mps, angular_rps)
                    next_cmd = now + CMD_PERIOD_S
                self.host.spin_once()
                if len(self.samples) != count:
                    count = len(self.samples)
                    got = self._arrived_since(t0)
                    done = bool(got) and got[-1].t_s >= run_s
                    stopped = until is not None and until(got)
        finally:
            self.stop()
        return self._arrived_since(t0), stopped

    def run_wheel(
        self, wheel: int, target_mps: float, run_s: float, watching: bool = False
    ) -> Segment:
        """One commanded wheel at ``target_mps`` from rest, stopped at the first sign of a
        fault (``watching``: only when the duty runs away, so the builder sees the wheel
        turn); then settle."""
        linear, angular = analysis.one_wheel_twist(wheel, target_mps, self.config.wheel_offset_m)
        guard = analysis.guard_duty_for(target_mps, self.config)

        def until(got: list[Sample]) -> bool:
            if max(abs(v) for v in got[-1].speed_mps) > 2 * analysis.MAX_SPEED_MPS:
                return True
            if watching:
                return analysis.runaway(got[-1], wheel, target_mps, guard)
            return analysis.should_abort(got, wheel, target_mps, guard)

        samples, aborted = self.drive(linear, angular, run_s, until=until)
        self.settle()
        return Segment(wheel, target_mps, tuple(samples), aborted)

    def close(self) -> None:
        """Stop the motors and leave the device (best effort: the port may be gone)."""
        try:
            self.stop()
            self.host.close()
        except (RosserialError, SelftestError):
            pass


# --- the builder ---


def ask(question: str, out: TextIO, stdin: TextIO) -> str | None:
    """Print ``QUESTION ...`` and read one line; None on end of input."""
    print(f"QUESTION {question}", file=out, flush=True)
    line = stdin.readline()
    return line if line else None


def watch_and_ask(
    session: Session, wheel: int, speed_mps: float, run_s: float, stdin: TextIO
) -> Seen | None:
    """Drive ``wheel`` forward once more while the builder watches; ask what turned."""
    name = analysis.WHEEL_NAMES[wheel]
    out = session.out
    print(
        f"WATCH the wheels: the firmware now nudges its {name.upper()} output forward "
        f"{WATCH_PULSES} times ({speed_mps:.2f} m/s, at most {run_s:g} s each)",
        file=out,
        flush=True,
    )
    # Short pulses from rest: each ends when the duty guard trips, so a miswired wheel
    # never speeds up, yet turns often enough to be seen.
    for _ in range(WATCH_PULSES):
        session.run_wheel(wheel, speed_mps, run_s, watching=True)
    for _ in range(3):
        answer = ask(
            "which wheel turned, and which way? [lf = left forward, lb = left backward, "
            "rf, rb, n = none]",
            out,
            stdin,
        )
        if answer is None:
            return None
        seen = analysis.parse_seen(answer)
        if seen is not None:
            return seen
        print(f"selftest: did not understand {answer.strip()!r}", file=out, flush=True)
    return None


# --- reporting ---


def describe_segment(segment: Segment, response: analysis.Response) -> str:
    name = analysis.WHEEL_NAMES[segment.wheel]
    what = {
        analysis.Channel.OWN: "its own encoder",
        analysis.Channel.OTHER: "the OTHER wheel's encoder",
        analysis.Channel.NONE: "no encoder",
    }[response.channel]
    note = " (stopped early: the wheel did not follow the command)" if segment.aborted else ""
    return (
        f"run {name:5s} {segment.target_mps:+.2f} m/s: ticks left {response.ticks[0]:+d} "
        f"right {response.ticks[1]:+d} -> {what} counted"
        f"{', BACKWARD' if response.reversed else ''}; steady {response.steady_speed_mps:+.3f} "
        f"m/s at duty {response.steady_duty:+.0f}{note}"
    )


def describe_wheel(report: analysis.WheelReport, config: FirmwareConfig) -> list[str]:
    name = analysis.WHEEL_NAMES[report.wheel].upper()
    lines = [
        f"{name}: encoder counts: {'yes' if report.counts else 'NO'}; sign: "
        f"{'REVERSED' if report.reversed else 'as commanded'}; left/right: "
        f"{'CROSSED' if report.crossed else 'correct'}"
    ]
    if report.top_speed_mps is not None and report.ticks_per_m_estimate is not None:
        ratio = report.top_speed_mps / config.nominal_top_speed_mps
        agrees = abs(ratio - 1.0) <= analysis.TICKS_RATIO_TOLERANCE
        lines.append(
            f"{name}: top speed {report.top_speed_mps:.2f} m/s (extrapolated to full duty, "
            f"{ratio:.2f}x PID_KF's nominal); ticks per metre "
            + (
                f"consistent with TICKS_PER_M {config.ticks_per_m:g}"
                if agrees
                else f"about {report.ticks_per_m_estimate:.0f}, NOT TICKS_PER_M "
                f"{config.ticks_per_m:g}"
            )
            + " (measure it exactly on the floor: _floor_distance_m:=1.0)"
        )
    if report.step is not None and report.step_target_mps is not None:
        s = report.step
        lines.append(
            f"{name}: step 0 -> {report.step_target_mps:+.2f} m/s: rise time (10-90 %) "
            f"{s.rise_time_s:.2f} s, overshoot {s.overshoot_pct:.0f} %, steady error "
            f"{s.steady_error_pct:+.1f} %"
        )
    return lines


def plot_steps(
    segments: Sequence[Segment], reports: Sequence[analysis.WheelReport], path: str
) -> bool:
    """Draw each sound wheel's step response into ``path`` (PNG); False if none to draw."""
    drawable = [r for r in reports if r.step is not None and r.step_target_mps is not None]
    if not drawable:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(drawable), figsize=(4.2 * len(drawable), 3.2), squeeze=False)
    for ax, report in zip(axes[0], drawable, strict=True):
        segment = next(
            s
            for s in segments
            if s.wheel == report.wheel and s.target_mps == report.step_target_mps
        )
        times = [x.t_s for x in segment.samples]
        speeds = [x.speed_mps[report.wheel] for x in segment.samples]
        ax.plot(times, speeds, "o-", ms=3, label="measured (firmware, 20 Hz)")
        ax.step(
            [min(times), 0.0, max(times)],
            [0.0, report.step_target_mps, report.step_target_mps],
            where="post",
            color="k",
            lw=1,
            label="target",
        )
        s = report.step
        assert s is not None
        ax.set_title(
            f"{analysis.WHEEL_NAMES[report.wheel]}: rise {s.rise_time_s:.2f} s, "
            f"overshoot {s.overshoot_pct:.0f} %, error {s.steady_error_pct:+.1f} %",
            fontsize=9,
        )
        ax.set_xlabel("time since command (s)")
        ax.set_ylabel("wheel speed (m/s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return True


# --- the two procedures ---


def wiring_test(session: Session, params: Params, stdin: TextIO) -> int:
    """Wheels off the ground: every wheel alone, forward and back; verdicts; exit status."""
    out, config = session.out, session.config
    segments: list[Segment] = []
    seen: dict[int, Seen | None] = {}
    for wheel in (0, 1):
        name = analysis.WHEEL_NAMES[wheel]
        speeds = analysis.run_speeds(params.speeds_mps)
        print(
            f"selftest: {name} wheel alone, forward and back at "
            f"{', '.join(f'{s:.2f}' for s in speeds)} m/s, {params.run_s:g} s each",
            file=out,
            flush=True,
        )
        faulty = False
        for speed in speeds:
            for direction in (1.0, -1.0):
                segment = session.run_wheel(wheel, direction * speed, params.run_s)
                response = analysis.analyse_segment(segment)
                segments.append(segment)
                print(describe_segment(segment, response), file=out, flush=True)
                faulty = response.channel is not analysis.Channel.OWN or response.reversed
                if faulty:
                    break  # do not keep driving a miswired wheel
            if faulty:
                break
        if faulty and params.ask:
            seen[wheel] = watch_and_ask(
                session, wheel, analysis.run_speeds(params.speeds_mps)[0], WATCH_RUN_S, stdin
            )
    reports, faults = analysis.diagnose(segments, seen, config)
    for report in reports:
        for line in describe_wheel(report, config):
            print(line, file=out)
    if params.plot and plot_steps(segments, reports, params.plot):
        print(f"step response plot: {params.plot}", file=out)
    for line in analysis.verdict_lines(faults):
        print(line, file=out)
    out.flush()
    return EXIT_FAULTS if faults else EXIT_OK


def floor_test(session: Session, params: Params, stdin: TextIO) -> int:
    """On the floor: drive straight until the encoders say floor_distance_m, ask the tape."""
    out, config = session.out, session.config
    goal_ticks = params.floor_distance_m * config.ticks_per_m
    print(
        f"selftest: floor test: the robot drives straight ahead at {FLOOR_SPEED_MPS} m/s until "
        f"its encoders count {goal_ticks:.0f} ticks ({params.floor_distance_m:g} m by "
        f"TICKS_PER_M {config.ticks_per_m:g}); mark where a wheel touches the floor now",
        file=out,
        flush=True,
    )
    if params.ask and ask("press Enter to start", out, stdin) is None:
        raise SelftestError("no answer on stdin: the floor test needs the tape measurement")
    session.settle()
    if not session.samples:
        raise SelftestError("no samples from the board")
    start = session.samples[-1][1].ticks

    def far_enough(got: list[Sample]) -> bool:
        s = got[-1]
        return (abs(s.ticks[0] - start[0]) + abs(s.ticks[1] - start[1])) / 2 >= goal_ticks

    # Bounded: three times as long as the nominal distance takes at the floor speed.
    limit_s = 3.0 * params.floor_distance_m / FLOOR_SPEED_MPS
    _, reached = session.drive(FLOOR_SPEED_MPS, 0.0, limit_s, until=far_enough)
    session.settle()
    end = session.samples[-1][1].ticks
    ticks = (end[0] - start[0], end[1] - start[1])
    print(
        f"selftest: counted ticks left {ticks[0]:+d}, right {ticks[1]:+d}"
        f"{'' if reached else ' (stopped by the time limit, not by the count)'}",
        file=out,
        flush=True,
    )
    answer = ask("how far did it really go, in metres (tape measure)?", out, stdin)
    if answer is None:
        print(
            "selftest: no answer: TICKS_PER_M = (left + right ticks) / 2 / measured metres",
            file=out,
        )
        return EXIT_ERROR
    try:
        measured_m = float(answer)
        result = analysis.floor_ticks_per_m(ticks, measured_m)
    except (ValueError, BringupError) as exc:
        raise SelftestError(f"bad distance {answer.strip()!r}: {exc}") from exc
    print(
        f"floor: ticks per metre left {result.ticks_per_m[0]:.0f}, right "
        f"{result.ticks_per_m[1]:.0f}, mean {result.mean_ticks_per_m:.0f} "
        f"(config.h TICKS_PER_M {config.ticks_per_m:g})",
        file=out,
    )
    faults = analysis.floor_faults(result, config)
    for line in analysis.verdict_lines(faults):
        print(line, file=out)
    out.flush()
    return EXIT_FAULTS if faults else EXIT_OK


def _raise_interrupted(signum: int, _frame: Any) -> None:
    raise Interrupted(signal.Signals(signum).name)


def run(
    argv: Sequence[str],
    out: TextIO = sys.stdout,
    stdin: TextIO = sys.stdin,
    err: TextIO = sys.stderr,
) -> int:
    """The whole self-test; returns the exit status."""
    session = None
    try:
        params = read_params(argv)
        config = analysis.read_config_h(
            Path(params.config_h) if params.config_h else DEFAULT_CONFIG_H
        )
        if params.baud != config.serial_baud:
            raise SelftestError(
                f"~baud {params.baud} differs from the firmware's SERIAL_BAUD {config.serial_baud}"
            )
        print(
            f"selftest: {params.port}; config.h TICKS_PER_M {config.ticks_per_m:g}, "
            f"WHEEL_OFFSET_M {config.wheel_offset_m:g}, PID_KF {config.pid_kf:g} "
            f"KP {config.pid_kp:g} KI {config.pid_ki:g}; wheels must be OFF THE GROUND"
            if not params.floor_distance_m
            else f"selftest: {params.port}; floor test over {params.floor_distance_m:g} m",
            file=out,
            flush=True,
        )
        port = open_port(params.port, params.baud)
        session = Session(port, config, out)
        session.connect(params.connect_timeout_s, params.port)
        if params.floor_distance_m:
            return floor_test(session, params, stdin)
        return wiring_test(session, params, stdin)
    except Interrupted as exc:
        print(f"selftest: interrupted ({exc}): motors stopped", file=err, flush=True)
        return EXIT_INTERRUPTED
    except (SelftestError, BringupError, RosserialError, OSError, yaml.YAMLError) as exc:
        print(f"selftest: {exc}", file=err, flush=True)
        return EXIT_ERROR
    finally:
        if session is not None:
            # Signals must not interrupt the stop itself.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            session.close()
            session.stream.close()


def main() -> int:
    """Entry point of ``rosrun navbot selftest``."""
    signal.signal(signal.SIGINT, _raise_interrupted)
    signal.signal(signal.SIGTERM, _raise_interrupted)
    return run(sys.argv[1:])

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

What the samples say is :mod:`navbot.bringup.analysis` and :mod:`navbot.bringup.diagnosis`
(pure, unit-tested); the parameters and the port are :mod:`navbot.bringup.params`, what is
printed and plotted :mod:`navbot.bringup.report`; this module drives the session.
"""

from __future__ import annotations

import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import genpy
import yaml
from geometry_msgs.msg import Twist
from roslib.message import get_message_class

from navbot.bringup import analysis, diagnosis
from navbot.bringup.analysis import BringupError, FirmwareConfig, Sample, Segment
from navbot.bringup.diagnosis import Seen
from navbot.bringup.params import DEFAULT_CONFIG_H, Params, SelftestError, open_port, read_params
from navbot.bringup.report import describe_segment, describe_wheel, plot_steps
from navbot.host import Endpoint, RosserialHost
from navbot.protocol import RosserialError

SPEED_TOPIC = "speed"
DIAG_TOPIC = "wheel_diag"
"""Firmware publication std_msgs/Int32MultiArray [left ticks, right ticks, left duty, right
duty] (config.h TOPIC_ID_WHEEL_DIAG)."""
CMD_VEL_TOPIC = "cmd_vel"

FLOOR_SPEED_MPS = 0.1
RUN_WALL_FACTOR = 3.0
CMD_PERIOD_S = 0.05
"""Command rate while driving (20 Hz): well inside the firmware's 300 ms watchdog."""
SETTLE_MAX_S = 2.0
SETTLE_MIN_S = 0.3
SETTLE_SPEED_MPS = 0.01
PRE_STEP_S = 0.06
"""Samples up to this long before a run's first command are its rest baseline."""
WATCH_RUN_S = 0.6
WATCH_PULSES = 3
MAX_SAMPLES = 4000


EXIT_OK, EXIT_FAULTS, EXIT_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 130


class Interrupted(Exception):
    """SIGINT or SIGTERM: stop the motors and leave."""


# --- parameters ---


# --- the port ---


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
        seen = diagnosis.parse_seen(answer)
        if seen is not None:
            return seen
        print(f"selftest: did not understand {answer.strip()!r}", file=out, flush=True)
    return None


# --- reporting ---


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
    reports, faults = diagnosis.diagnose(segments, seen, config)
    for report in reports:
        for line in describe_wheel(report, config):
            print(line, file=out)
    if params.plot and plot_steps(segments, reports, params.plot):
        print(f"step response plot: {params.plot}", file=out)
    for line in diagnosis.verdict_lines(faults):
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
        result = diagnosis.floor_ticks_per_m(ticks, measured_m)
    except (ValueError, BringupError) as exc:
        raise SelftestError(f"bad distance {answer.strip()!r}: {exc}") from exc
    print(
        f"floor: ticks per metre left {result.ticks_per_m[0]:.0f}, right "
        f"{result.ticks_per_m[1]:.0f}, mean {result.mean_ticks_per_m:.0f} "
        f"(config.h TICKS_PER_M {config.ticks_per_m:g})",
        file=out,
    )
    faults = diagnosis.floor_faults(result, config)
    for line in diagnosis.verdict_lines(faults):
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

"""Bring-up diagnosis: from what analysis.py measured of each wheel, the wiring and tuning faults,
each with the fix to make, and the floor test's ticks per metre. ROS-free and I/O-free.

Some faults look the same from the board: a motor whose leads are swapped and an encoder
whose A/B are swapped both make the encoder count backward while the firmware drives
forward. Only a person watching the wheel can tell them apart, so the diagnosis takes an
optional :class:`Seen` answer ("which wheel turned, which way") and, without one, names both
fixes.
"""

from __future__ import annotations

import enum
import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from navbot.bringup.analysis import (
    TICKS_RATIO_TOLERANCE,
    WHEEL_NAMES,
    BringupError,
    Channel,
    FirmwareConfig,
    Response,
    Segment,
    StepMetrics,
    analyse_segment,
    step_metrics,
)

MIN_STEADY_DUTY = 10
"""Duty below which the top-speed extrapolation (speed x PWM_MAX / duty) is not trusted."""


FLOOR_TOLERANCE = 0.03
"""Measured ticks per metre this far from config.h: change TICKS_PER_M."""


MAX_OVERSHOOT_PCT = 40.0
"""The stock firmware overshoots 3-6 % on the simulated motors (its integrator waits until the
wheel is near its target, PID_I_BAND); beyond this the gains are clearly too high."""


MAX_STEADY_ERROR_PCT = 10.0


MAX_RISE_TIME_S = 0.6


class Seen(enum.Enum):
    """What the builder saw when the firmware drove one wheel forward."""

    LEFT_FORWARD = "left forward"
    LEFT_BACKWARD = "left backward"
    RIGHT_FORWARD = "right forward"
    RIGHT_BACKWARD = "right backward"
    NOTHING = "nothing"

    @property
    def wheel(self) -> int | None:
        if self is Seen.NOTHING:
            return None
        return 0 if self.name.startswith("LEFT") else 1

    @property
    def forward(self) -> bool:
        return self.name.endswith("FORWARD")


def parse_seen(answer: str) -> Seen | None:
    """A builder's answer (``lf``, ``left forward``, ``rb``, ``n``/``none``...) or None."""
    words = answer.strip().lower().replace("-", " ").split()
    if not words:
        return None
    if words[0] in ("n", "no", "none", "nothing", "0"):
        return Seen.NOTHING
    if len(words) == 1 and len(words[0]) == 2:
        words = [words[0][0], words[0][1]]
    if len(words) != 2:
        return None
    side = {"l": "LEFT", "left": "LEFT", "r": "RIGHT", "right": "RIGHT"}.get(words[0])
    way = {
        "f": "FORWARD",
        "forward": "FORWARD",
        "b": "BACKWARD",
        "backward": "BACKWARD",
        "back": "BACKWARD",
    }.get(words[1])
    if side is None or way is None:
        return None
    return Seen[f"{side}_{way}"]


@dataclass(frozen=True)
class Fault:
    key: str
    """Identifies the fault, so the same one seen from both wheels is reported once."""
    text: str
    """One line: what is wrong and the fix (wires to swap, or config.h constant and value)."""


@dataclass(frozen=True)
class WheelReport:
    wheel: int
    counts: bool
    reversed: bool
    crossed: bool
    top_speed_mps: float | None
    """Extrapolated to full duty from the steady runs (None without a usable run)."""
    ticks_per_m_estimate: float | None
    """TICKS_PER_M that would make the top speed the feed-forward's nominal (an estimate)."""
    step: StepMetrics | None
    step_target_mps: float | None
    tracking_error_pct: float | None
    """Worst steady speed error over the runs, % of target."""


def _pins(config: FirmwareConfig, wheel: int) -> dict[str, int]:
    side = WHEEL_NAMES[wheel].upper()
    return {k: config.pins.get(f"PIN_{side}_{k}", -1) for k in ("PWM", "DIR", "ENC_A", "ENC_B")}


def _first_response(responses: Sequence[Response]) -> Response:
    """The most telling response of a wheel: a fault if any run showed one."""
    for r in responses:
        if r.channel is not Channel.OWN or r.reversed:
            return r
    return responses[0]


def wiring_faults(
    wheel: int, response: Response, seen: Seen | None, config: FirmwareConfig
) -> list[Fault]:
    """The wiring faults one commanded wheel's response shows, with their fixes."""
    name, other = WHEEL_NAMES[wheel], WHEEL_NAMES[1 - wheel]
    p = _pins(config, wheel)
    motor_fix = f"swap the {name} motor's two leads at the Cytron output terminals"
    enc_ab_fix = f"swap the {name} encoder's A and B wires (D{p['ENC_A']} and D{p['ENC_B']})"
    motor_dead = (
        f"the {name} motor does not turn: check its leads at the Cytron output, the driver's "
        f"supply and the wires PWM D{p['PWM']} / DIR D{p['DIR']}"
    )
    enc_dead = (
        f"the {name} encoder gives no counts: check its A -> D{p['ENC_A']}, "
        f"B -> D{p['ENC_B']}, 5 V and GND wires"
    )
    motors_swapped = (
        "left and right motors are swapped: swap the two motors' leads between the Cytron's "
        f"outputs (the left motor belongs on the output driven by D{config.pins['PIN_LEFT_PWM']}"
        f"/D{config.pins['PIN_LEFT_DIR']})"
    )
    encoders_swapped = (
        "left and right encoders are swapped: swap the encoder cables (left A/B on "
        f"D{config.pins['PIN_LEFT_ENC_A']}/D{config.pins['PIN_LEFT_ENC_B']}, right A/B on "
        f"D{config.pins['PIN_RIGHT_ENC_A']}/D{config.pins['PIN_RIGHT_ENC_B']})"
    )
    if response.channel is Channel.NONE:
        if seen is None:
            return [
                Fault(
                    f"dead:{name}",
                    f"{name}: no encoder counts while driven (duty up to "
                    f"{response.peak_duty}): either {motor_dead}, or {enc_dead}; watch "
                    "the wheel and answer the question to tell which",
                )
            ]
        if seen is Seen.NOTHING:
            return [Fault(f"motor-dead:{name}", motor_dead)]
        if seen.wheel == wheel:
            return [Fault(f"encoder-dead:{name}", enc_dead)]
        return [
            Fault("motors-swapped", motors_swapped),
            Fault(f"encoder-dead:{other}", f"then: the {other} encoder gives no counts"),
        ]
    if response.channel is Channel.OTHER:
        if seen is None:
            return [
                Fault(
                    "crossed",
                    f"{name}: driving the {name} motor moves the {other} "
                    f"encoder: either {motors_swapped}, or {encoders_swapped}; watch the "
                    "wheels and answer the question to tell which",
                )
            ]
        if seen.wheel == 1 - wheel:
            return [Fault("motors-swapped", motors_swapped)]
        return [Fault("encoders-swapped", encoders_swapped)]
    if response.reversed:
        if seen is None:
            return [
                Fault(
                    f"reversed:{name}",
                    f"{name}: the encoder counts backward when the "
                    f"wheel is driven forward: either {motor_fix} (if it turned "
                    f"backward), or {enc_ab_fix} (if it turned forward)",
                )
            ]
        if seen.wheel == wheel and not seen.forward:
            return [Fault(f"motor-reversed:{name}", f"{name} motor turns backward: {motor_fix}")]
        return [Fault(f"encoder-reversed:{name}", f"{name} encoder counts backward: {enc_ab_fix}")]
    return []


def wheel_report(wheel: int, segments: Sequence[Segment], config: FirmwareConfig) -> WheelReport:
    """Everything the runs of one commanded wheel say, when its wiring is sound or not."""
    mine = [s for s in segments if s.wheel == wheel]
    if not mine:
        raise BringupError(f"no runs of the {WHEEL_NAMES[wheel]} wheel")
    responses = [analyse_segment(s) for s in mine]
    first = _first_response(responses)
    sound = [
        (s, r)
        for s, r in zip(mine, responses, strict=True)
        if r.channel is Channel.OWN and not r.reversed and not s.aborted
    ]
    tops = [
        abs(r.steady_speed_mps) * config.pwm_max / abs(r.steady_duty)
        for _, r in sound
        if abs(r.steady_duty) >= MIN_STEADY_DUTY
    ]
    top = statistics.median(tops) if tops else None
    estimate = None
    if top is not None:
        estimate = config.ticks_per_m * top / config.nominal_top_speed_mps
    step = step_target = None
    tracking = None
    if sound:
        tracking = max(
            abs(r.steady_speed_mps - s.target_mps) / abs(s.target_mps) * 100.0 for s, r in sound
        )
        forward = [s for s, _ in sound if s.target_mps > 0] or [s for s, _ in sound]
        fastest = max(forward, key=lambda s: abs(s.target_mps))
        step = step_metrics(
            [x.t_s for x in fastest.samples],
            [x.speed_mps[wheel] for x in fastest.samples],
            fastest.target_mps,
        )
        step_target = fastest.target_mps
    return WheelReport(
        wheel=wheel,
        counts=first.channel is Channel.OWN,
        reversed=first.reversed,
        crossed=first.channel is Channel.OTHER,
        top_speed_mps=top,
        ticks_per_m_estimate=estimate,
        step=step,
        step_target_mps=step_target,
        tracking_error_pct=tracking,
    )


def tuning_faults(reports: Sequence[WheelReport], config: FirmwareConfig) -> list[Fault]:
    """TICKS_PER_M and PID faults from the sound wheels' figures, with new config.h values."""
    faults: list[Fault] = []
    off = [
        r
        for r in reports
        if r.top_speed_mps is not None
        and abs(r.top_speed_mps / config.nominal_top_speed_mps - 1.0) > TICKS_RATIO_TOLERANCE
    ]
    if off:
        ratio = statistics.fmean(r.top_speed_mps / config.nominal_top_speed_mps for r in off)
        names = " and ".join(WHEEL_NAMES[r.wheel] for r in off)
        kf, top = config.pid_kf, config.nominal_top_speed_mps
        text = (
            f"TICKS_PER_M: the {names} encoder(s) report {ratio:.2f}x the speed their duty "
            f"gives (PID_KF {kf:g}: {top:.2f} m/s at full duty): change TICKS_PER_M from "
            f"{config.ticks_per_m:g} to about {config.ticks_per_m * ratio:.0f}; measure it "
            "exactly on the floor with _floor_distance_m:=1.0 (if the floor confirms "
            f"TICKS_PER_M, set PID_KF to {kf * ratio:.0f} instead)"
        )
        faults.append(Fault("ticks-per-m", text))
    steps = [r.step for r in reports if r.step is not None]
    if not off and steps:
        overshoot = max(s.overshoot_pct for s in steps)
        error = max(abs(s.steady_error_pct) for s in steps)
        rise = max(s.rise_time_s for s in steps)
        kp, ki = config.pid_kp, config.pid_ki
        if overshoot > MAX_OVERSHOOT_PCT:
            text = (
                f"PID overshoots {overshoot:.0f} % (limit {MAX_OVERSHOOT_PCT:.0f} %): lower "
                f"PID_KP from {kp:g} to {kp * 0.6:.0f} and PID_KI from {ki:g} to {ki * 0.6:.0f}"
            )
            faults.append(Fault("pid-overshoot", text))
        elif error > MAX_STEADY_ERROR_PCT:
            text = (
                f"PID steady error {error:.0f} % (limit {MAX_STEADY_ERROR_PCT:.0f} %): raise "
                f"PID_KI from {ki:g} to {ki * 2:.0f}"
            )
            faults.append(Fault("pid-steady", text))
        elif rise > MAX_RISE_TIME_S:
            text = (
                f"PID rise time {rise:.2f} s (limit {MAX_RISE_TIME_S:.1f} s): raise PID_KP "
                f"from {kp:g} to {kp * 2:.0f}"
            )
            faults.append(Fault("pid-slow", text))
    return faults


def diagnose(
    segments: Sequence[Segment], seen: dict[int, Seen | None], config: FirmwareConfig
) -> tuple[list[WheelReport], list[Fault]]:
    """Per-wheel reports and the faults (each once) of a whole self-test run.

    ``seen`` maps a commanded wheel to what the builder saw on its watch run (None: not
    asked or no answer). Tuning faults (TICKS_PER_M, PID) are judged only when the wiring is
    sound: a crossed or reversed wheel's figures mean nothing.
    """
    reports = [wheel_report(w, segments, config) for w in (0, 1)]
    faults: list[Fault] = []
    for w in (0, 1):
        responses = [analyse_segment(s) for s in segments if s.wheel == w]
        for fault in wiring_faults(w, _first_response(responses), seen.get(w), config):
            if fault.key not in {f.key for f in faults}:
                faults.append(fault)
    if not faults:
        faults = tuning_faults(reports, config)
    return reports, faults


def verdict_lines(faults: Sequence[Fault]) -> list[str]:
    """The self-test's last lines: one ``VERDICT`` per fault, or ``VERDICT all good``."""
    if not faults:
        return ["VERDICT all good"]
    return [f"VERDICT {f.text}" for f in faults]


@dataclass(frozen=True)
class FloorResult:
    ticks_per_m: tuple[float, float]
    """Left, right: counted ticks over the measured distance."""
    mean_ticks_per_m: float


def floor_ticks_per_m(ticks: tuple[int, int], measured_m: float) -> FloorResult:
    """Ticks per metre from a straight drive of ``measured_m`` (tape) with ``ticks`` counted."""
    if not (math.isfinite(measured_m) and measured_m > 0):
        raise BringupError(f"the measured distance must be > 0 m, got {measured_m!r}")
    per = (abs(ticks[0]) / measured_m, abs(ticks[1]) / measured_m)
    return FloorResult(per, statistics.fmean(per))


def floor_faults(result: FloorResult, config: FirmwareConfig) -> list[Fault]:
    """A TICKS_PER_M fault when the floor measurement disagrees with config.h."""
    if abs(result.mean_ticks_per_m / config.ticks_per_m - 1.0) <= FLOOR_TOLERANCE:
        return []
    return [
        Fault(
            "ticks-per-m",
            (
                f"TICKS_PER_M: measured {result.mean_ticks_per_m:.0f} ticks per metre on the floor "
                f"(left {result.ticks_per_m[0]:.0f}, right {result.ticks_per_m[1]:.0f}): change "
                f"TICKS_PER_M from {config.ticks_per_m:g} to {result.mean_ticks_per_m:.0f}"
            ),
        )
    ]

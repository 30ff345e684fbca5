"""Bring-up analysis: what the self-test's recorded samples say about the robot's wiring.

ROS-free and I/O-free (except :func:`read_config_h`): pure functions over the samples that
``rosrun navbot selftest`` records from the firmware's ``speed`` and ``wheel_diag``
publications, so every rule is unit-tested on hand-made samples.

Wheel indices are the firmware's: 0 left, 1 right. Speeds are m/s, forward positive; duty is
the firmware's signed PWM (-PWM_MAX..PWM_MAX); ticks are its x4 quadrature counts.

Some faults look the same from the board: a motor whose leads are swapped and an encoder
whose A/B are swapped both make the encoder count backward while the firmware drives
forward. Only a person watching the wheel can tell them apart, so the diagnosis takes an
optional :class:`Seen` answer ("which wheel turned, which way") and, without one, names both
fixes.
"""

from __future__ import annotations

import enum
import math
import re
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

WHEEL_NAMES = ("left", "right")

MIN_COUNTS = 20
"""Tick change that counts as "the encoder moved" (~5 mm of wheel travel at 3965 ticks/m)."""
STEADY_FRACTION = 0.4
"""Last part of a segment taken as its steady state."""
MIN_STEADY_DUTY = 10
"""Duty below which the top-speed extrapolation (speed x PWM_MAX / duty) is not trusted."""
TICKS_RATIO_TOLERANCE = 0.35
"""Top speed (from the duty) off the feed-forward's nominal by more than this: TICKS_PER_M
(or PID_KF) is wrong. Real motors differ from their rating by ~10 %; a wrong encoder
resolution or gear ratio is a factor of 2 or more."""
FLOOR_TOLERANCE = 0.03
"""Measured ticks per metre this far from config.h: change TICKS_PER_M."""
MAX_OVERSHOOT_PCT = 40.0
"""The stock firmware overshoots 3-6 % on the simulated motors (its integrator waits until the
wheel is near its target, PID_I_BAND); beyond this the gains are clearly too high."""
GUARD_MARGIN_DUTY = 5.0
"""Duty above the firmware's step duty (:func:`guard_duty_for`) that trips the runaway guard."""
PROBE_MPS = 0.05
"""Each wheel's first run. A wheel whose encoder is unplugged, or which runs away, is found
there, and the guard's duty at this speed (:func:`guard_duty_for`) turns even a motor at the
top of its rating no faster than MAX_SPEED_MPS x (1 + CAP_MARGIN). Slow enough that a
reversed wheel counts MIN_COUNTS backward before its duty reaches the guard."""
MAX_SPEED_MPS = 0.3
"""No run of the self-test commands a wheel faster than this."""
CAP_MARGIN = 0.1
"""No wheel of the self-test turns faster than MAX_SPEED_MPS by more than this fraction."""

MAX_STEADY_ERROR_PCT = 10.0
MAX_RISE_TIME_S = 0.6
SPEED_TRACK_TOLERANCE = 0.25
"""Steady speed this far (fraction of the target) from the command: the loop does not track."""


class BringupError(Exception):
    """The one exception type of the bring-up library (bad config.h, unusable samples)."""


# --- config.h, the one source of the firmware's constants ---


@dataclass(frozen=True)
class FirmwareConfig:
    """The config.h constants the self-test needs (units as in config.h)."""

    ticks_per_m: float
    wheel_offset_m: float
    pid_kf: float
    pid_kp: float
    pid_ki: float
    pwm_max: int
    max_wheel_speed_mps: float
    serial_baud: int
    pins: dict[str, int]
    """PIN_* name -> Mega digital pin."""

    @property
    def nominal_top_speed_mps(self) -> float:
        """Wheel speed at full duty that the feed-forward assumes (PWM_MAX / PID_KF)."""
        return self.pwm_max / self.pid_kf


def parse_defines(text: str) -> dict[str, str]:
    """``#define NAME VALUE`` lines of a C header -> {NAME: VALUE text}."""
    return {
        m.group(1): m.group(2)
        for m in re.finditer(r"^\s*#define\s+(\w+)\s+(\S+)", text, re.MULTILINE)
    }


def c_number(text: str) -> float:
    """A C numeric literal (``3965.0f``, ``57600UL``) as a float."""
    try:
        return float(re.sub(r"(?i)(?<=[\d.])(ul|u|l|f)+$", "", text.strip('"')))
    except ValueError as exc:
        raise BringupError(f"{text!r} is not a number") from exc


def read_config_h(path: Path) -> FirmwareConfig:
    """The firmware constants from ``config.h``; raises BringupError naming what is missing."""
    try:
        defines = parse_defines(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BringupError(f"cannot read {path}: {exc}") from exc

    def number(name: str) -> float:
        if name not in defines:
            raise BringupError(f"{path} has no #define {name}")
        return c_number(defines[name])

    pins = {name: int(c_number(v)) for name, v in defines.items() if name.startswith("PIN_")}
    return FirmwareConfig(
        ticks_per_m=number("TICKS_PER_M"),
        wheel_offset_m=number("WHEEL_OFFSET_M"),
        pid_kf=number("PID_KF"),
        pid_kp=number("PID_KP"),
        pid_ki=number("PID_KI"),
        pwm_max=int(number("PWM_MAX")),
        max_wheel_speed_mps=number("MAX_WHEEL_SPEED_MPS"),
        serial_baud=int(number("SERIAL_BAUD")),
        pins=pins,
    )


def one_wheel_twist(wheel: int, speed_mps: float, wheel_offset_m: float) -> tuple[float, float]:
    """(linear.x m/s, angular.z rad/s) that drives ``wheel`` at ``speed_mps`` and the other at 0.

    The firmware's wheel targets are v -+ w*b (left, right), so v = s/2 and w = -+s/(2b).
    """
    angular = speed_mps / (2.0 * wheel_offset_m)
    return speed_mps / 2.0, -angular if wheel == 0 else angular


# --- recorded samples ---


@dataclass(frozen=True)
class Sample:
    """One firmware publication: its time and both wheels' state."""

    t_s: float
    """Seconds since the segment's first command."""
    speed_mps: tuple[float, float]
    """The firmware's measured (filtered) speed, left and right."""
    ticks: tuple[int, int]
    duty: tuple[int, int]


@dataclass(frozen=True)
class Segment:
    """One run of one commanded wheel at one target speed, from rest."""

    wheel: int
    target_mps: float
    """Signed: negative is backward."""
    samples: tuple[Sample, ...]
    aborted: bool = False
    """The runaway guard stopped it early (duty climbing while the wheel did not follow)."""


class Channel(enum.Enum):
    OWN = "own"
    """The commanded wheel's encoder counted."""
    OTHER = "other"
    """Only the other wheel's encoder counted: left and right are crossed."""
    NONE = "none"
    """Neither counted."""


@dataclass(frozen=True)
class Response:
    """What one segment showed."""

    channel: Channel
    reversed: bool
    """The counting encoder ran against the command."""
    ticks: tuple[int, int]
    """Tick change of each channel over the segment."""
    steady_speed_mps: float
    """Mean measured speed of the counting channel in the steady part, signed as measured."""
    steady_duty: float
    """Mean duty of the commanded channel in the steady part, signed."""
    peak_duty: int
    """Largest |duty| on the commanded channel."""


def runaway(sample: Sample, wheel: int, target_mps: float, guard_duty: float) -> bool:
    """True when the commanded wheel's duty passed ``guard_duty`` while its measured speed is
    under half the target in the commanded direction: the loop is pushing on a wheel that does
    not answer (dead, reversed or crossed), so the run must stop before it reaches full speed."""
    along = sample.speed_mps[wheel] * math.copysign(1.0, target_mps)
    return abs(sample.duty[wheel]) > guard_duty and along < 0.5 * abs(target_mps)


def should_abort(
    samples: Sequence[Sample], wheel: int, target_mps: float, guard_duty: float
) -> bool:
    """True as soon as a run shows a wiring fault or a runaway, so a miswired wheel is never
    driven on: the encoder counts against the command, only the other wheel's encoder counts,
    or the duty passed ``guard_duty`` (see :func:`runaway`). ``samples[0]`` is the rest
    baseline."""
    if len(samples) < 2:
        return False
    first, last = samples[0], samples[-1]
    own = (last.ticks[wheel] - first.ticks[wheel]) * math.copysign(1.0, target_mps)
    other = abs(last.ticks[1 - wheel] - first.ticks[1 - wheel])
    if own <= -MIN_COUNTS or (other >= MIN_COUNTS and abs(own) < MIN_COUNTS):
        return True
    return runaway(last, wheel, target_mps, guard_duty)


def guard_duty_for(target_mps: float, config: FirmwareConfig) -> float:
    """Duty that no sound wheel needs at ``target_mps``: the firmware's own step duty
    (feed-forward plus the whole step through P, or twice the feed-forward) and a margin, or
    at slow speeds the duty of the cap (:func:`cap_duty`). Beyond it the loop is winding up
    on a wheel that does not answer."""
    step_duty = max(config.pid_kf + config.pid_kp, 2.0 * config.pid_kf) * abs(target_mps)
    return min(float(config.pwm_max), max(step_duty + GUARD_MARGIN_DUTY, cap_duty(config)))


def cap_duty(config: FirmwareConfig) -> float:
    """Most duty that keeps a motor at the top of its rating (:func:`worst_speed_mps`) within
    MAX_SPEED_MPS x (1 + CAP_MARGIN)."""
    return MAX_SPEED_MPS * (1 + CAP_MARGIN) / worst_speed_mps(1.0, config)


def worst_speed_mps(duty: float, config: FirmwareConfig) -> float:
    """Fastest a motor within its rating (TICKS_RATIO_TOLERANCE over the feed-forward's
    nominal) turns at ``duty``: what an unplugged encoder cannot show."""
    return abs(duty) / config.pwm_max * config.nominal_top_speed_mps * (1 + TICKS_RATIO_TOLERANCE)


def run_speeds(speeds_mps: Sequence[float]) -> tuple[float, ...]:
    """The speeds each wheel is run at, in order: PROBE_MPS first when the list starts faster,
    so an encoder that gives nothing is found where its duty guard keeps the wheel slow."""
    ordered = tuple(sorted(speeds_mps))
    return ordered if ordered[0] <= PROBE_MPS else (PROBE_MPS, *ordered)


def _steady(samples: Sequence[Sample]) -> Sequence[Sample]:
    start = min(len(samples) - 1, int(len(samples) * (1.0 - STEADY_FRACTION)))
    return samples[max(0, start) :]


def analyse_segment(segment: Segment) -> Response:
    """Classify one segment by which encoder counted and which way."""
    samples = segment.samples
    if len(samples) < 2:
        raise BringupError(
            f"{WHEEL_NAMES[segment.wheel]} {segment.target_mps:+.2f} m/s: "
            f"{len(samples)} samples (no speed/wheel_diag publications while driving)"
        )
    w, other = segment.wheel, 1 - segment.wheel
    ticks = tuple(samples[-1].ticks[i] - samples[0].ticks[i] for i in range(2))
    if abs(ticks[w]) >= MIN_COUNTS and abs(ticks[w]) >= abs(ticks[other]):
        channel, counting = Channel.OWN, w
    elif abs(ticks[other]) >= MIN_COUNTS:
        channel, counting = Channel.OTHER, other
    else:
        channel, counting = Channel.NONE, w
    direction = math.copysign(1.0, segment.target_mps)
    is_reversed = channel is not Channel.NONE and ticks[counting] * direction < 0
    steady = _steady(samples)
    return Response(
        channel=channel,
        reversed=is_reversed,
        ticks=(ticks[0], ticks[1]),
        steady_speed_mps=statistics.fmean(s.speed_mps[counting] for s in steady),
        steady_duty=statistics.fmean(s.duty[w] for s in steady),
        peak_duty=max(abs(s.duty[w]) for s in samples),
    )


# --- PID step response ---


@dataclass(frozen=True)
class StepMetrics:
    rise_time_s: float
    """10 % to 90 % of the target (linear interpolation between samples); inf if never."""
    overshoot_pct: float
    """Peak above the target, % of the target (0 if it never passes it)."""
    steady_error_pct: float
    """Mean of the steady part minus the target, % of the target (signed: negative = slow)."""


def _crossing_s(times: Sequence[float], values: Sequence[float], level: float) -> float:
    for i in range(1, len(values)):
        if values[i] >= level:
            v0, v1 = values[i - 1], values[i]
            frac = 0.0 if v1 == v0 else (level - v0) / (v1 - v0)
            return times[i - 1] + max(0.0, min(1.0, frac)) * (times[i] - times[i - 1])
    return math.inf


def step_metrics(
    times_s: Sequence[float], speeds_mps: Sequence[float], target_mps: float
) -> StepMetrics:
    """Rise time, overshoot and steady error of a step from rest to ``target_mps``.

    ``times_s`` (increasing, 0 = the step) and ``speeds_mps`` are the measured samples; a
    backward step is mirrored so the same rules apply.
    """
    if len(times_s) != len(speeds_mps) or len(times_s) < 3:
        raise BringupError(f"a step response needs >= 3 samples, got {len(times_s)}")
    if target_mps == 0:
        raise BringupError("a step to 0 m/s has no response to measure")
    sign = math.copysign(1.0, target_mps)
    target = abs(target_mps)
    values = [v * sign for v in speeds_mps]
    # A sample taken at the step itself (t = 0) is the rest value the rise starts from.
    t90 = _crossing_s(times_s, values, 0.9 * target)
    rise = t90 - _crossing_s(times_s, values, 0.1 * target) if math.isfinite(t90) else math.inf
    steady = values[min(len(values) - 1, int(len(values) * (1.0 - STEADY_FRACTION))) :]
    return StepMetrics(
        rise_time_s=rise,
        overshoot_pct=max(0.0, (max(values) - target) / target * 100.0),
        steady_error_pct=(statistics.fmean(steady) - target) / target * 100.0,
    )


# --- diagnosis ---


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


# --- ticks per metre on the floor ---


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

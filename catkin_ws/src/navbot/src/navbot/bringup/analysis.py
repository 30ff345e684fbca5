"""Bring-up analysis: what the self-test's recorded samples measure of each wheel (its
response to a drive segment, its step metrics), the firmware's config.h, and the guards that
keep a miswired wheel from running away; diagnosis.py turns the measures into faults.

ROS-free and I/O-free (except :func:`read_config_h`): pure functions over the samples that
``rosrun navbot selftest`` records from the firmware's ``speed`` and ``wheel_diag``
publications, so every rule is unit-tested on hand-made samples.

Wheel indices are the firmware's: 0 left, 1 right. Speeds are m/s, forward positive; duty is
the firmware's signed PWM (-PWM_MAX..PWM_MAX); ticks are its x4 quadrature counts.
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
TICKS_RATIO_TOLERANCE = 0.35
"""Top speed (from the duty) off the feed-forward's nominal by more than this: TICKS_PER_M
(or PID_KF) is wrong. Real motors differ from their rating by ~10 %; a wrong encoder
resolution or gear ratio is a factor of 2 or more."""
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


# --- ticks per metre on the floor ---

"""The self-test's analysis (navbot.bringup.analysis) on hand-made samples, and its parameters."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from navbot.bringup import analysis, diagnosis
from navbot.bringup import params as bringup_params
from navbot.bringup.analysis import Channel, Sample, Segment
from navbot.bringup.diagnosis import Seen

ROOT = Path(__file__).resolve().parents[2]
CONFIG = analysis.read_config_h(ROOT / "arduino" / "navbot" / "config.h")
DT_S = 0.05


def run(
    wheel: int,
    target_mps: float,
    counting: int | None = None,
    gain: float = 1.0,
    duty: float | None = None,
    tau_s: float = 0.08,
    n: int = 20,
) -> Segment:
    """A run of ``wheel`` at ``target_mps``: a first-order rise on encoder channel
    ``counting`` (default: the wheel's own) at ``gain`` x the target (negative: backward,
    0: no counts), with the PID's duty ``duty`` (default: what PID_KF asks for)."""
    counting = wheel if counting is None else counting
    duty = CONFIG.pid_kf * target_mps if duty is None else duty
    samples = []
    pos = [0.0, 0.0]
    for i in range(n):
        t = (i - 1) * DT_S
        v = 0.0 if t <= 0 else gain * target_mps * (1 - math.exp(-t / tau_s))
        speeds = [0.0, 0.0]
        speeds[counting] = v
        pos[counting] += v * DT_S * CONFIG.ticks_per_m
        duties = [0, 0]
        duties[wheel] = round(duty) if t > 0 else 0
        samples.append(
            Sample(
                t, (speeds[0], speeds[1]), (round(pos[0]), round(pos[1])), (duties[0], duties[1])
            )
        )
    return Segment(wheel, target_mps, tuple(samples))


def sound_runs(gain: float = 1.0, duty_scale: float = 1.0) -> list[Segment]:
    return [
        run(w, s, gain=gain, duty=CONFIG.pid_kf * s * duty_scale)
        for w in (0, 1)
        for s in (0.2, -0.2)
    ]


def test_config_h_is_read_not_retyped() -> None:
    text = (ROOT / "arduino" / "navbot" / "config.h").read_text()
    defines = analysis.parse_defines(text)
    assert CONFIG.ticks_per_m == analysis.c_number(defines["TICKS_PER_M"])
    assert CONFIG.wheel_offset_m == analysis.c_number(defines["WHEEL_OFFSET_M"])
    assert CONFIG.nominal_top_speed_mps == CONFIG.pwm_max / CONFIG.pid_kf
    assert {"PIN_LEFT_PWM", "PIN_RIGHT_ENC_B"} <= set(CONFIG.pins)
    with pytest.raises(analysis.BringupError, match="no #define TICKS_PER_M"):
        bad = ROOT / "tests" / "data" / "rosserial_vectors.txt"
        analysis.read_config_h(bad)


@pytest.mark.parametrize("wheel", [0, 1])
@pytest.mark.parametrize("speed_mps", [0.1, -0.3])
def test_one_wheel_twist_moves_that_wheel_only(wheel: int, speed_mps: float) -> None:
    linear, angular = analysis.one_wheel_twist(wheel, speed_mps, CONFIG.wheel_offset_m)
    # The firmware's mixing (navbot.ino accept_twist): left = v - w b, right = v + w b.
    left = linear - angular * CONFIG.wheel_offset_m
    right = linear + angular * CONFIG.wheel_offset_m
    assert (left, right) == pytest.approx((speed_mps, 0.0) if wheel == 0 else (0.0, speed_mps))


def test_sound_runs_are_all_good_with_figures() -> None:
    reports, faults = diagnosis.diagnose(sound_runs(), {}, CONFIG)
    assert diagnosis.verdict_lines(faults) == ["VERDICT all good"]
    for report in reports:
        assert report.counts and not report.reversed and not report.crossed
        assert report.top_speed_mps == pytest.approx(CONFIG.nominal_top_speed_mps, rel=0.02)
        assert report.ticks_per_m_estimate == pytest.approx(CONFIG.ticks_per_m, rel=0.02)
        assert report.step is not None and report.step_target_mps == 0.2
        # A first-order rise: 10-90 % takes ln(9) tau.
        assert report.step.rise_time_s == pytest.approx(math.log(9) * 0.08, abs=0.02)
        assert report.step.overshoot_pct == 0.0


@pytest.mark.parametrize(
    ("segment", "channel", "is_reversed"),
    [
        (run(0, 0.2), Channel.OWN, False),
        (run(0, -0.2), Channel.OWN, False),
        (run(0, 0.2, gain=-1), Channel.OWN, True),
        (run(1, -0.2, gain=-1), Channel.OWN, True),
        (run(0, 0.2, counting=1), Channel.OTHER, False),
        (run(1, 0.2, counting=0, gain=-1), Channel.OTHER, True),
        (run(0, 0.2, gain=0), Channel.NONE, False),
    ],
)
def test_segment_classification(segment: Segment, channel: Channel, is_reversed: bool) -> None:
    response = analysis.analyse_segment(segment)
    assert (response.channel, response.reversed) == (channel, is_reversed)


def _verdicts(segments: list[Segment], seen: dict[int, Seen | None]) -> list[str]:
    return diagnosis.verdict_lines(diagnosis.diagnose(segments, seen, CONFIG)[1])


def test_reversed_wheel_motor_or_encoder_by_what_was_seen() -> None:
    segments = [run(0, 0.2, gain=-1, duty=150), *sound_runs()[2:]]
    (motor,) = _verdicts(segments, {0: Seen.LEFT_BACKWARD})
    assert "left motor turns backward: swap the left motor's two leads" in motor
    (encoder,) = _verdicts(segments, {0: Seen.LEFT_FORWARD})
    assert "left encoder counts backward: swap the left encoder's A and B wires (D18 and D19)" in (
        encoder
    )
    (unknown,) = _verdicts(segments, {})
    assert "either swap the left motor's two leads" in unknown and "A and B wires" in unknown


def test_crossed_wheels_are_one_verdict_motors_or_encoders() -> None:
    segments = [run(0, 0.2, counting=1, duty=150), run(1, 0.2, counting=0, duty=150)]
    # Driving left turned the right wheel: the motors are crossed.
    motors = _verdicts(segments, {0: Seen.RIGHT_FORWARD, 1: Seen.LEFT_FORWARD})
    assert len(motors) == 1 and "left and right motors are swapped" in motors[0]
    encoders = _verdicts(segments, {0: Seen.LEFT_FORWARD, 1: Seen.RIGHT_FORWARD})
    assert len(encoders) == 1 and "left and right encoders are swapped" in encoders[0]
    unknown = _verdicts(segments, {})
    assert len(unknown) == 1 and "motors are swapped" in unknown[0]
    assert "encoders are swapped" in unknown[0]


def test_no_counts_dead_motor_or_dead_encoder() -> None:
    segments = [run(0, 0.2, gain=0, duty=150), *sound_runs()[2:]]
    (motor,) = _verdicts(segments, {0: Seen.NOTHING})
    assert motor.startswith("VERDICT the left motor does not turn") and "D9 / DIR D10" in motor
    (encoder,) = _verdicts(segments, {0: Seen.LEFT_FORWARD})
    assert encoder.startswith("VERDICT the left encoder gives no counts: check its A -> D18")
    (unknown,) = _verdicts(segments, {})
    assert "either the left motor does not turn" in unknown and "duty up to 150" in unknown


def test_wiring_faults_hide_tuning_figures() -> None:
    # A wrong TICKS_PER_M would also show, but a reversed wheel's figures mean nothing.
    segments = [run(0, 0.2, gain=-1, duty=150), *sound_runs(gain=1.0, duty_scale=0.5)[2:]]
    verdicts = _verdicts(segments, {0: Seen.LEFT_BACKWARD})
    assert len(verdicts) == 1 and "TICKS_PER_M" not in verdicts[0]


@pytest.mark.parametrize("scale", [2.0, 0.5])
def test_ticks_per_m_off_by_a_factor_names_the_new_value(scale: float) -> None:
    # Encoders giving `scale` x the ticks: the PID holds the (wrong) speed at 1/scale the duty.
    (verdict,) = _verdicts(sound_runs(duty_scale=1 / scale), {})
    assert f"change TICKS_PER_M from {CONFIG.ticks_per_m:g} to about " in verdict
    value = float(verdict.split("to about ")[1].split(";")[0])
    assert value == pytest.approx(CONFIG.ticks_per_m * scale, rel=0.02)


def test_motors_within_their_rating_are_not_a_ticks_fault() -> None:
    assert _verdicts(sound_runs(duty_scale=1 / 1.1), {}) == ["VERDICT all good"]
    assert _verdicts(sound_runs(duty_scale=1 / 0.9), {}) == ["VERDICT all good"]


def test_step_metrics_of_an_overshooting_step() -> None:
    times = [-0.05, 0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
    speeds = [0.0, 0.0, 0.1, 0.2, 0.26, 0.22, 0.2, 0.19, 0.19, 0.19, 0.19, 0.19]
    m = analysis.step_metrics(times, speeds, 0.2)
    # 10 % (0.02) at 0.01 s, 90 % (0.18) at 0.09 s.
    assert m.rise_time_s == pytest.approx(0.08)
    assert m.overshoot_pct == pytest.approx(30.0)
    assert m.steady_error_pct == pytest.approx(-5.0)
    backward = analysis.step_metrics(times, [-v for v in speeds], -0.2)
    assert backward == m
    never = analysis.step_metrics(times, [0.0] * len(times), 0.2)
    assert math.isinf(never.rise_time_s) and never.steady_error_pct == -100.0
    with pytest.raises(analysis.BringupError):
        analysis.step_metrics([0.0, 0.1], [0.0, 0.1], 0.2)


def _with_step(overshoot: float, error_pct: float, rise_s: float) -> list[diagnosis.Fault]:
    reports = [
        diagnosis.WheelReport(
            wheel=w,
            counts=True,
            reversed=False,
            crossed=False,
            top_speed_mps=CONFIG.nominal_top_speed_mps,
            ticks_per_m_estimate=CONFIG.ticks_per_m,
            step=analysis.StepMetrics(rise_s, overshoot, error_pct),
            step_target_mps=0.2,
            tracking_error_pct=abs(error_pct),
        )
        for w in (0, 1)
    ]
    return diagnosis.tuning_faults(reports, CONFIG)


def test_pid_verdicts_name_the_constant_and_its_new_value() -> None:
    assert _with_step(10, 2, 0.2) == []
    (over,) = _with_step(60, 2, 0.2)
    assert f"lower PID_KP from {CONFIG.pid_kp:g} to {CONFIG.pid_kp * 0.6:.0f}" in over.text
    (steady,) = _with_step(10, -20, 0.2)
    assert f"raise PID_KI from {CONFIG.pid_ki:g} to {CONFIG.pid_ki * 2:.0f}" in steady.text
    (slow,) = _with_step(0, -2, 1.0)
    assert f"raise PID_KP from {CONFIG.pid_kp:g} to {CONFIG.pid_kp * 2:.0f}" in slow.text


def test_should_abort_at_the_first_sign_of_a_fault() -> None:
    guard = analysis.guard_duty_for(0.2, CONFIG)
    assert guard < CONFIG.pwm_max
    sound = run(0, 0.2).samples
    assert not any(analysis.should_abort(sound[: i + 1], 0, 0.2, guard) for i in range(len(sound)))
    for bad in (run(0, 0.2, gain=-1), run(0, 0.2, counting=1)):
        stops = [
            i
            for i in range(len(bad.samples))
            if analysis.should_abort(bad.samples[: i + 1], 0, 0.2, guard)
        ]
        assert stops and stops[0] <= 3, stops
    # No counts anywhere: it is the duty guard that stops it.
    dead = run(0, 0.2, gain=0, duty=guard + 1).samples
    assert analysis.should_abort(dead, 0, 0.2, guard)
    assert not analysis.should_abort(run(0, 0.2, gain=0, duty=guard - 1).samples, 0, 0.2, guard)


def test_the_guard_keeps_an_unplugged_wheel_under_its_cap() -> None:
    """Every wheel's first run is at PROBE_MPS, where the most duty the guard lets through
    turns a motor at the top of its rating no faster than the cap plus its margin."""
    cap_mps = analysis.MAX_SPEED_MPS * (1 + analysis.CAP_MARGIN)
    for speeds in ((0.1, 0.2, 0.3), (0.2,), (0.3, 0.05)):
        first = analysis.run_speeds(speeds)[0]
        assert first <= analysis.PROBE_MPS and set(speeds) <= set(analysis.run_speeds(speeds))
        assert analysis.worst_speed_mps(analysis.guard_duty_for(first, CONFIG), CONFIG) <= cap_mps
    # And the guard still lets a sound wheel's step through: the firmware's own step duty.
    for target in (0.1, 0.3):
        assert analysis.guard_duty_for(target, CONFIG) > (CONFIG.pid_kf + CONFIG.pid_kp) * target


@pytest.mark.parametrize(
    ("answer", "seen"),
    [
        ("lf\n", Seen.LEFT_FORWARD),
        ("left backward", Seen.LEFT_BACKWARD),
        (" R F ", Seen.RIGHT_FORWARD),
        ("right back", Seen.RIGHT_BACKWARD),
        ("n", Seen.NOTHING),
        ("none", Seen.NOTHING),
        ("", None),
        ("up", None),
        ("left sideways", None),
    ],
)
def test_parse_seen(answer: str, seen: Seen | None) -> None:
    assert diagnosis.parse_seen(answer) == seen


def test_floor_measurement() -> None:
    # The configured ticks over half a metre: the wheels really give twice TICKS_PER_M.
    ticks = round(CONFIG.ticks_per_m)
    result = diagnosis.floor_ticks_per_m((ticks, -ticks), 0.5)
    assert result.mean_ticks_per_m == pytest.approx(2 * ticks)
    (fault,) = diagnosis.floor_faults(result, CONFIG)
    assert f"change TICKS_PER_M from {CONFIG.ticks_per_m:g} to {2 * ticks}" in fault.text
    near = diagnosis.floor_ticks_per_m((ticks, round(ticks * 1.01)), 1.0)
    assert diagnosis.floor_faults(near, CONFIG) == []
    with pytest.raises(analysis.BringupError):
        diagnosis.floor_ticks_per_m((1, 1), 0.0)


def test_parameters_are_validated_by_name() -> None:
    assert bringup_params.parse_private_args(["_port:=/dev/x", "_quick:=true", "__name:=st"]) == {
        "port": "/dev/x",
        "quick": True,
    }
    good = bringup_params.read_params(["_port:=/dev/x"])
    assert good.speeds_mps == (0.1, 0.2, 0.3) and good.floor_distance_m == 0.0
    assert (
        bringup_params.read_params(["_quick:=true"]).speeds_mps == bringup_params.QUICK_SPEEDS_MPS
    )
    for args, name in [
        (["_speeds_mps:=[0.5]"], "~speeds_mps"),
        (["_run_s:=10"], "~run_s"),
        (["_floor_distance_m:=-1"], "~floor_distance_m"),
        (["_ask:=maybe"], "~ask"),
        (["_baud:=fast"], "~baud"),
        (["_prot:=/dev/x"], "~prot"),
        (["port"], "_name:=value"),
    ]:
        with pytest.raises(bringup_params.SelftestError, match=name):
            bringup_params.read_params(args)


def test_an_absent_port_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(
        bringup_params.SelftestError, match="does not exist: is the board plugged in"
    ):
        bringup_params.open_port(str(tmp_path / "ttyACM9"), 57600)

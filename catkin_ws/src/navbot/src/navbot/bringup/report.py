"""What the self-test prints of each wheel and plots of its step response."""

from __future__ import annotations

from collections.abc import Sequence

from navbot.bringup import analysis, diagnosis
from navbot.bringup.analysis import FirmwareConfig, Segment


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


def describe_wheel(report: diagnosis.WheelReport, config: FirmwareConfig) -> list[str]:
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
    segments: Sequence[Segment], reports: Sequence[diagnosis.WheelReport], path: str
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

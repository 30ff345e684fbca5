"""Top-down trajectory plot of one run (matplotlib Agg, no display needed)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from person_following.sim.scene import Camera

from .metrics import Metrics, NodeFrame, TruthFrame

COLOURS = {"woman_blue": "tab:blue", "woman_red": "tab:red", "man_grey": "0.45"}
ROBOT_COLOUR = "black"
TICK_PERIOD_S = 5.0  # time marks along the paths
FOV_EVERY_S = 5.0  # the camera's field of view drawn this often
FOV_LENGTH_M = 1.2
# Where the safety check cut the command (someone in the path): the robot's position then.
SAFETY_MARKS = {
    "slow": ("o", "tab:orange", "slowed: someone in its path"),
    "stop": ("x", "tab:red", "stopped: someone at personal space"),
    "back": ("v", "tab:purple", "backed away: someone inside personal space"),
}


def plot_run(
    truth: Sequence[TruthFrame],
    metrics: Metrics,
    camera: Camera,
    out: Path,
    nodes: Sequence[NodeFrame] = (),
) -> Path:
    """Write the robot's and every person's path, top down (x forward, y left), to ``out``;
    where the node slowed or stopped for someone (``nodes``' safety) is marked on the
    robot's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6), dpi=100)
    t0 = truth[0].t_s
    ids = sorted({p.id for f in truth for p in f.people})
    for pid in ids:
        track = [(f.t_s, p) for f in truth for p in f.people if p.id == pid]
        name = track[0][1].name
        xs = [p.x_m for _, p in track]
        ys = [p.y_m for _, p in track]
        label = f"{name} (target)" if track[0][1].target else name
        colour = COLOURS.get(name, "tab:green")
        ax.plot(xs, ys, "-", color=colour, lw=2.5 if track[0][1].target else 1.5, label=label)
        ax.plot(xs[0], ys[0], "o", color=colour)
        ax.plot(xs[-1], ys[-1], "s", color=colour)
        if track[0][1].target:
            _ticks(ax, [t - t0 for t, _ in track], xs, ys, colour)
    rx = [f.robot.x_m for f in truth]
    ry = [f.robot.y_m for f in truth]
    ax.plot(rx, ry, "-", color=ROBOT_COLOUR, lw=2, label="robot (from wheel speeds)")
    ax.plot(rx[0], ry[0], "o", color=ROBOT_COLOUR)
    _ticks(ax, [f.t_s - t0 for f in truth], rx, ry, ROBOT_COLOUR)
    _safety_marks(ax, truth, nodes)
    half = math.atan2(camera.cx_px, camera.focal_length_px)
    next_fov = 0.0
    for f in truth:
        if f.t_s - t0 + 1e-9 < next_fov:
            continue
        next_fov += FOV_EVERY_S
        for side in (-1, 1):
            a = f.robot.yaw_rad + side * half
            ax.plot(
                [f.robot.x_m, f.robot.x_m + FOV_LENGTH_M * math.cos(a)],
                [f.robot.y_m, f.robot.y_m + FOV_LENGTH_M * math.sin(a)],
                ":",
                color=ROBOT_COLOUR,
                lw=0.8,
            )
    rmse = "n/a" if metrics.distance_rmse_m is None else f"{metrics.distance_rmse_m:.2f} m"
    ax.set_title(
        f"{metrics.scenario} / {metrics.controller}: in view {metrics.in_view_fraction:.1%}, "
        f"RMSE {rmse}, min {metrics.min_distance_target_m:.2f} m, "
        f"wrong {metrics.wrong_person_frames}, min to anyone {metrics.min_distance_any_m:.2f} m",
        fontsize=10,
    )
    ax.set_xlabel("x (m, robot's start heading)")
    ax.set_ylabel("y (m, left)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def _ticks(ax, ts: list[float], xs: list[float], ys: list[float], colour: str) -> None:  # noqa: ANN001
    """Small time labels every TICK_PERIOD_S, so the two paths can be read against time."""
    next_t = 0.0
    for t, x, y in zip(ts, xs, ys, strict=True):
        if t + 1e-9 >= next_t:
            ax.plot(x, y, ".", color=colour, ms=6)
            ax.annotate(
                f"{t:.0f}s",
                (x, y),
                fontsize=7,
                color=colour,
                xytext=(3, 3),
                textcoords="offset points",
            )
            next_t += TICK_PERIOD_S


def _safety_marks(ax, truth: Sequence[TruthFrame], nodes: Sequence[NodeFrame]) -> None:  # noqa: ANN001
    import bisect

    times = [f.t_s for f in truth]
    for kind, (marker, colour, label) in SAFETY_MARKS.items():
        xs, ys = [], []
        for n in nodes:
            if n.safety != kind:
                continue
            i = min(bisect.bisect_left(times, n.t_s), len(truth) - 1)
            xs.append(truth[i].robot.x_m)
            ys.append(truth[i].robot.y_m)
        if xs:
            ax.plot(xs, ys, marker, color=colour, ms=5, mew=1.2, ls="none", label=label, zorder=5)

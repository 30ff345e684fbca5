"""Top-down trajectory plot of one run (matplotlib Agg, no display needed)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from ..scene import Camera
from .metrics import Metrics, TruthFrame

COLOURS = {"woman_blue": "tab:blue", "woman_red": "tab:red", "man_grey": "0.45"}
ROBOT_COLOUR = "black"
TICK_PERIOD_S = 5.0  # time marks along the paths
FOV_EVERY_S = 5.0  # the camera's field of view drawn this often
FOV_LENGTH_M = 1.2


def plot_run(truth: Sequence[TruthFrame], metrics: Metrics, camera: Camera, out: Path) -> Path:
    """Write the robot's and every person's path, top down (x forward, y left), to ``out``."""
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
        f"wrong {metrics.wrong_person_frames}",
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

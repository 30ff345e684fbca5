"""What `make compare` writes: one Row per detector, the table of them (markdown) with what
it counts, and its plot. The measuring is compare.py's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

MIN_VISIBLE = 0.6  # a person counts where at least 60 % of her is visible


MATCH_IOU = 0.3  # as bags/check_bags.py counts a hit


THREADS = 2


@dataclass
class Row:
    """One detector's figures (see the module docstring)."""

    name: str
    backend: str = ""
    focal_length_px: float = float("nan")
    sweep_detected: str = ""
    sweep_worst_mean_error_m: float = float("nan")
    sweep_worst_frame_error_m: float = float("nan")
    sweep_mean_rel_error_pct: float = float("nan")
    recall_pct: float = float("nan")
    persons: int = 0
    fp_per_100_frames: float = float("nan")
    frames: int = 0
    close_found: str = ""
    close_width_spread_pct: float = float("nan")
    close_widened_kept_pct: float = float("nan")
    close_others_changed: str = ""
    sweep_pose_changed: str = ""
    ms_p50: float = float("nan")
    ms_p95: float = float("nan")
    per_distance: list[dict] = field(default_factory=list)
    recall_by_bag: dict[str, tuple[int, int]] = field(default_factory=dict)  # (found, people)


COLUMNS = (
    ("detector", "name", "{}"),
    ("sweep found", "sweep_detected", "{}"),
    ("worst mean err (m)", "sweep_worst_mean_error_m", "{:.3f}"),
    ("worst frame err (m)", "sweep_worst_frame_error_m", "{:.3f}"),
    ("mean rel err %", "sweep_mean_rel_error_pct", "{:.1f}"),
    ("recall %", "recall_pct", "{:.1f}"),
    ("FP / 100 frames", "fp_per_100_frames", "{:.2f}"),
    ("close-range found", "close_found", "{}"),
    ("pose width change %", "close_width_spread_pct", "{:.1f}"),
    ("widened boxes: width kept %", "close_widened_kept_pct", "{:.0f}"),
    ("other boxes changed", "close_others_changed", "{}"),
    ("sweep widths changed by keypoints", "sweep_pose_changed", "{}"),
    ("ms p50", "ms_p50", "{:.1f}"),
    ("ms p95", "ms_p95", "{:.1f}"),
)


def _recall_cell(counts: tuple[int, int] | None) -> str:
    if not counts or not counts[1]:
        return "-"
    return f"{100.0 * counts[0] / counts[1]:.1f} ({counts[0]}/{counts[1]})"


def markdown(rows: list[Row]) -> str:
    lines = ["| " + " | ".join(c for c, _, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        lines.append("| " + " | ".join(f.format(getattr(r, a)) for _, a, f in COLUMNS) + " |")
    persons, frames = rows[0].persons, rows[0].frames
    lines += [
        "",
        f"Recall over {persons} people at least {MIN_VISIBLE:.0%} visible in {frames} bag "
        f"frames (IoU >= {MATCH_IOU}); FP = detections matching nobody. Sweep: Eq. 5 on the "
        "widest box's width, each detector calibrated on its own box in bags/calibration/ "
        "(+silhouette: on the silhouette's width in that box, calibrated on it too). "
        "Pose width change: the largest max/min - 1 of one person's width between "
        "two poses at one distance in the close-range set (the box's; with +pose, "
        "posewidth's from the box and the keypoints; +silhouette, the silhouette's). "
        "Widened boxes: people whose arms or "
        "held object widen the box (set.yaml, by eye): the width used as % of the box "
        "(lower = more of the arms taken out); other boxes changed: how many of the rest "
        "the width used differs from the box for; sweep widths changed: of the sweep's "
        "frames (one target standing neutral, posewidth learning as the node would), "
        "how many the keypoints change, and by how much at most. "
        f"ms: detect() alone, {THREADS} threads, 640x480 (+pose, +silhouette: with the "
        "pose network in the widest box). The +pose sweep takes the widest box's width "
        "(the node's _pose_width:=true would change the widths counted above).",
        "",
        "Backends: " + "; ".join(f"{r.name} = `{r.backend}`" for r in rows) + ".",
        "",
        f"Recall % per bag (found / people at least {MIN_VISIBLE:.0%} visible):",
        "",
        "| bag | " + " | ".join(r.name for r in rows) + " |",
        "|" + "---|" * (len(rows) + 1),
        *(
            f"| {bag} | " + " | ".join(_recall_cell(r.recall_by_bag.get(bag)) for r in rows) + " |"
            for bag in rows[0].recall_by_bag
        ),
    ]
    return "\n".join(lines)


def plot(rows: list[Row], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    ax = axes[0]
    for r in rows:
        actual = [d["actual_m"] for d in r.per_distance]
        err = [d["estimated_m"] - d["actual_m"] for d in r.per_distance]
        ax.plot(actual, err, "o-", ms=3, label=r.name)
    ax.axhspan(-0.05, 0.05, color="green", alpha=0.1, label="target +-0.05 m")
    ax.set(xlabel="actual distance (m)", ylabel="mean error (m)", title="distance_sweep")
    ax.set_ylim(-0.5, 0.5)
    ax.legend(fontsize=7)
    names = [r.name for r in rows]
    axes[1].bar(names, [r.recall_pct for r in rows], color="tab:blue")
    axes[1].set(ylabel="recall % (bags)", ylim=(0, 100), title="people found")
    for i, r in enumerate(rows):
        axes[1].text(i, 2, f"FP {r.fp_per_100_frames:.1f}/100", ha="center", fontsize=7)
    axes[2].bar(names, [r.ms_p50 for r in rows], color="tab:orange")
    axes[2].set(ylabel="ms per frame (p50)", title=f"detect(), {THREADS} threads")
    for ax in axes[1:]:
        ax.tick_params(axis="x", labelsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)

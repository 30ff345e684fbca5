#!/usr/bin/env python3
"""`make report`: the paper's experiments (section 3) regenerated from the bags.

- Table 2 and Figures 7, 8, 9 from bags/distance_sweep.bag: detection confidence,
  estimated against actual distance, error and accuracy, 0.9 to 3.3 m, for the
  node's default detector and, beside it, the paper's YOLO (cv2.dnn), each with its
  own calibration. The estimate is the paper's: Eq. 5 on the widest box of each frame.
- Figure 10 from bags/regions.bag: the command in each region (Table 1), beside the
  command Table 1 gives for the true region and distance; the report fails (exit 1) where
  the command the robot gives most in a row is not that one. Ranged as the node ranges with
  the camera's height calibrated (the bags' rig: 1.4 m, level), and, for comparison, by
  the width alone (the paper's Eq. 5), which is not checked.
- Per-frame time of the node's pipeline (detect, track, control) on every bag.
- Following the chosen person (person_following.tools.evaluate) on the multi-person bags.

ROS-free and deterministic: the bags are read with rosbags and each frame goes
through the same Pipeline the node runs. Writes results/report/ and prints the
tables (Markdown).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from person_following import params  # noqa: E402
from person_following.control.regions import RegionController  # noqa: E402
from person_following.detection import Detector, make_detector  # noqa: E402
from person_following.detection.keypoints import PoseLandmarker  # noqa: E402
from person_following.io.bagio import read_frames  # noqa: E402
from person_following.ranging.posewidth import SilhouetteWidth  # noqa: E402
from person_following.tools import evaluate
from person_following.tools.ranging import floor_mark_calibration

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
TRACKING_BAGS = [
    "crossing_front",
    "crossing_behind",
    "occlusion",
    "reenter",
    "distractor_middle",
    "lookalike",
]
# The paper's published summary of its Table 2 (0.9-3.3 m): worst error 0.10 m,
# every reading above 95 % accurate.
PAPER_WORST_ERROR_M = 0.10
PAPER_MIN_ACCURACY_PCT = 95.0


def paper_params(p: dict) -> dict:
    """The paper's per-frame choice and command: widest box, region controller."""
    return dict(p, controller="region", target_policy="nearest")


def paper_yolo_params(p: dict) -> dict:
    """The paper's detector too: the darknet YOLO in cv2.dnn, with its own calibration."""
    return dict(paper_params(p), detector="yolo", backend="opencv")


def paper_pipeline(p: dict, detector: Detector):  # noqa: ANN201
    q = paper_params(p)
    return params.pipeline(q, detector, params.calibration(q))


def sweep(p: dict, detector: Detector, silhouette: bool = False) -> dict[str, list[dict]]:
    """Per actual distance: detection rate, confidence and Eq. 5 estimates (``p``'s
    calibration, the paper's choice of the widest box), as rows under "box"; with
    ``silhouette`` also, from the same detections, Eq. 5 on her silhouette's width in that
    box (the node's default width for its target, each frame on its own) under
    "silhouette"."""
    pipe = paper_pipeline(p, detector)
    cal = params.calibration(p)
    width = SilhouetteWidth(PoseLandmarker(), cal.silhouette_per_box) if silhouette else None
    kinds = ("box", "silhouette") if silhouette else ("box",)
    rows: dict[float, dict] = defaultdict(
        lambda: {"frames": 0, "scores": [], **{kind: [] for kind in kinds}}
    )
    for frame in read_frames(BAGS / "distance_sweep.bag"):
        actual = round(frame.truth["people"][0]["distance_m"], 2)
        row = rows[actual]
        row["frames"] += 1
        result = pipe.process(frame.frame_bgr, frame.stamp_ns / 1e9)
        if result.target is not None:
            row["scores"].append(result.target.detection.score)
            row["box"].append(result.target.distance_m)
            if width is not None:
                width.reset()
                box = result.target.detection.box_tlwh
                row["silhouette"].append(cal.distance_m(width.width_px(frame.frame_bgr, box)))
    return {kind: [_sweep_row(a, rows[a], rows[a][kind]) for a in sorted(rows)] for kind in kinds}


def _sweep_row(actual: float, row: dict, estimates: list[float]) -> dict:
    est = statistics.mean(estimates) if estimates else float("nan")
    return {
        "actual_m": actual,
        "frames": row["frames"],
        "detected": len(estimates),
        "score": statistics.mean(row["scores"]) if row["scores"] else float("nan"),
        "score_min": min(row["scores"], default=float("nan")),
        "estimated_m": est,
        "error_m": abs(est - actual),
        "worst_error_m": max((abs(e - actual) for e in estimates), default=float("nan")),
        "accuracy_pct": 100.0 * (1 - abs(est - actual) / actual),
    }


def regions(
    p: dict, detector: Detector, ground: bool = True
) -> tuple[dict[str, dict[str, int]], dict[str, str]]:
    """Commands given per true region (the paper's Figure 10), paper policy, and the one
    Table 1 gives for the truth of each row (its box centre and distance). ``ground``: the
    camera's height calibrated (floor_mark_calibration), else the width alone."""
    q = paper_params(p)
    cal = params.calibration(q)
    pipe = params.pipeline(q, detector, floor_mark_calibration(cal) if ground else cal)
    table1 = RegionController(params.region_config(q, cal.image_width_px))
    table: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    expected: dict[str, str] = {}
    for frame in read_frames(BAGS / "regions.bag"):
        people = [q for q in frame.truth["people"] if q["visible"] > 0]
        key = f"{people[0]['region']} at {people[0]['distance_m']:.1f} m" if people else "nobody"
        if people:
            x, _, w, _ = people[0]["box_tlwh"]
            want = table1.command(x + w / 2.0, people[0]["distance_m"]).label
        else:
            want = "stop"
        expected.setdefault(key, want)
        table[key][pipe.process(frame.frame_bgr, frame.stamp_ns / 1e9).command.label] += 1
    return table, expected


def figure10_rows(
    table: dict[str, dict[str, int]], expected: dict[str, str], labels: list[str]
) -> tuple[list[list], list[str]]:
    """Table rows (person, expected, counts..., ok) and the rows whose most frequent
    command is not the expected one."""
    rows, wrong = [], []
    for key in sorted(table):
        given = max(table[key], key=table[key].get)
        ok = given == expected[key]
        if not ok:
            wrong.append(f"{key}: Table 1 says {expected[key]}, the robot gives {given}")
        counts = [table[key].get(c, 0) for c in labels]
        rows.append([key, expected[key], *counts, "yes" if ok else "**NO**"])
    return rows, wrong


def latency(p: dict, detector: Detector) -> dict[str, dict[str, float]]:
    """Per-stage milliseconds of the node's default pipeline over every bag's frames."""
    stages: dict[str, list[float]] = defaultdict(list)
    for bag in sorted(BAGS.glob("*.bag")):
        pipe = params.pipeline(p, detector, params.calibration(p))
        for frame in read_frames(bag):
            result = pipe.process(frame.frame_bgr, frame.stamp_ns / 1e9)
            for k, v in result.stage_ms.items():
                stages[k].append(v)
            stages["total"].append(sum(result.stage_ms.values()))
    return {
        k: {"p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, 95)), "n": len(v)}
        for k, v in stages.items()
    }


def plot_sweep(
    runs: dict[str, list[dict]], out: Path, same_boxes: frozenset[str] = frozenset()
) -> list[Path]:
    """Figures 7-9 with one series per detector (``runs``: label -> sweep rows);
    ``same_boxes``: labels whose detections (so confidences) another series already has."""
    paths = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, rows in runs.items():
        if name in same_boxes:
            continue
        actual = [r["actual_m"] for r in rows]
        ax.plot(actual, [r["score"] for r in rows], "o-", label=f"{name} mean")
        ax.plot(actual, [r["score_min"] for r in rows], "v--", label=f"{name} lowest", alpha=0.6)
    ax.axhline(0.4, color="grey", lw=0.8, ls=":", label="threshold 0.4")
    ax.set(
        xlabel="actual distance (m)",
        ylabel="detection confidence",
        ylim=(0, 1.02),
        title="Fig. 7: confidence against distance",
    )
    ax.legend(loc="lower left")
    paths.append(out / "fig7_confidence.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5, 4.5))
    ax.plot([0.8, 3.4], [0.8, 3.4], color="grey", lw=0.8, label="ideal")
    for name, rows in runs.items():
        actual = [r["actual_m"] for r in rows]
        ax.plot(actual, [r["estimated_m"] for r in rows], "o", label=f"{name} (mean)")
    ax.set(
        xlabel="actual distance (m)",
        ylabel="estimated distance d* (m)",
        title="Fig. 8: estimated against actual",
    )
    ax.legend()
    paths.append(out / "fig8_estimated_vs_actual.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax1 = plt.subplots(figsize=(6, 3.5))
    bar_w = 0.16 / max(1, len(runs))
    for i, (name, rows) in enumerate(runs.items()):
        actual = np.array([r["actual_m"] for r in rows]) + (i - (len(runs) - 1) / 2) * bar_w
        ax1.bar(actual, [r["error_m"] for r in rows], width=bar_w, label=f"{name}: error of mean")
        ax1.plot(actual, [r["worst_error_m"] for r in rows], "x", label=f"{name}: worst frame")
    ax1.axhline(PAPER_WORST_ERROR_M, color="red", lw=0.8, ls="--", label="paper's worst")
    ax1.set(xlabel="actual distance (m)", ylabel="error (m)", title="Fig. 9: distance error")
    ax1.legend(loc="upper left")
    paths.append(out / "fig9_error.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def md_table(header: list[str], rows: list[list]) -> str:
    def cell(v: object) -> str:
        return f"{v:.2f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=str(ROOT / "results/report"))
    ap.add_argument(
        "--sweep-only", action="store_true", help="Table 2 and Figures 7-9 only (~1 min)"
    )
    args = ap.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    p = params.resolve({})
    params.validate(p)
    sections = []
    # One model each: the paper's (detector at confidence 0.4) and the node's (tracking's
    # low threshold); every part below runs on one of these two.
    paper_detector = make_detector(params.detector_config(paper_params(p)))
    yolo_detector = make_detector(params.detector_config(paper_yolo_params(p)))
    detector = make_detector(params.detector_config(p))

    print("[report] distance sweep (Table 2, Fig. 7-9) ...", file=sys.stderr, flush=True)
    runs = sweep(p, paper_detector, silhouette=True)
    rows, sil_rows = runs["box"], runs["silhouette"]
    yolo_rows = sweep(paper_yolo_params(p), yolo_detector)["box"]
    name = p["detector"]
    sil_name = f"{name}, by her silhouette"
    table2 = md_table(
        [
            "actual (m)",
            f"{name}: detected",
            "confidence",
            "estimated (m)",
            "error (m)",
            "worst frame (m)",
            "accuracy %",
            "silhouette: estimated (m)",
            "error (m)",
            "worst frame (m)",
            "paper's YOLO: estimated (m)",
            "error (m)",
            "worst frame (m)",
        ],
        [
            [
                r["actual_m"],
                f"{r['detected']}/{r['frames']}",
                r["score"],
                r["estimated_m"],
                r["error_m"],
                r["worst_error_m"],
                f"{r['accuracy_pct']:.1f}",
                s["estimated_m"],
                s["error_m"],
                s["worst_error_m"],
                y["estimated_m"],
                y["error_m"],
                y["worst_error_m"],
            ]
            for r, s, y in zip(rows, sil_rows, yolo_rows, strict=True)
        ],
    )
    summary = " ".join(
        f"{label}: worst single-frame error {max(r['worst_error_m'] for r in rs):.2f} m, "
        f"worst error of a distance's mean {max(r['error_m'] for r in rs):.2f} m, "
        f"lowest accuracy {min(r['accuracy_pct'] for r in rs):.1f} %."
        for label, rs in (
            (f"{name} (box)", rows),
            (sil_name, sil_rows),
            ("The paper's YOLO", yolo_rows),
        )
    )
    summary += (
        f" (The paper: worst error {PAPER_WORST_ERROR_M:.2f} m, every reading above "
        f"{PAPER_MIN_ACCURACY_PCT:.0f} %.)"
    )
    sections.append(f"## Table 2: estimated against actual distance\n\n{table2}\n\n{summary}")
    figures = plot_sweep(
        {name: rows, sil_name: sil_rows, "paper's YOLO": yolo_rows}, out, frozenset({sil_name})
    )
    if args.sweep_only:
        return finish(out, sections, figures)

    print("[report] regions (Fig. 10) ...", file=sys.stderr, flush=True)
    labels = ["left", "right", "forward", "backward", "stop"]
    header = ["person", "Table 1 says", *labels, "as expected"]
    rows, wrong = figure10_rows(*regions(p, paper_detector, ground=True), labels)
    width_rows, width_wrong = figure10_rows(*regions(p, paper_detector, ground=False), labels)
    sections.append(
        "## Figure 10: the command per region (paper policy, Table 1)\n\n"
        "Ranged by the feet row where the feet are in view (the camera's height calibrated: "
        "the bags' rig, 1.4 m, level) and the calibration's width:\n\n"
        + md_table(header, rows)
        + "\n\nBy the width alone (the paper's Eq. 5; not checked): "
        + ("; ".join(width_wrong) or "every row as expected")
        + ".\n\n"
        + md_table(header, width_rows)
    )
    if wrong:
        for line in wrong:
            print(f"[report] FIGURE 10 WRONG: {line}", file=sys.stderr, flush=True)
        finish(out, sections, figures)
        print("[report] failed: Figure 10 differs from Table 1 (above)", file=sys.stderr)
        return 1

    print("[report] per-frame time on every bag ...", file=sys.stderr, flush=True)
    lat = latency(p, detector)
    sections.append(
        f"## Per-frame time of the node's pipeline ({detector.backend}, all bags)\n\n"
        + md_table(
            ["stage", "p50 ms", "p95 ms", "frames"],
            [[k, v["p50"], v["p95"], v["n"]] for k, v in lat.items()],
        )
    )

    print("[report] following the chosen person ...", file=sys.stderr, flush=True)
    for select in (False, True):
        scores = [
            evaluate.evaluate_bag(BAGS / f"{b}.bag", detector, select=select) for b in TRACKING_BAGS
        ]
        how = "operator ~select on the target" if select else "default auto-lock"
        sections.append(
            f"## Following one person ({how})\n\n```\n" + evaluate.format_table(scores) + "\n```"
        )

    return finish(out, sections, figures)


def finish(out: Path, sections: list[str], figures: list[Path]) -> int:
    text = "# Experiments report\n\nRegenerate with `make report`.\n\n" + "\n\n".join(sections)
    (out / "report.md").write_text(text + "\n")
    print(text)
    for path in [*figures, out / "report.md"]:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

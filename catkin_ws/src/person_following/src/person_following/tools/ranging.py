"""`make ranging`: how far off the target's distance is, per person and distance, on the bags
where people of different widths walk between 1.5 and 6 m (the issue "ranging"'s targets).

Each bag runs through the node's default pipeline (params.pipeline, ROS-free, frame stamps
as recorded), twice: with the shipped calibration (the width alone: Eq. 5 with the
calibrated person's width) and with the bags' camera height added (bag_camera_calibration:
the feet row's range and each track's learned width). The bag's target is picked as an
operator would (Pipeline.select, the page's click) on the first frame she is tracked, so
she is followed, and ranged as the target, from 6 m on (auto-lock would wait until ~4 m).
The error of a frame is the target's published distance against the bag's ground truth,
in % of the truth; "feet seen" rows keep only the frames after the first one ranged by
the target's feet.

    python -m person_following.tools.ranging [--bags walk walk_in_wide ...]
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml

from person_following import params
from person_following.boxes import iou_tlwh
from person_following.detection import make_detector
from person_following.io.bagio import read_frames
from person_following.ranging.distance import Calibration
from person_following.ranging.learned import GROUND

ROOT = Path(__file__).resolve().parents[6]
BAGS = ROOT / "bags"
DEFAULT_BAGS = (
    "walk",
    "walk_in_wide",
    "walk_in_man",
    "walk_far_narrow",
    "partly_hidden",
    "hold_up",
)
BINS_M = ((1.5, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 6.01))
# The targets: once the feet were seen, median <= 2 % and p95 <= 5 % at every
# distance; feet in view, median <= 2 %.
TARGET_MEDIAN_PCT = 2.0
TARGET_P95_PCT = 5.0
MIN_IOU = 0.3  # the target's box must be the true person's to count
# Held up: the target's cut-out holding something up (hold_up.bag), and without it.
HELD_UP = {"man_ball": "man_grey"}
TARGET_HELD_UP_PCT = 5.0  # the issue's: the distance moves by less than this, never farther


class Row(NamedTuple):
    true_m: float
    error_pct: float  # signed, of the truth
    cue: str
    feet_seen: bool  # her feet ranged her in this frame or before
    name: str  # the ground truth's person (HELD_UP: whether she holds something up)
    distance_m: float


def bag_camera_calibration(cal: Calibration) -> Calibration:
    """``cal`` with the bags' camera height (bags/people/people.yaml), in the units of its
    own focal length: on a level camera the feet row's range is f * h / (row - c_y), so
    only f * h matters, and Eq. 4's f is the box's, not the lens' (what ``calibrate
    --floor-mark-row ROW --floor-mark-distance D`` measures on the bags)."""
    camera = yaml.safe_load((BAGS / "people" / "people.yaml").read_text())["camera"]
    f_h = camera["focal_length_px"] * camera["height_m"]
    return replace(cal, camera_height_m=f_h / cal.focal_length_px, camera_pitch_deg=0.0)


def whose(box_tlwh, people: list[dict]) -> dict | None:  # noqa: ANN001
    """The ground-truth person a box is of: the best IoU, at least MIN_IOU."""
    best = max(
        (q for q in people if q.get("box_tlwh")),
        key=lambda q: iou_tlwh(box_tlwh, q["box_tlwh"]),
        default=None,
    )
    if best is None or iou_tlwh(box_tlwh, best["box_tlwh"]) < MIN_IOU:
        return None
    return best


def errors(bag: Path, p: dict, detector, cal: Calibration) -> list[Row]:  # noqa: ANN001
    """One Row per frame that follows the true target. Where the robot follows someone else
    (auto-lock took a nearer person first) and she is tracked, the operator picks her (as a
    click on the page)."""
    pipe = params.pipeline(p, detector, cal)
    rows, seen = [], False
    for frame in read_frames(bag):
        result = pipe.process(frame.frame_bgr, frame.stamp_ns / 1e9)
        people = frame.truth["people"]
        followed = whose(result.target.detection.box_tlwh, people) if result.target else None
        if followed is None or not followed["target"]:
            mine = [
                q
                for q in result.people
                if (whose(q.detection.box_tlwh, people) or {}).get("target")
            ]
            if mine and mine[0].track_id >= 0:
                pipe.select(mine[0].track_id)  # from the next frame on
            continue
        seen = seen or result.target.range_cue == GROUND
        true_m = followed["distance_m"]
        rows.append(
            Row(
                true_m,
                100.0 * (result.target.distance_m / true_m - 1.0),
                result.target.range_cue,
                seen,
                followed["name"],
                result.target.distance_m,
            )
        )
    return rows


def held_up(rows: list[Row]) -> str | None:
    """How far holding something up moves the distance: each held-up frame against the
    median of the frames without it at the same true distance (the bag stands her still
    for both), beside how far those frames themselves lie from the same medians (a frame's
    own noise: "never farther" is read against their farthest); None if the rows have no
    held-up frames."""
    held = [r for r in rows if r.name in HELD_UP]
    if not held:
        return None
    # (her name, true m) -> the frames without it there: their median and distances.
    plain = {}
    for name, true_m in {(r.name, r.true_m) for r in held}:
        ds = [q.distance_m for q in rows if q.name == HELD_UP[name] and q.true_m == true_m]
        if ds:
            plain[name, true_m] = statistics.median(ds), ds
    moved = [
        100.0 * (r.distance_m / plain[r.name, r.true_m][0] - 1.0)
        for r in held
        if (r.name, r.true_m) in plain
    ]
    plain_off = [100.0 * (d / median - 1.0) for median, ds in plain.values() for d in ds]
    if not moved:
        return None
    return (
        f"held up: {len(moved)} frames move the distance by median "
        f"{statistics.median(moved):+.1f} %, "
        f"{min(moved):+.1f} % at the nearest, {max(moved):+.1f} % at the farthest "
        f"(target: within {TARGET_HELD_UP_PCT:g} %, never farther); the {len(plain_off)} "
        f"frames without it lie {min(plain_off):+.1f} to {max(plain_off):+.1f} % from the "
        "same medians"
    )


def summary(errs: list[float]) -> str:
    if not errs:
        return "- | - | 0"
    a = np.abs(errs)
    return f"{np.median(a):.1f} | {np.percentile(a, 95):.1f} | {len(errs)}"


def table(name: str, rows: list[Row]) -> list[str]:
    out = []
    for lo, hi in BINS_M:
        inside = [r for r in rows if lo <= r.true_m < hi]
        if not inside:
            continue
        signed = statistics.median(r.error_pct for r in inside)
        seen = [r.error_pct for r in inside if r.feet_seen]
        feet = [r.error_pct for r in inside if r.cue == GROUND]
        out.append(
            f"| {name} | {lo:.1f}-{min(hi, 6.0):.1f} | {summary([r.error_pct for r in inside])} | "
            f"{signed:+.1f} | {summary(seen)} | {summary(feet)} |"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bags", nargs="+", default=list(DEFAULT_BAGS))
    args = ap.parse_args(argv)
    p = params.resolve({})
    params.validate(p)
    detector = make_detector(params.detector_config(p))
    shipped = params.calibration(p)
    header = (
        "| bag | true m | all: median % | p95 % | frames | signed median % | "
        "feet seen: median % | p95 % | frames | feet in view: median % | p95 % | frames |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    for label, cal in (
        ("width alone (the shipped calibration)", shipped),
        (
            "feet row + learned width (the bags' camera height added)",
            bag_camera_calibration(shipped),
        ),
    ):
        lines, notes = [], []
        for name in args.bags:
            rows = errors(BAGS / f"{name}.bag", p, detector, cal)
            lines += table(name, rows)
            note = held_up(rows)
            if note:
                notes.append(f"- {name}, {note}")
        print(f"\n### {label}\n\n{header}\n" + "\n".join(lines), flush=True)
        if notes:
            print("\n" + "\n".join(notes), flush=True)
    print(
        f"\nTargets: once the feet were seen, median <= {TARGET_MEDIAN_PCT:g} % and p95 <= "
        f"{TARGET_P95_PCT:g} % at every distance; feet in view, median <= {TARGET_MEDIAN_PCT:g} %."
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

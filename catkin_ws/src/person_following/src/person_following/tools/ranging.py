"""`make ranging`: how far off the target's distance is, per person and distance, on the bags
where people of different widths walk between 1.5 and 6 m (the issue "ranging"'s targets).

Each bag runs through the node's default pipeline (params.pipeline, ROS-free, frame stamps
as recorded), twice: with the shipped calibration (the width alone: Eq. 5 with the
calibrated person's width) and with the bags' camera height added (bag_camera_calibration:
the feet row's range and each track's learned width). The error of a frame is the target's
published distance against the bag's ground truth, in % of the truth; "feet seen" rows keep
only the frames after the first one ranged by the target's feet.

    python -m person_following.tools.ranging [--bags walk walk_in_wide ...]
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import replace
from pathlib import Path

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
DEFAULT_BAGS = ("walk", "walk_in_wide", "walk_in_man")
BINS_M = ((1.5, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 6.01))
# The targets: once the feet were seen, median <= 2 % and p95 <= 5 % at every
# distance; feet in view, median <= 2 %.
TARGET_MEDIAN_PCT = 2.0
TARGET_P95_PCT = 5.0
MIN_IOU = 0.3  # the target's box must be the true person's to count


def bag_camera_calibration(cal: Calibration) -> Calibration:
    """``cal`` with the bags' camera height (bags/people/people.yaml), in the units of its
    own focal length: on a level camera the feet row's range is f * h / (row - c_y), so
    only f * h matters, and Eq. 4's f is the box's, not the lens' (what ``calibrate
    --floor-mark-row ROW --floor-mark-distance D`` measures on the bags)."""
    camera = yaml.safe_load((BAGS / "people" / "people.yaml").read_text())["camera"]
    f_h = camera["focal_length_px"] * camera["height_m"]
    return replace(cal, camera_height_m=f_h / cal.focal_length_px, camera_pitch_deg=0.0)


def errors(bag: Path, p: dict, detector, cal: Calibration) -> list[tuple[float, float, str, bool]]:  # noqa: ANN001
    """(true distance m, signed error %, range cue, feet seen before) per frame that
    follows the true target."""
    pipe = params.pipeline(p, detector, cal)
    rows, seen = [], False
    for frame in read_frames(bag):
        result = pipe.process(frame.frame_bgr, frame.stamp_ns / 1e9)
        her = [q for q in frame.truth["people"] if q["target"] and q.get("box_tlwh")]
        if result.target is None or not her:
            continue
        if iou_tlwh(result.target.detection.box_tlwh, her[0]["box_tlwh"]) < MIN_IOU:
            continue
        seen = seen or result.target.range_cue == GROUND
        true_m = her[0]["distance_m"]
        rows.append(
            (
                true_m,
                100.0 * (result.target.distance_m / true_m - 1.0),
                result.target.range_cue,
                seen,
            )
        )
    return rows


def summary(errs: list[float]) -> str:
    if not errs:
        return "- | - | 0"
    a = np.abs(errs)
    return f"{np.median(a):.1f} | {np.percentile(a, 95):.1f} | {len(errs)}"


def table(name: str, rows: list[tuple[float, float, str, bool]]) -> list[str]:
    out = []
    for lo, hi in BINS_M:
        inside = [r for r in rows if lo <= r[0] < hi]
        if not inside:
            continue
        signed = statistics.median(r[1] for r in inside)
        seen = [r[1] for r in inside if r[3]]
        feet = [r[1] for r in inside if r[2] == GROUND]
        out.append(
            f"| {name} | {lo:.1f}-{min(hi, 6.0):.1f} | {summary([r[1] for r in inside])} | "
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
        lines = []
        for name in args.bags:
            lines += table(name, errors(BAGS / f"{name}.bag", p, detector, cal))
        print(f"\n### {label}\n\n{header}\n" + "\n".join(lines), flush=True)
    print(
        f"\nTargets: once the feet were seen, median <= {TARGET_MEDIAN_PCT:g} % and p95 <= "
        f"{TARGET_P95_PCT:g} % at every distance; feet in view, median <= {TARGET_MEDIAN_PCT:g} %."
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

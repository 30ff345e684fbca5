"""`make ranging`: how far off the target's distance is, per person and distance, on the bags
where people of different widths walk between 1.5 and 6 m.

Each bag runs through the node's default pipeline (params.pipeline, ROS-free, frame stamps
as recorded), three times: with the shipped calibration (the width alone: Eq. 5 with the
calibrated person's width); with the bags' lens and mount added (floor_mark_calibration: the
feet row's range and each track's learned width), as a floor mark at the true row measures
them; and with the lens as README step 5's `calibrate --ground` measures it on
bags/calibration/ground/ (readme_calibration), which must range within 1 % of the floor
mark. The bag's target is picked as an operator would (Pipeline.select, the page's click)
on the first frame she is tracked, so she is followed, and ranged as the target, from 6 m
on; on AUTO_LOCKED bags the node's default auto-lock takes her (at ~3.5 m), and her width
is learned from the frames there are.
The error of a frame is the target's published distance against the bag's ground truth,
in % of the truth; "feet seen" rows keep only the frames after the first one ranged by
the target's feet.

    python -m person_following.tools.ranging [--bags walk walk_in_wide ...]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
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
from person_following.ranging.ground import GroundCamera
from person_following.ranging.learned import GROUND
from person_following.tools import cli

ROOT = Path(__file__).resolve().parents[6]
BAGS = ROOT / "bags"
DEFAULT_BAGS = (
    "walk",
    "walk_in_wide",
    "walk_in_man",
    "walk_far_narrow",
    "partly_hidden",
    "hold_up",
    "dark_shoes",
    "walk_in_locked",
)
# Bags whose target the node's default auto-lock takes (at ~3.5 m), not the operator.
AUTO_LOCKED = ("walk_in_locked",)
BINS_M = ((1.5, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 6.01))
# The targets: once the feet were seen, median <= 2 % and p95 <= 5 % at every
# distance; feet in view, median <= 2 %.
TARGET_MEDIAN_PCT = 2.0
TARGET_P95_PCT = 5.0
MIN_IOU = 0.3  # the target's box must be the true person's to count
# Held up: the target's cut-out holding something up (hold_up.bag), and without it.
HELD_UP = {"man_ball": "man_grey"}
TARGET_HELD_UP_PCT = 5.0  # the distance moves by less than this, never farther
GROUND_DISTANCE_M = 3.3  # the man in bags/calibration/ground/ (make_bags.GROUND_REFERENCE_*)
GROUND_WIDTH_M = 0.455  # his width as README step 5 gives it
TARGET_README_PCT = 1.0  # README's calibration ranges within this of a floor mark's
TARGET_FAR_PCT = 5.0  # no frame reads the target farther than this (the unsafe side)
# The paper's mode (its controller, the widest box of each frame; the personal-space stop,
# which holds the robot at 1.1 m whatever Table 1 says, off) on the paper's set-up: a man
# holding something up before his chin at ~1.1 m from the first frame, the shipped
# calibration (the paper's reference frames at 1.143 m).
PAPER_MODE = {"controller": "region", "target_policy": "nearest", "personal_space_m": 0.0}
PAPER_BAG = "hold_up_near"


class Row(NamedTuple):
    true_m: float
    error_pct: float  # signed, of the truth
    cue: str
    feet_seen: bool  # her feet ranged her in this frame or before
    name: str  # the ground truth's person (HELD_UP: whether she holds something up)
    distance_m: float
    frame: tuple[str, int] = ("", 0)  # (bag, stamp ns): the same frame in another run


def floor_mark_calibration(cal: Calibration) -> Calibration:
    """``cal`` with the bags' camera (bags/people/people.yaml) as the ground plane's: the lens
    a floor mark at the true row measures (``calibrate --floor-mark-row``), on the mount."""
    camera = yaml.safe_load((BAGS / "people" / "people.yaml").read_text())["camera"]
    lens = GroundCamera(
        camera["focal_length_px"], camera["height_px"] / 2.0, camera["height_m"], 0.0
    )
    return replace(cal, lens_focal_length_px=lens.focal_length_px, ground=lens)


def readme_calibration(cal: Calibration, out_dir: Path) -> Calibration:
    """The calibration README step 5 makes (``calibrate --silhouette --ground --distance 3.3
    --width 0.455`` on the man standing 3.3 m away in bags/calibration/ground/: Eq. 4's f, the
    silhouette per box and the lens), on the bags' mount; ``cal`` (the shipped one) gives the
    image's size only."""
    frames = sorted(str(p) for p in (BAGS / "calibration" / "ground").glob("*.jpg"))
    out = out_dir / "readme_calibration.yaml"
    argv = [
        "--silhouette", "--ground", "--distance", f"{GROUND_DISTANCE_M}",
        "--width", f"{GROUND_WIDTH_M}", "-o", str(out),
    ]  # fmt: skip
    if cli._run(cli.calibrate, [*argv, *frames]) != 0:
        raise SystemExit("make ranging: calibrate --ground failed on bags/calibration/ground/")
    readme = Calibration.load(out)
    ground = replace(
        floor_mark_calibration(cal).ground, focal_length_px=readme.lens_focal_length_px
    )
    return replace(readme, ground=ground)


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
    click on the page), except on AUTO_LOCKED bags."""
    pick = bag.stem not in AUTO_LOCKED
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
            if pick and mine and mine[0].track_id >= 0:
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
                (bag.stem, frame.stamp_ns),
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


def table1(region: str, distance_m: float) -> str:
    """The paper's Table 1: the command for a person in ``region`` at ``distance_m``."""
    if region in ("left", "right"):
        return region
    return "backward" if distance_m <= 1.0 else "forward" if distance_m <= 5.0 else "stop"


def paper_mode(bag: Path, cal: Calibration) -> str:
    """The paper's mode on ``bag``: how far what he holds up moves the distance (held_up),
    the farthest frame, and the frames whose command is not Table 1's for where he truly is."""
    p = params.resolve(PAPER_MODE)
    params.validate(p)
    pipe = params.pipeline(p, make_detector(params.detector_config(p)), cal)
    rows, wrong, frames = [], [], 0
    for frame in read_frames(bag):
        frames += 1
        result = pipe.process(frame.frame_bgr, frame.stamp_ns / 1e9)
        truth = next(q for q in frame.truth["people"] if q["target"])
        expected = table1(truth["region"], truth["distance_m"])
        if result.command.label != expected:
            wrong.append(f"{result.command.label} (held up: {truth['name'] in HELD_UP})")
        followed = whose(result.target.detection.box_tlwh, [truth]) if result.target else None
        if followed is None:
            continue
        true_m = truth["distance_m"]
        error_pct = 100.0 * (result.target.distance_m / true_m - 1.0)
        rows.append(
            Row(true_m, error_pct, result.target.range_cue, False, truth["name"],
                result.target.distance_m)
        )  # fmt: skip
    note = held_up(rows) or "nothing held up was ranged"
    farthest = max((r.error_pct for r in rows), default=float("nan"))
    return (
        f"{bag.stem} in the paper's mode ({', '.join(f'_{k}:={v}' for k, v in PAPER_MODE.items())}"
        f", the shipped calibration): {note}; farthest frame {farthest:+.1f} % of the truth; "
        f"{len(wrong)} of {frames} frames' command not Table 1's"
        + (f" ({', '.join(sorted(set(wrong)))})" if wrong else "")
    )


def readme_against_floor(
    readme: Calibration, floor: Calibration, readme_rows: list[Row], floor_rows: list[Row]
) -> str:
    """How far README step 5's calibration ranges from a floor mark's: its lens, and the
    target's distance in each frame both runs follow her in."""
    f_readme, f_floor = readme.ground.focal_length_px, floor.ground.focal_length_px
    by_frame = {r.frame: r for r in floor_rows}
    moved = [
        100.0 * (a.distance_m / by_frame[a.frame].distance_m - 1.0)
        for a in readme_rows
        if a.frame in by_frame
    ]
    # Once her feet were seen in both runs: before, each ranges her by its own calibrated
    # person's width (the README's is a man's, the shipped one a woman's).
    seen = [
        100.0 * (a.distance_m / by_frame[a.frame].distance_m - 1.0)
        for a in readme_rows
        if a.frame in by_frame and a.feet_seen and by_frame[a.frame].feet_seen
    ]

    def spread(values: list[float]) -> str:
        if not values:
            return "no frames"
        worst = max(values, key=abs)
        median = statistics.median(values)
        return f"{len(values)} frames, median {median:+.2f} %, at most {worst:+.2f} %"

    return (
        f"README's calibration: lens_focal_length_px {f_readme:.1f} against the floor mark's "
        f"{f_floor:.1f} ({100.0 * (f_readme / f_floor - 1.0):+.2f} %); the target's distance "
        f"against the floor mark's, once her feet were seen: {spread(seen)} (target: within "
        f"{TARGET_README_PCT:g} %); in every frame: {spread(moved)}"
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
    with tempfile.TemporaryDirectory() as tmp:
        readme = readme_calibration(shipped, Path(tmp))
    floor = floor_mark_calibration(shipped)
    runs = {}
    for key, label, cal in (
        ("width", "width alone (the shipped calibration)", shipped),
        ("floor", "feet row + learned width (the bags' lens, as a floor mark measures it)", floor),
        ("readme", "feet row + learned width (the lens README step 5 measures)", readme),
    ):
        lines, notes, worst, runs[key] = [], [], [], []
        for name in args.bags:
            rows = errors(BAGS / f"{name}.bag", p, detector, cal)
            runs[key] += rows
            lines += table(name, rows)
            note = held_up(rows)
            if note:
                notes.append(f"- {name}, {note}")
            if rows:
                seen = [r.error_pct for r in rows if r.feet_seen]
                after = f" ({max(seen):+.1f} once the feet were seen)" if seen else ""
                worst.append(f"{name} {max(r.error_pct for r in rows):+.1f}{after}")
        print(f"\n### {label}\n\n{header}\n" + "\n".join(lines), flush=True)
        if notes:
            print("\n" + "\n".join(notes), flush=True)
        print(
            f"\n- farthest frame, % of the truth (target: at most +{TARGET_FAR_PCT:g} %): "
            + ", ".join(worst),
            flush=True,
        )
    print("\n" + readme_against_floor(readme, floor, runs["readme"], runs["floor"]))
    print("\n" + paper_mode(BAGS / f"{PAPER_BAG}.bag", shipped), flush=True)
    print(
        f"\nTargets: once the feet were seen, median <= {TARGET_MEDIAN_PCT:g} % and p95 <= "
        f"{TARGET_P95_PCT:g} % at every distance; feet in view, median <= {TARGET_MEDIAN_PCT:g} %."
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

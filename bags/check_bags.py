"""Run the real YOLO detector over the bags and report how it does against the truth.

    python bags/check_bags.py             # calibration, the sweep table, every bag's summary
    python bags/check_bags.py --sweep-only

1. Calibration (paper Eq. 4): f = a*d/h on bags/calibration/*.jpg, with a = median YOLO
   box width, d = 1.143 m, h = the target's width_m from people/people.yaml; compared with
   the renderer's true focal length.
2. distance_sweep.bag (paper Table 2): per distance, the detection rate of the target, the
   mean score, and the distance d* = w*f/Bx (Eq. 5) with the recovered f, and its error.
3. Every bag: how often YOLO finds the target when at least half of it is visible.
"""

from __future__ import annotations

import argparse
import statistics
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import yaml
from person_following.boxes import iou_tlwh
from person_following.detection import Detection, Detector, make_detector
from person_following.io.bagio import read_frames
from person_following.ranging.distance import distance_m, focal_length_px

HERE = Path(__file__).resolve().parent
MATCH_IOU = 0.3  # a detection counts as the person if its box overlaps the truth this much
MIN_VISIBLE = 0.5


def read_bag(path: Path) -> list[tuple[np.ndarray, dict]]:
    """(BGR frame, ground-truth dict) pairs in order, matched by stamp."""
    frames = list(read_frames(path))
    if any(f.truth is None for f in frames):
        raise SystemExit(f"{path.name}: image and ground-truth stamps differ")
    return [(f.frame_bgr, f.truth) for f in frames]


def match(dets: list[Detection], box_tlwh: list | None) -> Detection | None:
    """The detection that best overlaps ``box_tlwh`` (>= MATCH_IOU), if any."""
    if box_tlwh is None:
        return None
    scored = [(iou_tlwh(d.box_tlwh, box_tlwh), d) for d in dets]
    best = max(scored, key=lambda s: s[0], default=(0.0, None))
    return best[1] if best[0] >= MATCH_IOU else None


def target_of(truth: dict) -> dict | None:
    return next((p for p in truth["people"] if p["target"]), None)


def calibrate(detector: Detector, people: dict) -> float:
    target = people["people"][people["target"]]
    widths = []
    for path in sorted((HERE / "calibration").glob("*.jpg")):
        dets = detector.detect(cv2.imread(str(path)))
        widths.append(dets[0].box_tlwh[2] if dets else None)
        print(
            f"  {path.name}: "
            + (
                f"Bx = {dets[0].box_tlwh[2]} px, score {dets[0].score:.2f}"
                if dets
                else "no person found"
            )
        )
    found = [w for w in widths if w is not None]
    if not found:
        raise SystemExit("calibration: YOLO found nobody in the reference frames")
    a_px = statistics.median(found)
    f_px = focal_length_px(a_px, people["reference_distance_m"], target["width_m"])
    true_f = people["camera"]["focal_length_px"]
    print(
        f"  f = a*d/h = {a_px} * {people['reference_distance_m']} / {target['width_m']} "
        f"= {f_px:.1f} px; true {true_f:.1f} px ({100 * (f_px - true_f) / true_f:+.2f} %)"
    )
    return f_px


def sweep_table(detector: Detector, f_px: float, width_m: float) -> None:
    rows: dict[float, list] = defaultdict(list)
    for frame, truth in read_bag(HERE / "distance_sweep.bag"):
        person = target_of(truth)
        rows[person["distance_m"]].append(match(detector.detect(frame), person["box_tlwh"]))
    print("| true d (m) | detected | mean score | mean Bx (px) | d* (m) | error (m) | error % |")
    print("|---|---|---|---|---|---|---|")
    errors = []
    for d_true in sorted(rows):
        hits = [m for m in rows[d_true] if m is not None]
        if not hits:
            print(f"| {d_true:.1f} | 0/{len(rows[d_true])} | - | - | - | - | - |")
            continue
        bx = statistics.mean(h.box_tlwh[2] for h in hits)
        d_est = statistics.mean(distance_m(h.box_tlwh[2], f_px, width_m) for h in hits)
        errors.append(abs(d_est - d_true))
        print(
            f"| {d_true:.1f} | {len(hits)}/{len(rows[d_true])} | "
            f"{statistics.mean(h.score for h in hits):.2f} | {bx:.1f} | {d_est:.3f} | "
            f"{d_est - d_true:+.3f} | {100 * (d_est - d_true) / d_true:+.1f} |"
        )
    if errors:
        print(f"mean |error| {statistics.mean(errors):.3f} m over {len(errors)} distances")


def bag_summary(detector: Detector, path: Path) -> None:
    seen = found = empty_fp = empty = 0
    for frame, truth in read_bag(path):
        dets = detector.detect(frame)
        if not truth["people"]:
            empty += 1
            empty_fp += bool(dets)
        person = target_of(truth)
        if person is not None and person["visible"] >= MIN_VISIBLE:
            seen += 1
            found += match(dets, person["box_tlwh"]) is not None
    line = f"  {path.name}: target found in {found}/{seen} frames where >= half visible"
    if empty:
        line += f"; {empty_fp}/{empty} empty frames with a (false) detection"
    print(line)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep-only", action="store_true")
    args = parser.parse_args()
    people = yaml.safe_load((HERE / "people" / "people.yaml").read_text())
    detector = make_detector()
    print("calibration:")
    f_px = calibrate(detector, people)
    print("\ndistance_sweep.bag:")
    sweep_table(detector, f_px, people["people"][people["target"]]["width_m"])
    if not args.sweep_only:
        print("\nall bags:")
        for path in sorted(HERE.glob("*.bag")):
            bag_summary(detector, path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

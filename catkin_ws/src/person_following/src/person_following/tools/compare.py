"""`make compare`: every detector on the same frames, against the paper's YOLO.

    python -m person_following.tools.compare [--detectors yolo,ssdlite,...] [-o results/compare]

Per detector (each at the node's ~confidence and ~nms, 2 threads):
  * calibration: f = a*d/h (paper Eq. 4) with a = the median of its own widest box
    on bags/calibration/ (the target at 1.143 m), h = the target's width_m; every
    detector draws its own box, so each is calibrated with it, as a user would;
  * distance_sweep: Eq. 5 on the widest box of each frame, 0.9 to 3.3 m: the worst
    error of a distance's mean, the worst single frame, the mean relative error;
  * recall and false positives on every bag with ground truth: a person at least
    MIN_VISIBLE visible counts as found when a detection overlaps its box by
    IoU >= MATCH_IOU (one-to-one); a detection matching no person (at any visibility)
    is a false positive;
  * the real close-range set (tests/data/closerange, real photos): people found, and
    how much one person's width changes between two poses at one distance
    (max/min - 1; lower is steadier), and how much of the box the width keeps where
    arms or a held object widen it (and for how many others it changes at all);
    "+pose" rows take the width from posewidth (the box and MediaPipe's keypoints),
    "+silhouette" rows from the person mask of the same network's pass (the
    BodyKeypoints.silhouette_width_px), calibrated and swept on that width;
  * ms per frame: detect() on the sweep's frames, median and p95.

Writes compare.md (a Markdown table) and compare.png into the output folder and,
with --docs, the PNG into docs/. Nothing here is used by the node: it reads the
detectors and the bags, never the other way round.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import yaml

from person_following import params
from person_following.boxes import iou_tlwh
from person_following.detection import (
    Detection,
    Detector,
    DetectorConfig,
    DetectorError,
    make_detector,
)
from person_following.detection.keypoints import PoseLandmarker
from person_following.io.bagio import read_frames
from person_following.ranging.distance import Calibration, CalibrationError, focal_length_px
from person_following.ranging.posewidth import PoseWidthState, pose_width_px
from person_following.tools.compare_report import (
    MATCH_IOU,
    MIN_VISIBLE,
    THREADS,
    Row,
    markdown,
    plot,
)

ROOT = Path(__file__).resolve().parents[6]
BAGS = ROOT / "bags"
CLOSE_RANGE = ROOT / "tests" / "data" / "closerange"
REFERENCE_DISTANCE_M = 1.143

# name -> how it differs from the node's detector parameters. "yolo" is the paper's.
VARIANTS: dict[str, dict] = {
    "yolo": {"detector": "yolo", "backend": "opencv", "input_size_px": 416},
    "yolo-320": {"detector": "yolo", "backend": "opencv", "input_size_px": 320},
    "ssdlite": {"detector": "ssdlite", "extra": {"second_pass": "none"}},  # colour pass alone
    "ssdlite+grey": {"detector": "ssdlite", "extra": {"second_pass": "grey"}},  # the old default
    "ssdlite+zoom": {"detector": "ssdlite", "extra": {"second_pass": "zoom"}},  # the default
    "ssdlite+tiles": {"detector": "ssdlite", "extra": {"second_pass": "tiles"}},
    "hog": {"detector": "hog"},
    # the default detector, and MediaPipe's keypoints in the target's box for the width
    "ssdlite+zoom+pose": {"detector": "ssdlite", "extra": {"second_pass": "zoom"}},
    # ... and the person mask of that same pass for the width (the node's default)
    "ssdlite+zoom+silhouette": {"detector": "ssdlite", "extra": {"second_pass": "zoom"}},
}
# The variants that run the pose network in the target's box, and the width they range by.
KEYPOINT_VARIANTS = {"ssdlite+zoom+pose": "pose", "ssdlite+zoom+silhouette": "silhouette"}


class CompareError(RuntimeError):
    """Missing bags or calibration frames; the message says which."""


def detector_config(name: str, p: dict) -> DetectorConfig:
    if name not in VARIANTS:
        raise CompareError(f"unknown detector {name!r}; known: {', '.join(VARIANTS)}")
    base = params.detector_config(dict(p, target_policy="nearest"))  # at ~confidence
    return replace(base, threads=THREADS, **VARIANTS[name])


def widest(dets: list[Detection]) -> Detection | None:
    return max(dets, key=lambda d: d.box_tlwh[2], default=None)


class KeypointsOnTarget:
    """A detector that also runs the pose landmarks in the widest (the target's) box of
    every frame, as the node would for its width: its detect() is timed with both."""

    def __init__(self, det: Detector, landmarker: PoseLandmarker, width: str = "pose") -> None:
        """width: "pose" (posewidth) or "silhouette" (the mask's width)."""
        self.det, self.landmarker, self.width = det, landmarker, width
        self.restart()

    def restart(self) -> None:
        """A new target: what posewidth learned is forgotten, the counts start over."""
        self.state = PoseWidthState()
        self.frames = self.changed = 0
        self.worst_change = 0.0  # the largest |width / box - 1| seen

    @property
    def backend(self) -> str:
        return f"{self.det.backend} + {self.landmarker.backend} {self.width} in the target's box"

    def detect(self, frame_bgr: np.ndarray) -> list[Detection]:
        found = self.det.detect(frame_bgr)
        target = widest(found)
        if target is not None:
            kp = self.landmarker.keypoints(frame_bgr, target.box_tlwh)
            if self.width == "pose":  # how often, and how far, it moves off the box
                box_w = target.box_tlwh[2]
                width = pose_width_px(target.box_tlwh, kp, self.state, frame_bgr.shape[1])
                self.frames += 1
                self.changed += width != box_w
                self.worst_change = max(self.worst_change, abs(width / box_w - 1.0))
        return found


def width_used_px(
    det: Detector, frame_bgr: np.ndarray, box_tlwh: tuple[int, int, int, int]
) -> float:
    """The width Eq. 5 gets for one found person: the box's; with keypoints posewidth's on
    this one view (a fresh state: the priors, not a learned ratio, decide); or the
    silhouette's (the box's where the mask has no row)."""
    if not isinstance(det, KeypointsOnTarget):
        return float(box_tlwh[2])
    kp = det.landmarker.keypoints(frame_bgr, box_tlwh)
    if det.width == "silhouette":
        return kp.silhouette_width_px if math.isfinite(kp.silhouette_width_px) else box_tlwh[2]
    return pose_width_px(box_tlwh, kp, PoseWidthState(), frame_bgr.shape[1])


def calibrate(det: Detector, width_m: float) -> Calibration:
    widths = []
    paths = sorted((BAGS / "calibration").glob("*.jpg"))
    if not paths:
        raise CompareError(f"no calibration frames in {BAGS / 'calibration'}")
    for path in paths:
        frame = cv2.imread(str(path))
        best = widest(det.detect(frame))
        if best is not None:
            widths.append(width_used_px(det, frame, best.box_tlwh))
    if not widths:
        raise CompareError(f"{det.backend} finds nobody in the calibration frames")
    try:
        f_px = focal_length_px(statistics.median(widths), REFERENCE_DISTANCE_M, width_m)
        return Calibration(f_px, width_m, REFERENCE_DISTANCE_M)
    except CalibrationError as exc:
        raise CompareError(str(exc)) from None


def sweep(det: Detector, cal: Calibration | None, row: Row, times_ms: list[float]) -> None:
    """Eq. 5 on each sweep frame's widest box, by the width the detector's row uses
    (``cal`` None: only found and timed)."""
    per: dict[float, list[float]] = {}
    frames = found = 0
    for frame in read_frames(BAGS / "distance_sweep.bag"):
        actual = round(frame.truth["people"][0]["distance_m"], 2)
        t0 = time.perf_counter()
        best = widest(det.detect(frame.frame_bgr))
        times_ms.append((time.perf_counter() - t0) * 1e3)
        frames += 1
        per.setdefault(actual, [])
        if best is not None:
            found += 1
            if cal is not None:
                per[actual].append(
                    cal.distance_m(width_used_px(det, frame.frame_bgr, best.box_tlwh))
                )
    if cal is None:
        row.sweep_detected = f"{found}/{frames}"
        return
    row.sweep_detected = f"{found}/{frames}"
    rel, worst_mean, worst_frame = [], 0.0, 0.0
    for actual, est in sorted(per.items()):
        if not est:
            worst_mean = worst_frame = float("inf")
            row.per_distance.append({"actual_m": actual, "estimated_m": float("nan")})
            continue
        mean = statistics.fmean(est)
        worst_mean = max(worst_mean, abs(mean - actual))
        worst_frame = max(worst_frame, *(abs(e - actual) for e in est))
        rel += [abs(e - actual) / actual for e in est]
        row.per_distance.append({"actual_m": actual, "estimated_m": mean})
    row.sweep_worst_mean_error_m = worst_mean
    row.sweep_worst_frame_error_m = worst_frame
    row.sweep_mean_rel_error_pct = 100.0 * statistics.fmean(rel) if rel else float("nan")


def match_people(dets: list[Detection], people: list[dict]) -> tuple[set[int], int]:
    """(indices of ``people`` found, detections matching nobody), greedy one-to-one by IoU."""
    pairs = sorted(
        (
            (iou_tlwh(d.box_tlwh, p["box_tlwh"]), i, j)
            for i, d in enumerate(dets)
            for j, p in enumerate(people)
            if p.get("box_tlwh")
        ),
        reverse=True,
    )
    used_d, found = set(), set()
    for iou, i, j in pairs:
        if iou >= MATCH_IOU and i not in used_d and j not in found:
            used_d.add(i)
            found.add(j)
    return found, len(dets) - len(used_d)


def recall(det: Detector, row: Row, bags: list[Path]) -> None:
    persons = hits = fps = frames = 0
    for bag in bags:
        before = (hits, persons)
        for frame in read_frames(bag):
            if frame.truth is None:
                continue
            people = [p for p in frame.truth["people"] if p.get("box_tlwh")]
            found, extra = match_people(det.detect(frame.frame_bgr), people)
            frames += 1
            fps += extra
            for j, p in enumerate(people):
                if p.get("visible", 1.0) >= MIN_VISIBLE:
                    persons += 1
                    hits += j in found
        row.recall_by_bag[bag.stem] = (hits - before[0], persons - before[1])
    row.persons, row.frames = persons, frames
    row.recall_pct = 100.0 * hits / persons if persons else float("nan")
    row.fp_per_100_frames = 100.0 * fps / frames if frames else float("nan")


def close_range(det: Detector, row: Row) -> None:
    """Found / annotated people on the real close-range set, and the width spread per series."""
    index = CLOSE_RANGE / "set.yaml"
    if not index.is_file():
        row.close_found = "n/a"
        return
    spec = yaml.safe_load(index.read_text())
    persons = hits = changed = others = 0
    series: dict[str, list[float]] = {}
    kept: list[float] = []
    for item in spec["images"]:
        img = cv2.imread(str(CLOSE_RANGE / item["file"]))
        if img is None:
            raise CompareError(f"{item['file']}: not a readable image")
        people = [{"box_tlwh": b} for b in item["people"]]
        dets = det.detect(img)
        found, _ = match_people(dets, people)
        persons += len(people)
        hits += len(found)
        names = item.get("series", [])
        for j, person in enumerate(people):
            box = person["box_tlwh"]
            best = max(dets, key=lambda d: iou_tlwh(d.box_tlwh, box), default=None)
            if j not in found or best is None:
                continue
            width = width_used_px(det, img, best.box_tlwh)
            if j < len(names):
                series.setdefault(names[j], []).append(width)
            if item.get("widened", [False] * len(people))[j]:
                kept.append(width / best.box_tlwh[2])
            else:
                others += 1
                changed += width != best.box_tlwh[2]
    row.close_found = f"{hits}/{persons}"
    row.close_widened_kept_pct = 100.0 * statistics.fmean(kept) if kept else float("nan")
    # A silhouette is never the box's width: only posewidth's changes say something.
    if not (isinstance(det, KeypointsOnTarget) and det.width == "silhouette"):
        row.close_others_changed = f"{changed}/{others}"
    # A person missed in one pose has no ratio: that counts as the worst.
    ratios = [max(w) / min(w) - 1.0 if len(w) >= 2 else float("inf") for w in series.values()]
    row.close_width_spread_pct = 100.0 * max(ratios) if ratios else float("nan")


def pose_figure(out: Path, tile_h_px: int = 170, columns: int = 6) -> None:
    """Every close-range person: the default detector's box (green), the keypoints the
    width uses (dots) and the width posewidth gives (red bar at the shoulders)."""
    det = make_detector(detector_config("ssdlite+zoom", params.resolve({})))
    landmarker = PoseLandmarker(threads=THREADS)
    spec = yaml.safe_load((CLOSE_RANGE / "set.yaml").read_text())
    tiles = []
    for item in spec["images"]:
        frame = cv2.imread(str(CLOSE_RANGE / item["file"]))
        dets = det.detect(frame)
        for box in item["people"]:
            best = max(dets, key=lambda d: iou_tlwh(d.box_tlwh, box), default=None)
            if best is None:
                continue
            x, y, w, h = best.box_tlwh
            kp = landmarker.keypoints(frame, best.box_tlwh)
            width = pose_width_px(best.box_tlwh, kp, PoseWidthState(), frame.shape[1])
            img = frame.copy()
            line_px = max(2, int(0.012 * max(w, h)))  # the same thickness in every tile
            cv2.rectangle(img, (x, y), (x + w, y + h), (0, 220, 0), line_px)
            for name, point in kp.points.items():
                if name.endswith(("shoulder", "hip", "elbow", "wrist")):
                    centre = (int(point.x_px), int(point.y_px))
                    cv2.circle(img, centre, 2 * line_px, (255, 160, 0), -1)
            sy = int((kp.points["left_shoulder"].y_px + kp.points["right_shoulder"].y_px) / 2)
            cx = x + w / 2
            cv2.line(
                img, (int(cx - width / 2), sy), (int(cx + width / 2), sy), (0, 0, 255), line_px
            )
            pad = int(0.1 * max(w, h))
            y0, x0 = max(0, y - pad), max(0, x - pad)
            crop = img[y0 : y + h + pad, x0 : x + w + pad]
            tile = cv2.resize(crop, (int(crop.shape[1] * tile_h_px / crop.shape[0]), tile_h_px))
            tile = cv2.copyMakeBorder(tile, 0, 22, 2, 2, cv2.BORDER_CONSTANT, value=(255,) * 3)
            label = f"{w}->{width:.0f}"  # px
            cv2.putText(tile, label, (3, tile_h_px + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0,) * 3)
            tiles.append(tile)
    rows = [tiles[i : i + columns] for i in range(0, len(tiles), columns)]
    width_px = max(sum(t.shape[1] for t in r) for r in rows)
    strips = []
    for r in rows:
        strip = np.hstack(r)
        fill = width_px - strip.shape[1]
        strips.append(
            cv2.copyMakeBorder(strip, 0, 0, 0, fill, cv2.BORDER_CONSTANT, value=(255,) * 3)
        )
    from PIL import Image  # matplotlib's dependency; a palette keeps the PNG small

    rgb = cv2.cvtColor(np.vstack(strips), cv2.COLOR_BGR2RGB)
    Image.fromarray(rgb).quantize(colors=96).save(out, optimize=True)


def keypoint_ms(threads: int, rounds: int = 5) -> tuple[float, float]:
    """(p50, p95) ms of one PoseLandmarker.keypoints call on the close-range set's boxes."""
    spec = yaml.safe_load((CLOSE_RANGE / "set.yaml").read_text())
    landmarker = PoseLandmarker(threads=threads)
    times = []
    for _ in range(rounds):
        for item in spec["images"]:
            frame = cv2.imread(str(CLOSE_RANGE / item["file"]))
            for box in item["people"]:
                t0 = time.perf_counter()
                landmarker.keypoints(frame, tuple(box))
                times.append((time.perf_counter() - t0) * 1e3)
    return float(np.percentile(times[3:], 50)), float(np.percentile(times[3:], 95))


def measure(name: str, p: dict, width_m: float, bags: list[Path]) -> Row:
    det = make_detector(detector_config(name, p))
    if name in KEYPOINT_VARIANTS:
        det = KeypointsOnTarget(det, PoseLandmarker(threads=THREADS), KEYPOINT_VARIANTS[name])
    row = Row(name, det.backend)
    try:
        cal = calibrate(det, width_m)
    except CompareError as exc:
        # No box to calibrate on, no distance: the rest is still measured.
        print(f"[compare] {name}: {exc}; no distance figures", file=sys.stderr)
        cal = None
    times: list[float] = []
    if cal is not None:
        row.focal_length_px = cal.focal_length_px
    if isinstance(det, KeypointsOnTarget):
        det.restart()  # count the sweep's frames alone
    sweep(det, cal, row, times)
    if isinstance(det, KeypointsOnTarget) and det.width == "pose":
        # The sweep's target stands neutral: the keypoints should leave her width alone.
        row.sweep_pose_changed = f"{det.changed}/{det.frames} (<= {100 * det.worst_change:.0f} %)"
        det.restart()
    row.ms_p50 = float(np.percentile(times[3:], 50))  # the first frames warm the caches
    row.ms_p95 = float(np.percentile(times[3:], 95))
    recall(det, row, bags)
    close_range(det, row)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="compare", description=__doc__.splitlines()[0])
    ap.add_argument("--detectors", default=",".join(VARIANTS), help="comma-separated")
    ap.add_argument("-o", "--output", type=Path, default=ROOT / "results" / "compare")
    ap.add_argument("--docs", type=Path, help="also write the plot here (docs/)")
    ap.add_argument(
        "--keypoints-ms", action="store_true", help="only time the pose keypoints (1, 2 threads)"
    )
    ap.add_argument(
        "--pose-figure", type=Path, help="only draw the close-range set's pose widths (a PNG)"
    )
    args = ap.parse_args(argv)
    if args.pose_figure:
        pose_figure(args.pose_figure)
        print(f"wrote {args.pose_figure}")
        return 0
    if args.keypoints_ms:
        for threads in (1, 2):
            p50, p95 = keypoint_ms(threads)
            print(f"keypoints in one box, {threads} thread(s): {p50:.1f} ms p50, {p95:.1f} ms p95")
        return 0
    try:
        p = params.resolve({})
        params.validate(p)
        people = yaml.safe_load((BAGS / "people" / "people.yaml").read_text())
        width_m = people["people"][people["target"]]["width_m"]
        bags = [b for b in sorted(BAGS.glob("*.bag")) if b.stem != "distance_sweep"]
        rows = []
        for name in args.detectors.split(","):
            print(f"[compare] {name} ...", file=sys.stderr, flush=True)
            rows.append(measure(name.strip(), p, width_m, bags))
    except (CompareError, DetectorError, params.ParamError, OSError) as exc:
        print(f"compare: {exc}", file=sys.stderr)
        return 2
    args.output.mkdir(parents=True, exist_ok=True)
    text = markdown(rows)
    (args.output / "compare.md").write_text(text + "\n")
    plot(rows, args.output / "compare.png")
    if args.docs:
        plot(rows, args.docs / "detector_comparison.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

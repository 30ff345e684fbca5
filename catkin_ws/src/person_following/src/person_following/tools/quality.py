"""Does a faster backend see what the reference sees? `bench --quality FRAMES...`.

Runs the reference detector (cv2.dnn at 416, the paper's) and each candidate
backend on the same frames and reports, per backend:
  * frames with a person found (must not be fewer than the reference's);
  * against the reference: detections matched one-to-one (IoU >= MATCH_IOU),
    missed and extra ones, and the largest / mean box-edge difference in px;
  * with ground truth (a bag's /ground_truth topic, JSON as bags/make_bags.py
    writes it): how often the target, when at least half visible, is found.

The last line is one JSON object, so scripts and tests can read it.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import replace

import numpy as np

from person_following import params
from person_following.boxes import iou_tlwh
from person_following.detection import Detection, Detector, DetectorConfig, make_detector
from person_following.tools.framesets import load_frames

MATCH_IOU = 0.5  # same person, same box (a different person overlaps far less)
TRUTH_IOU = 0.3  # as bags/check_bags.py counts a ground-truth hit
MIN_VISIBLE = 0.5
CANDIDATES = (
    ("onnxruntime", False),
    ("onnxruntime", True),
    ("onnxruntime-int8", False),
    ("onnxruntime-int8", True),
)


def match(ref: list[Detection], got: list[Detection], min_iou: float) -> list[tuple[int, int]]:
    """Greedy one-to-one pairs (i in ref, j in got), highest IoU first."""
    pairs = sorted(
        (
            (iou_tlwh(r.box_tlwh, g.box_tlwh), i, j)
            for i, r in enumerate(ref)
            for j, g in enumerate(got)
        ),
        reverse=True,
    )
    used_r, used_g, out = set(), set(), []
    for iou, i, j in pairs:
        if iou >= min_iou and i not in used_r and j not in used_g:
            used_r.add(i)
            used_g.add(j)
            out.append((i, j))
    return out


def edge_diff_px(a: tuple, b: tuple) -> float:
    """Largest difference of the four box edges, px."""
    ea = (a[0], a[1], a[0] + a[2], a[1] + a[3])
    eb = (b[0], b[1], b[0] + b[2], b[1] + b[3])
    return float(max(abs(x - y) for x, y in zip(ea, eb, strict=True)))


def _target_box(truth: dict | None) -> tuple | None:
    if not truth:
        return None
    for person in truth.get("people", []):
        if person.get("target") and person.get("visible", 1.0) >= MIN_VISIBLE:
            return tuple(person["box_tlwh"])
    return None


def evaluate(
    images: list[np.ndarray],
    truths: list[dict | None],
    ref_dets: list[list[Detection]],
    det: Detector,
) -> dict:
    """One candidate's row; ``ref_dets`` are the reference's detections per image."""
    frames_found = ref_found = matched = missed = extra = 0
    diffs: list[float] = []
    truth_frames = truth_hits = truth_hits_ref = 0
    for img, truth, r in zip(images, truths, ref_dets, strict=True):
        g = det.detect(img)
        ref_found += bool(r)
        frames_found += bool(g)
        pairs = match(r, g, MATCH_IOU)
        matched += len(pairs)
        missed += len(r) - len(pairs)
        extra += len(g) - len(pairs)
        diffs += [edge_diff_px(r[i].box_tlwh, g[j].box_tlwh) for i, j in pairs]
        box = _target_box(truth)
        if box is not None:
            truth_frames += 1
            truth_hits += any(iou_tlwh(d.box_tlwh, box) >= TRUTH_IOU for d in g)
            truth_hits_ref += any(iou_tlwh(d.box_tlwh, box) >= TRUTH_IOU for d in r)
    return {
        "backend": det.backend,
        "frames": len(images),
        "frames_with_person": frames_found,
        "ref_frames_with_person": ref_found,
        "matched": matched,
        "missed": missed,
        "extra": extra,
        "edge_diff_max_px": max(diffs, default=0.0),
        "edge_diff_mean_px": round(statistics.fmean(diffs), 2) if diffs else 0.0,
        "edge_diff_p95_px": float(np.percentile(diffs, 95)) if diffs else 0.0,
        "target_frames": truth_frames,
        "target_found": truth_hits,
        "ref_target_found": truth_hits_ref,
        "no_worse": frames_found >= ref_found and truth_hits >= truth_hits_ref,
    }


def compare_backends(paths: list[str], p: dict, candidates=CANDIDATES) -> int:  # noqa: ANN001
    """Print one row per candidate backend against the reference; last line JSON."""
    frames = load_frames(paths)
    images = [f.decode() for f in frames]
    truths = [f.truth for f in frames]
    base = params.detector_config(p)
    ref = make_detector(replace(base, detector="yolo", backend="opencv"))
    ref_dets = [ref.detect(img) for img in images]
    rows = []
    for backend, letterbox in candidates:
        cfg: DetectorConfig = replace(
            base, detector="yolo", backend=backend, extra={"letterbox": letterbox}
        )
        rows.append(evaluate(images, truths, ref_dets, make_detector(cfg)))
    print(f"== detection quality vs {ref.backend} on {len(images)} frames")
    print(
        f"  {'backend':<66}{'person':>7}{'ref':>6}{'miss':>6}{'extra':>6}"
        f"{'dmax':>6}{'dmean':>7}{'tgt':>6}{'ref':>6}"
    )
    for r in rows:
        print(
            f"  {r['backend']:<66}{r['frames_with_person']:>7}{r['ref_frames_with_person']:>6}"
            f"{r['missed']:>6}{r['extra']:>6}{r['edge_diff_max_px']:>6.0f}"
            f"{r['edge_diff_mean_px']:>7.2f}{r['target_found']:>6}{r['ref_target_found']:>6}"
        )
    print(
        "  person/ref = frames with a person (candidate/reference); miss/extra = detections vs "
        "the reference's; dmax/dmean = box edge difference px; tgt/ref = ground-truth target found"
    )
    print(json.dumps({"quality": rows}))
    return 0

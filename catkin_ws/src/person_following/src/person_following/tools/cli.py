"""`rosrun person_following calibrate` and `rosrun person_following estimate` (no master needed)."""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from dataclasses import replace
from pathlib import Path

import cv2

from person_following import params
from person_following.control.regions import RegionController
from person_following.detection import (
    DETECTORS,
    Detector,
    DetectorConfig,
    DetectorError,
    make_detector,
)
from person_following.pipeline import Pipeline
from person_following.ranging.distance import (
    PAPER_PERSON_WIDTH_M,
    PAPER_REFERENCE_DISTANCE_M,
    Calibration,
    CalibrationError,
    focal_length_px,
)


class CliError(RuntimeError):
    """A user error that ends the command with one clear line."""


def _add_model_args(ap: argparse.ArgumentParser) -> None:
    # Calibrate with the detector the node runs: each family draws its own box width.
    default = params.defaults()["detector"]
    ap.add_argument(
        "--detector", default=default, choices=DETECTORS, help=f"model family ({default})"
    )
    ap.add_argument("--model", default="", help="darknet .weights or .onnx (default: bundled)")
    ap.add_argument("--model-config", default="", help="darknet .cfg of --model")
    ap.add_argument("--input-size", type=int, default=416, help="network input px (416)")
    ap.add_argument("--confidence", type=float, default=0.4)
    ap.add_argument("--nms", type=float, default=0.3)


def _detector(args: argparse.Namespace) -> Detector:
    return make_detector(
        DetectorConfig(
            detector=args.detector,
            model=args.model,
            config=args.model_config,
            input_size_px=args.input_size,
            confidence=args.confidence,
            nms=args.nms,
        )
    )


def _read(path: str):  # noqa: ANN202 - numpy array
    frame = cv2.imread(path, cv2.IMREAD_COLOR)
    if frame is None:
        raise CliError(f"{path}: not a readable image")
    return frame


def _run(fn, argv: list[str] | None) -> int:  # noqa: ANN001
    try:
        return fn(argv)
    except (CliError, DetectorError, CalibrationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def calibrate(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="calibrate",
        description="Focal length f = a*d/h (paper Eq. 4) from reference images of a person "
        "of known width at a known distance; a = the median detector box width.",
    )
    ap.add_argument("images", nargs="+", help="reference images, one person in each")
    ap.add_argument(
        "--distance",
        type=float,
        default=PAPER_REFERENCE_DISTANCE_M,
        help="distance of the person in the reference images, m (1.143)",
    )
    ap.add_argument(
        "--width",
        type=float,
        default=PAPER_PERSON_WIDTH_M,
        help="the person's real width, m (0.406)",
    )
    ap.add_argument("-o", "--output", help="write the calibration YAML the node reads")
    ap.add_argument(
        "--silhouette",
        action="store_true",
        help="also measure the person's silhouette width (pose network mask) against the "
        "box, for people_and_distance _silhouette_width:=true",
    )
    _add_model_args(ap)
    args = ap.parse_args(argv)
    detector = _detector(args)
    landmarker = None
    if args.silhouette:
        from person_following.detection.keypoints import PoseLandmarker

        landmarker = PoseLandmarker()
    widths, silhouettes, size = [], [], None
    for path in args.images:
        frame = _read(path)
        found = detector.detect(frame)
        if not found:
            raise CliError(f"{path}: no person detected; use an image with one person in view")
        best = max(found, key=lambda d: d.box_tlwh[2])
        widths.append(best.box_tlwh[2])
        size = frame.shape[1], frame.shape[0]
        line = f"{path}: box width {best.box_tlwh[2]} px (score {best.score:.2f})"
        if landmarker is not None:
            silhouette = landmarker.keypoints(frame, best.box_tlwh).silhouette_width_px
            if not silhouette > 0:
                raise CliError(f"{path}: the pose network finds no silhouette in the box")
            silhouettes.append(silhouette)
            line += f", silhouette {silhouette:.1f} px"
        print(line)
    median_px = statistics.median(widths)
    f_px = focal_length_px(median_px, args.distance, args.width)
    ratio = statistics.median(silhouettes) / median_px if silhouettes else 0.0
    if args.output:
        Calibration(f_px, args.width, args.distance, size[0], size[1], ratio).save(
            Path(args.output), widths, silhouettes
        )
        print(f"wrote {args.output}")
    print(f"focal_length_px {f_px:.1f}" + (f", silhouette_per_box {ratio:.4f}" if ratio else ""))
    return 0


def estimate(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="estimate",
        description="Detect people, estimate their distance (Eq. 5) and the region command "
        "(Table 1); one JSON line per image, the person the robot would follow first.",
    )
    ap.add_argument("images", nargs="+")
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--calibration", help="calibration YAML written by calibrate")
    src.add_argument("--focal-length", type=float, help="focal length in px")
    ap.add_argument(
        "--width",
        type=float,
        default=None,
        help="person width, m (default: the calibration's, or 0.406)",
    )
    _add_model_args(ap)
    args = ap.parse_args(argv)
    if args.calibration:
        cal = Calibration.load(Path(args.calibration))
        if args.width:
            cal = replace(cal, person_width_m=args.width)
    else:
        cal = Calibration(args.focal_length, args.width or PAPER_PERSON_WIDTH_M)
    detector = _detector(args)
    defaults = params.defaults()
    for path in args.images:
        frame = _read(path)
        controller = RegionController(params.region_config(defaults, frame.shape[1]))
        result = Pipeline(detector, cal, controller).process(frame)
        persons = [
            p.as_json(controller.command(p.detection.center_x, p.distance_m)) for p in result.people
        ]
        print(json.dumps({"image": path, "persons": persons}), flush=True)
    return 0


def calibrate_main() -> int:
    return _run(calibrate, None)


def estimate_main() -> int:
    return _run(estimate, None)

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
from person_following.ranging.ground import feet_row_px, solve_height_m, solve_pitch_deg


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
    ground = ap.add_argument_group(
        "ground plane (range by the feet row; without these, by the width alone, as before)"
    )
    ground.add_argument(
        "--camera-height", type=float, default=None, help="lens above the floor, m (record it)"
    )
    ground.add_argument(
        "--camera-pitch", type=float, default=None, help="camera pitch, deg, down positive"
    )
    ground.add_argument(
        "--ground",
        action="store_true",
        help="measure from the reference images' feet rows (feet in view at --distance): the "
        "pitch if --camera-height is given, else the height at --camera-pitch (default level)",
    )
    ground.add_argument(
        "--floor-mark-row", type=float, default=None, help="image row (px) of a floor mark ..."
    )
    ground.add_argument(
        "--floor-mark-distance", type=float, default=None, help="... this far ahead, m"
    )
    _add_model_args(ap)
    args = ap.parse_args(argv)
    if (args.floor_mark_row is None) != (args.floor_mark_distance is None):
        raise CliError("--floor-mark-row and --floor-mark-distance go together")
    detector = _detector(args)
    landmarker = None
    if args.silhouette:
        from person_following.detection.keypoints import PoseLandmarker

        landmarker = PoseLandmarker()
    widths, silhouettes, feet_rows, size = [], [], [], None
    for path in args.images:
        frame = _read(path)
        found = detector.detect(frame)
        if not found:
            raise CliError(f"{path}: no person detected; use an image with one person in view")
        best = max(found, key=lambda d: d.box_tlwh[2])
        widths.append(best.box_tlwh[2])
        size = frame.shape[1], frame.shape[0]
        line = f"{path}: box width {best.box_tlwh[2]} px (score {best.score:.2f})"
        if args.ground:
            others = [d.box_tlwh for d in found if d is not best]
            row = feet_row_px(best.box_tlwh, frame.shape[0], others)
            if row is None:
                raise CliError(
                    f"{path}: the person's feet are not in view (box cut by the image's bottom "
                    "or hidden): --ground needs the whole person, or use --floor-mark-row"
                )
            feet_rows.append(row)
            line += f", feet row {row:.0f} px"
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
    height_m, pitch_deg = _camera_pose(args, f_px, size[1] / 2.0, feet_rows)
    cal = Calibration(f_px, args.width, args.distance, size[0], size[1], ratio, height_m, pitch_deg)
    if args.output:
        cal.save(Path(args.output), widths, silhouettes)
        print(f"wrote {args.output}")
    line = f"focal_length_px {f_px:.1f}" + (f", silhouette_per_box {ratio:.4f}" if ratio else "")
    if height_m is not None:
        line += f", camera_height_m {height_m:.3f}, camera_pitch_deg {pitch_deg:.2f}"
    print(line)
    return 0


def _camera_pose(
    args: argparse.Namespace, f_px: float, principal_row_px: float, feet_rows: list[float]
) -> tuple[float | None, float]:
    """(camera_height_m or None, camera_pitch_deg) as given or measured (ground.py's
    equation solved for the unknown one: the pitch if the height is given)."""
    if args.floor_mark_row is not None:
        rows, distance = [args.floor_mark_row], args.floor_mark_distance
    elif args.ground:
        rows, distance = feet_rows, args.distance
    else:
        if args.camera_height is None and args.camera_pitch is not None:
            raise CliError("--camera-pitch needs --camera-height (or --ground to measure it)")
        return args.camera_height, args.camera_pitch or 0.0
    if not (distance > 0):
        raise CliError(f"the floor distance must be > 0 m, got {distance}")
    row = statistics.median(rows)
    if args.camera_height is not None:
        if not args.camera_height > 0:
            raise CalibrationError(f"camera_height_m must be > 0, got {args.camera_height}")
        return args.camera_height, solve_pitch_deg(
            row, distance, f_px, principal_row_px, args.camera_height
        )
    pitch = args.camera_pitch or 0.0
    return solve_height_m(row, distance, f_px, principal_row_px, pitch), pitch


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

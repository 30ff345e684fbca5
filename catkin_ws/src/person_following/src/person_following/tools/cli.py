"""`rosrun person_following calibrate` and `rosrun person_following estimate` (no master needed)."""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from dataclasses import replace
from pathlib import Path

import cv2

from person_following import params
from person_following.control.regions import RegionController
from person_following.detection import (
    DETECTORS,
    Detection,
    Detector,
    DetectorError,
    make_detector,
)
from person_following.pipeline import Pipeline
from person_following.ranging.distance import (
    PAPER_PERSON_WIDTH_M,
    PAPER_REFERENCE_DISTANCE_M,
    Calibration,
    CalibrationError,
    check_camera,
    focal_length_px,
)
from person_following.ranging.ground import feet_row_px, solve_focal_length_px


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
    """The node's detector (its second look at far people included) with the CLI's model."""
    p = params.resolve(
        {
            "detector": args.detector,
            "model": args.model,
            "model_config": args.model_config,
            "input_size_px": args.input_size,
            "confidence": args.confidence,
            "nms": args.nms,
            "target_policy": "nearest",  # the threshold as given, not a track's low one
        }
    )
    return make_detector(params.detector_config(p))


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
    defaults = params.defaults()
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
        "ground plane: the lens's vertical focal length, for ranging by the feet row (not "
        "needed with a camera_info_url: its fy is the lens's)"
    )
    ground.add_argument(
        "--ground",
        action="store_true",
        help="measure it from the person's feet row (the end of her mask, as the node ranges "
        "her) in each reference image, feet in view at --distance",
    )
    ground.add_argument(
        "--floor-mark-row", type=float, default=None, help="or: image row (px) of a floor mark ..."
    )
    ground.add_argument(
        "--floor-mark-distance", type=float, default=None, help="... this far ahead, m"
    )
    ground.add_argument(
        "--camera-height",
        type=float,
        default=defaults["camera_height_m"],
        help="the mount's lens height, m: the node's ~camera_height_m "
        f"({defaults['camera_height_m']:g})",
    )
    ground.add_argument(
        "--camera-pitch",
        type=float,
        default=defaults["camera_pitch_deg"],
        help=f"the mount's pitch, deg down: ~camera_pitch_deg ({defaults['camera_pitch_deg']:g})",
    )
    ground.add_argument(
        "--max-spread",
        type=float,
        default=MAX_LENS_SPREAD_PCT,
        help="--ground: a frame whose focal length is this far (%%) from the others' median "
        f"is refused ({MAX_LENS_SPREAD_PCT:g})",
    )
    _add_model_args(ap)
    args = ap.parse_args(argv)
    if (args.floor_mark_row is None) != (args.floor_mark_distance is None):
        raise CliError("--floor-mark-row and --floor-mark-distance go together")
    if args.ground and args.floor_mark_row is not None:
        raise CliError("--ground or --floor-mark-row: one of them")
    check_camera(args.camera_height, args.camera_pitch)
    if args.ground and len(args.images) < 2:
        raise CliError(
            "--ground needs two reference images or more: it refuses those that disagree"
        )
    detector = _detector(args)
    landmarker = None
    if args.silhouette or args.ground:
        from person_following.detection.keypoints import PoseLandmarker

        landmarker = PoseLandmarker()
    widths, silhouettes, feet_rows, size = [], [], {}, None
    for path in args.images:
        frame = _read(path)
        found = detector.detect(frame)
        if not found:
            raise CliError(f"{path}: no person detected; use an image with one person in view")
        best = max(found, key=lambda d: d.box_tlwh[2])
        widths.append(best.box_tlwh[2])
        size = frame.shape[1], frame.shape[0]
        line = f"{path}: box width {best.box_tlwh[2]} px (score {best.score:.2f})"
        keypoints = landmarker.keypoints(frame, best.box_tlwh) if landmarker else None
        if args.ground:
            row = _feet_row(path, best, found, frame.shape[0], keypoints.feet_row_px)
            feet_rows[path] = row
            box_bottom = sum(best.box_tlwh[1::2])
            line += f", feet row {row:.1f} px (the mask's; the box's ends at {box_bottom:.0f})"
        if args.silhouette:
            silhouette = keypoints.silhouette_width_px
            if not silhouette > 0:
                raise CliError(f"{path}: the pose network finds no silhouette in the box")
            silhouettes.append(silhouette)
            line += f", silhouette {silhouette:.1f} px"
        print(line)
    median_px = statistics.median(widths)
    f_px = focal_length_px(median_px, args.distance, args.width)
    ratio = statistics.median(silhouettes) / median_px if silhouettes else 0.0
    lens_px = _lens_focal_length_px(args, size[1] / 2.0, feet_rows)
    cal = Calibration(f_px, args.width, args.distance, size[0], size[1], ratio, lens_px)
    if args.output:
        cal.save(Path(args.output), widths, silhouettes)
        print(f"wrote {args.output}")
    line = f"focal_length_px {f_px:.1f}" + (f", silhouette_per_box {ratio:.4f}" if ratio else "")
    if lens_px:
        line += (
            f", lens_focal_length_px {lens_px:.1f} (at the mount's camera_height_m "
            f"{args.camera_height:g}, camera_pitch_deg {args.camera_pitch:g})"
        )
    print(line)
    return 0


# Feet rows of one person at one distance that give focal lengths this far apart are not all
# her feet: a mask 2 px short at 3.3 m is 1.1 %.
MAX_LENS_SPREAD_PCT = 1.0


def _feet_row(
    path: str, best: Detection, found: list[Detection], image_height_px: int, mask_row_px: float
) -> float:
    """The reference person's feet row (px) as the node ranges her: where her mask ends."""
    others = [d.box_tlwh for d in found if d is not best]
    if feet_row_px(best.box_tlwh, image_height_px, others) is None or math.isinf(mask_row_px):
        raise CliError(
            f"{path}: the person's feet are not in view (cut by the image's bottom or hidden): "
            "--ground needs the whole person, or use --floor-mark-row"
        )
    if not math.isfinite(mask_row_px):
        raise CliError(f"{path}: the pose network's mask ends nowhere near her box's bottom")
    return mask_row_px


def _lens_focal_length_px(
    args: argparse.Namespace, principal_row_px: float, feet_rows: dict[str, float]
) -> float:
    """The lens's vertical focal length (px) from the floor mark or the feet rows at the
    mount's height and pitch, 0 without either; --ground prints each frame's and refuses
    those more than --max-spread from the others' median."""
    if args.floor_mark_row is None and not args.ground:
        return 0.0
    distance = args.floor_mark_distance if args.floor_mark_row is not None else args.distance
    if not (distance > 0):
        raise CliError(f"the floor distance must be > 0 m, got {distance}")
    if args.floor_mark_row is not None:
        feet_rows = {"the floor mark": args.floor_mark_row}

    def solve(row: float) -> float:
        return solve_focal_length_px(
            row, distance, principal_row_px, args.camera_height, args.camera_pitch
        )

    lens = {path: solve(row) for path, row in feet_rows.items()}
    if len(lens) == 1:
        return next(iter(lens.values()))
    kept = {}
    for path, f in lens.items():
        rest = statistics.median(v for p, v in lens.items() if p != path)
        off_pct = 100.0 * (f / rest - 1.0)
        if abs(off_pct) > args.max_spread:
            print(
                f"{path}: refused: its feet row gives {f:.1f} px, {off_pct:+.1f} % from the others"
            )
        else:
            kept[path] = f
    if len(kept) < 2:
        raise CliError(
            f"the feet rows disagree by more than {args.max_spread:g} %: "
            + ", ".join(f"{f:.1f}" for f in lens.values())
            + " px; are the person's feet in view, and at --distance, in every image?"
        )
    values = list(kept.values())
    median = statistics.median(values)
    spread_pct = 100.0 * (max(values) - min(values)) / median
    print(
        f"lens focal length from {len(values)} feet rows: median {median:.1f} px, spread "
        f"{min(values):.1f}-{max(values):.1f} px ({spread_pct:.2f} %)"
    )
    return median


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

"""The node's parameters: defaults from config/, validation, and the objects they build.

Kept apart from the node so the same checks run in tests without a master.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml
from sensor_msgs.msg import CameraInfo

from person_following.control.command import ControlError
from person_following.control.follow import DistanceFilterConfig
from person_following.control.proportional import ProportionalConfig, ProportionalController
from person_following.control.regions import RegionConfig, RegionController
from person_following.control.safety import SafetyConfig
from person_following.control.search import SearchConfig
from person_following.io import camera_info as camera_info_file
from person_following.io.mount import CameraMount
from person_following.ranging.distance import Calibration, CalibrationError
from person_following.ranging.ground import GroundCamera
from person_following.ranging.posewidth import PoseWidthError, SilhouetteWidth, TargetWidth
from person_following.tracking.target import TargetConfig
from person_following.tracking.tracker import TrackerConfig, TrackingError

from .detection import Detector, DetectorConfig, DetectorError
from .detection import validate as validate_detector
from .detection.keypoints import PoseLandmarker
from .pipeline import Pipeline, TrackingConfig

CONTROLLERS = ("proportional", "region")
TARGET_POLICIES = ("lock", "nearest")
SILHOUETTE_MODES = ("auto", "true", "false")
# Config fields whose parameter has another name, so an error names the parameter.
_PARAM_OF_FIELD = {
    "time_constant_s": "distance_time_constant_s",
    "speed_window_s": "target_speed_window_s",
    "turn_rps": "search_turn_rps",
    "turn_time_s": "search_time_s",
    "lost_max_frames": "track_lost_frames",
    "lookahead_s": "safety_lookahead_s",
    "person_height_m": "safety_person_height_m",
    "reaction_s": "safety_reaction_s",
    "others_width_ratio": "safety_others_width_ratio",
    # The tracker's thresholds are the detector's: name what the user typed.
    "high_score": "confidence",
    "low_score": "track_low_confidence",
    "new_track_score": "confidence",
}
MAX_THREADS = 64
"""More inference threads than this is a typo, not a machine."""
MAX_STALE_TIMEOUT_S = 10.0
"""A longer frame timeout would keep a stale command alive: refused."""
MAX_CAMERA_FORWARD_M = 2.0
"""A lens farther than this from the wheel axle is a typo, not a robot."""
MAX_CAMERA_PITCH_DEG = 60.0
"""A camera tipped more than this sees the floor or the ceiling, not people."""
MAX_CAMERA_HEIGHT_M = 3.0
"""A lens higher than this is a typo (or a ceiling camera), not a telepresence robot."""


def _named(exc: Exception) -> ParamError:
    text = str(exc)
    for field_name, param in _PARAM_OF_FIELD.items():
        if text.startswith(field_name):
            text = param + text[len(field_name) :]
    return ParamError(f"parameter ~{text}")


PACKAGE_DIR = Path(__file__).resolve().parents[2]
CONFIG_DIR = PACKAGE_DIR / "config"
DEFAULTS_FILE = CONFIG_DIR / "people_and_distance.yaml"
DEFAULT_CALIBRATION = CONFIG_DIR / "calibration.yaml"


class ParamError(ValueError):
    """A parameter has a bad value; the message names it."""


def defaults() -> dict[str, Any]:
    """The documented defaults, as config/people_and_distance.yaml gives them."""
    return yaml.safe_load(DEFAULTS_FILE.read_text())


def _typed(name: str, value: Any, default: Any) -> Any:
    """``value`` coerced to the type of ``default``; ParamError naming ``name`` otherwise."""
    bad = ParamError(f"parameter ~{name} must be a {type(default).__name__}, got {value!r}")
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise bad
    if isinstance(default, (int, float)):
        if isinstance(value, bool):
            raise bad
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise bad from None
        if not math.isfinite(number):
            raise ParamError(f"parameter ~{name} must be finite, got {value!r}")
        if isinstance(default, int):
            if number != int(number):
                raise bad
            return int(number)
        return number
    return str(value)


def resolve(overrides: dict[str, Any]) -> dict[str, Any]:
    """Defaults updated with ``overrides``, each checked against its default's type."""
    base = defaults()
    unknown = sorted(set(overrides) - set(base))
    if unknown:
        raise ParamError(f"unknown parameter(s): {', '.join('~' + u for u in unknown)}")
    return {k: _typed(k, overrides.get(k, v), v) for k, v in base.items()}


def detector_config(p: dict[str, Any]) -> DetectorConfig:
    # The detector runs at the low threshold: low-score boxes may continue a track.
    return DetectorConfig(
        detector=p["detector"],
        model=p["model"],
        config=p["model_config"],
        input_size_px=p["input_size_px"],
        confidence=(
            min(p["track_low_confidence"], p["confidence"])
            if p["target_policy"] == "lock"
            else p["confidence"]
        ),
        nms=p["nms"],
        threads=p["threads"],
        backend=p["backend"],
        extra={
            "letterbox": p["letterbox"],
            "second_pass": p["second_pass"],
            "zoom_below": p["confidence"],
        },
    )


def default_calibration(detector: str) -> Path:
    """The shipped calibration for a detector family: each draws its own box width, so
    each was calibrated on its own boxes (`calibrate --detector NAME`, bags/calibration/)."""
    if detector == "yolo":
        return DEFAULT_CALIBRATION
    return CONFIG_DIR / f"calibration_{detector}.yaml"


def camera_info(p: dict[str, Any]) -> CameraInfo | None:
    """The CameraInfo of ~camera_info_url, None without one; ParamError naming the file."""
    if not p["camera_info_url"]:
        return None
    try:
        return camera_info_file.load(p["camera_info_url"])
    except camera_info_file.CameraInfoError as exc:
        raise ParamError(str(exc)) from None


def camera_mount(p: dict[str, Any]) -> CameraMount:
    return CameraMount(
        base_frame=p["base_frame"],
        camera_frame=p["camera_frame"],
        optical_frame=p["camera_optical_frame"],
        height_m=p["camera_height_m"],
        forward_m=p["camera_forward_m"],
        pitch_deg=p["camera_pitch_deg"],
    )


def calibration(p: dict[str, Any], info: CameraInfo | None = None) -> Calibration:
    """The calibration file's Eq. 4 calibration; with ``info`` (~camera_info_url), its
    focal length and image size in place of the file's; ~focal_length_px and
    ~person_width_m over both. Its ground camera (ranging.ground.GroundCamera) is the lens,
    camera_info's fy and cy or else the file's lens_focal_length_px, on the mount
    (~camera_height_m, ~camera_pitch_deg); None (the width alone) without either lens."""
    path = Path(p["calibration"]) if p["calibration"] else default_calibration(p["detector"])
    try:
        cal = Calibration.load(path)
        if info is not None:
            cal = replace(
                cal,
                focal_length_px=camera_info_file.focal_length_px(info),
                image_width_px=info.width,
                image_height_px=info.height,
            )
        if p["focal_length_px"] or p["person_width_m"]:
            cal = replace(
                cal,
                focal_length_px=p["focal_length_px"] or cal.focal_length_px,
                person_width_m=p["person_width_m"] or cal.person_width_m,
            )
    except CalibrationError as exc:
        raise ParamError(f"~calibration: {exc}") from None
    if info is not None:
        lens = float(info.K[4]), float(info.K[5])
    elif cal.lens_focal_length_px:
        lens = cal.lens_focal_length_px, cal.image_height_px / 2.0
    else:
        return cal
    try:
        camera = GroundCamera(*lens, p["camera_height_m"], p["camera_pitch_deg"])
    except CalibrationError as exc:
        raise ParamError(f"parameter ~{exc}") from None
    return replace(cal, ground=camera)


def region_config(p: dict[str, Any], image_width_px: int) -> RegionConfig:
    right = p["right_bound_px"]
    if right < 0:
        right = image_width_px + right
    try:
        return RegionConfig(
            image_width_px=image_width_px,
            left_bound_px=p["left_bound_px"],
            right_bound_px=right,
            backward_below_m=p["backward_below_m"],
            forward_up_to_m=p["forward_up_to_m"],
            linear_speed_mps=p["linear_speed_mps"],
            angular_speed_rps=p["angular_speed_rps"],
        )
    except ControlError as exc:
        raise ParamError(f"parameter ~{exc}") from None


def proportional_config(p: dict[str, Any], calibration: Calibration) -> ProportionalConfig:
    try:
        return ProportionalConfig(
            image_width_px=calibration.image_width_px,
            focal_length_px=calibration.focal_length_px,
            **{
                name: p[name]
                for name in (
                    "follow_distance_m",
                    "distance_deadband_m",
                    "max_follow_distance_m",
                    "linear_gain_per_s",
                    "angular_gain_per_s",
                    "turn_in_place_rad",
                    "max_linear_mps",
                    "max_reverse_mps",
                    "max_angular_rps",
                    "max_linear_accel_mps2",
                    "max_angular_accel_rps2",
                    "feedforward_gain",
                    "feedforward_fade_m",
                    "moving_speed_mps",
                    "moving_deadband_m",
                )
            },
        )
    except ControlError as exc:
        raise ParamError(f"parameter ~{exc}") from None


def tracking_config(p: dict[str, Any]) -> TrackingConfig:
    try:
        return TrackingConfig(
            tracker=TrackerConfig(
                high_score=p["confidence"],
                low_score=min(p["track_low_confidence"], p["confidence"]),
                # A new track needs a little more than "high": ByteTrack's det_thresh.
                new_track_score=min(1.0, p["confidence"] + 0.1),
                lost_max_frames=p["track_lost_frames"],
            ),
            target=TargetConfig(
                lock_time_s=p["lock_time_s"],
                occluded_timeout_s=p["occluded_timeout_s"],
                search_time_s=p["search_time_s"],
                accept_similarity=p["accept_similarity"],
                reacquire_similarity=p["reacquire_similarity"],
            ),
            distance=DistanceFilterConfig(
                time_constant_s=p["distance_time_constant_s"],
                speed_window_s=p["target_speed_window_s"],
                camera_height_m=p["camera_height_m"],
                person_height_m=p["safety_person_height_m"],
            ),
            search=SearchConfig(turn_rps=p["search_turn_rps"], turn_time_s=p["search_time_s"]),
            lock_min_distance_m=p["lock_min_distance_m"],
            lock_max_distance_m=p["lock_max_distance_m"],
        )
    except (TrackingError, ControlError) as exc:
        raise _named(exc) from None


def safety_config(p: dict[str, Any]) -> SafetyConfig:
    try:
        return SafetyConfig(
            personal_space_m=p["personal_space_m"],
            robot_width_m=p["robot_width_m"],
            path_margin_m=p["path_margin_m"],
            lookahead_s=p["safety_lookahead_s"],
            turn_clearance_m=p["turn_clearance_m"],
            camera_height_m=p["camera_height_m"],
            person_height_m=p["safety_person_height_m"],
            reaction_s=p["safety_reaction_s"],
            others_width_ratio=p["safety_others_width_ratio"],
            give_way_mps=p["give_way_mps"],
        )
    except ControlError as exc:
        raise _named(exc) from None


def pipeline(p: dict[str, Any], detector: Detector, calibration: Calibration) -> Pipeline:
    """The node's Pipeline: tracking on, the controller ~controller names."""
    regions = RegionController(region_config(p, calibration.image_width_px))
    if p["controller"] == "region":
        controller = regions
    else:
        controller = ProportionalController(proportional_config(p, calibration))
    # "nearest" is the paper's policy: the widest box of each frame, no identity kept.
    tracking = tracking_config(p) if p["target_policy"] == "lock" else None
    return Pipeline(
        detector,
        calibration,
        controller,
        tracking,
        regions=regions,
        safety=safety_config(p),
        target_width=target_width(p, calibration) if tracking is not None else None,
    )


def target_width(
    p: dict[str, Any], calibration: Calibration
) -> TargetWidth | SilhouetteWidth | None:
    """The target's keypoint width (~pose_width) or silhouette width (~silhouette_width:
    true, or auto with a calibration that carries silhouette_per_box), or None (the box);
    DetectorError if the pose model is missing, ParamError for a bad ~pose_every_n_frames
    or ~silhouette_width:=true with a calibration without silhouette_per_box."""
    mode = silhouette_mode(p)
    if mode == "true" and not calibration.silhouette_per_box:
        raise ParamError(
            "parameter ~silhouette_width needs a calibration with silhouette_per_box: "
            "rosrun person_following calibrate --silhouette ... -o FILE, then _calibration:=FILE"
        )
    silhouette = mode == "true" or (
        mode == "auto" and not p["pose_width"] and calibration.silhouette_per_box > 0
    )
    if not (p["pose_width"] or silhouette):
        return None
    try:
        landmarker = PoseLandmarker(threads=p["threads"])
        if silhouette:
            return SilhouetteWidth(
                landmarker, calibration.silhouette_per_box, p["pose_every_n_frames"]
            )
        return TargetWidth(landmarker, p["pose_every_n_frames"])
    except PoseWidthError as exc:
        raise ParamError(f"parameter ~pose_{exc}") from None


def silhouette_mode(p: dict[str, Any]) -> str:
    """~silhouette_width as one of SILHOUETTE_MODES (any case given), or as given if bad."""
    return p["silhouette_width"].lower()


def validate(p: dict[str, Any]) -> None:
    """Checks the constructors do not make, each naming its parameter."""
    mode = silhouette_mode(p)
    if mode not in SILHOUETTE_MODES:
        raise ParamError(
            "parameter ~silhouette_width must be auto, true or false, "
            f"got {p['silhouette_width']!r}"
        )
    if p["pose_width"] and mode == "true":
        raise ParamError("parameters ~pose_width and ~silhouette_width: choose one width")
    if not 1 <= p["pose_every_n_frames"] <= 100:
        raise ParamError(
            f"parameter ~pose_every_n_frames must be in [1, 100], got {p['pose_every_n_frames']}"
        )
    if not 0 < p["stale_timeout_s"] <= MAX_STALE_TIMEOUT_S:
        raise ParamError(
            f"parameter ~stale_timeout_s must be in (0, {MAX_STALE_TIMEOUT_S:g}], "
            f"got {p['stale_timeout_s']}"
        )
    if p["target_memory_s"] < 0:
        raise ParamError(
            f"parameter ~target_memory_s must be >= 0 (0 = off), got {p['target_memory_s']}"
        )
    if p["max_frame_delay_s"] < 0:
        raise ParamError(
            f"parameter ~max_frame_delay_s must be >= 0 (0 = off), got {p['max_frame_delay_s']}"
        )
    # Checked here, before the objects they build, so the error names what the user typed
    # (the tracker calls ~confidence "high_score").
    for name in ("confidence", "track_low_confidence", "nms"):
        if not 0.0 <= p[name] <= 1.0:
            raise ParamError(f"parameter ~{name} must be in [0, 1], got {p[name]}")
    if not 0 <= p["threads"] <= MAX_THREADS:
        raise ParamError(
            f"parameter ~threads must be in [0, {MAX_THREADS}] (0 = the library's choice), "
            f"got {p['threads']}"
        )
    if p["track_lost_frames"] < 0:
        raise ParamError(f"parameter ~track_lost_frames must be >= 0, got {p['track_lost_frames']}")
    if not 0.0 <= p["moving_deadband_m"] <= p["distance_deadband_m"]:
        raise ParamError(
            f"parameters ~moving_deadband_m ({p['moving_deadband_m']}) and "
            f"~distance_deadband_m ({p['distance_deadband_m']}): need 0 <= moving <= distance"
        )
    if p["manual_timeout_s"] <= 0:
        raise ParamError(f"parameter ~manual_timeout_s must be > 0, got {p['manual_timeout_s']}")
    for name in ("focal_length_px", "person_width_m"):
        if p[name] < 0:
            raise ParamError(
                f"parameter ~{name} must be >= 0 (0 = from calibration), got {p[name]}"
            )
    if p["controller"] not in CONTROLLERS:
        raise ParamError(
            f"parameter ~controller must be one of {', '.join(CONTROLLERS)}, "
            f"got {p['controller']!r}"
        )
    if p["target_policy"] not in TARGET_POLICIES:
        raise ParamError(
            f"parameter ~target_policy must be one of {', '.join(TARGET_POLICIES)}, "
            f"got {p['target_policy']!r}"
        )
    if p["target_policy"] == "nearest" and p["controller"] != "region":
        raise ParamError(
            "parameter ~target_policy:=nearest (the paper's) needs ~controller:=region"
        )
    if not 0.0 <= p["track_low_confidence"] <= p["confidence"]:
        raise ParamError(
            "parameter ~track_low_confidence must be in [0, ~confidence], "
            f"got {p['track_low_confidence']}"
        )
    if not 0.0 < p["lock_min_distance_m"] <= p["lock_max_distance_m"]:
        raise ParamError(
            "parameters ~lock_min_distance_m/~lock_max_distance_m: need 0 < min <= max"
        )
    for name in ("base_frame", "camera_frame", "camera_optical_frame"):
        if not p[name].strip():
            raise ParamError(f"parameter ~{name} must be a frame name, got {p[name]!r}")
    if abs(p["camera_forward_m"]) > MAX_CAMERA_FORWARD_M:
        raise ParamError(
            f"parameter ~camera_forward_m must be within +-{MAX_CAMERA_FORWARD_M:g} m, "
            f"got {p['camera_forward_m']}"
        )
    if not 0 < p["camera_height_m"] <= MAX_CAMERA_HEIGHT_M:
        raise ParamError(
            f"parameter ~camera_height_m (the lens above the floor) must be in "
            f"(0, {MAX_CAMERA_HEIGHT_M:g}] m, got {p['camera_height_m']}"
        )
    if abs(p["camera_pitch_deg"]) > MAX_CAMERA_PITCH_DEG:
        raise ParamError(
            f"parameter ~camera_pitch_deg must be within +-{MAX_CAMERA_PITCH_DEG:g} degrees, "
            f"got {p['camera_pitch_deg']}"
        )
    if not 0 < p["marker_lifetime_s"] <= MAX_STALE_TIMEOUT_S:
        raise ParamError(
            f"parameter ~marker_lifetime_s must be in (0, {MAX_STALE_TIMEOUT_S:g}], "
            f"got {p['marker_lifetime_s']}"
        )
    if p["camera_width_px"] <= 0 or p["camera_height_px"] <= 0:
        raise ParamError("parameters ~camera_width_px/~camera_height_px must be > 0")
    try:
        validate_detector(detector_config(p))
    except DetectorError as exc:
        raise ParamError(f"parameter ~{exc}") from None
    tracking_config(p)
    safety_config(p)
    proportional_config(p, Calibration(focal_length_px=600.0))

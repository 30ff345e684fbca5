"""The node's parameters: defaults from config/, validation, and the objects they build.

Kept apart from the node so the same checks run in tests without a master.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import yaml

from .control import ControlError, RegionConfig
from .detector import DetectorConfig, DetectorError
from .distance import Calibration, CalibrationError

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
    return DetectorConfig(
        model=p["model"],
        config=p["model_config"],
        input_size_px=p["input_size_px"],
        confidence=p["confidence"],
        nms=p["nms"],
        threads=p["threads"],
    )


def calibration(p: dict[str, Any]) -> Calibration:
    path = Path(p["calibration"]) if p["calibration"] else DEFAULT_CALIBRATION
    try:
        cal = Calibration.load(path)
        if p["focal_length_px"] or p["person_width_m"]:
            cal = Calibration(
                focal_length_px=p["focal_length_px"] or cal.focal_length_px,
                person_width_m=p["person_width_m"] or cal.person_width_m,
                reference_distance_m=cal.reference_distance_m,
                image_width_px=cal.image_width_px,
                image_height_px=cal.image_height_px,
            )
    except CalibrationError as exc:
        raise ParamError(f"~calibration: {exc}") from None
    return cal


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


def validate(p: dict[str, Any]) -> None:
    """Checks the constructors do not make, each naming its parameter."""
    if p["stale_timeout_s"] <= 0:
        raise ParamError(f"parameter ~stale_timeout_s must be > 0, got {p['stale_timeout_s']}")
    for name in ("focal_length_px", "person_width_m"):
        if p[name] < 0:
            raise ParamError(
                f"parameter ~{name} must be >= 0 (0 = from calibration), got {p[name]}"
            )
    if p["camera_width_px"] <= 0 or p["camera_height_px"] <= 0:
        raise ParamError("parameters ~camera_width_px/~camera_height_px must be > 0")
    try:
        from .detector import validate as validate_detector

        validate_detector(detector_config(p))
    except DetectorError as exc:
        raise ParamError(f"parameter ~{exc}") from None

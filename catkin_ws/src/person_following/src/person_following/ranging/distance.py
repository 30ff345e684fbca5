"""Monocular distance from a person's bounding-box width (paper section 2.3).

Eq. 4, focal length from a reference image:   f = a * d / h
    a: the person's box width in the reference image (px)
    d: the known distance of the reference image (m)
    h: the person's real width (m)
Eq. 5, distance of a detection:              d* = w * f / Bx
    w: the person's real width (m), Bx: the box width (px)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

if TYPE_CHECKING:
    from person_following.ranging.ground import GroundCamera

# The paper's reference measurement (section 2.3).
PAPER_REFERENCE_DISTANCE_M = 1.143
PAPER_PERSON_WIDTH_M = 0.406


# A camera pitched more than this is not looking at people (it sees the floor or the sky).
MAX_PITCH_DEG = 45.0


class CalibrationError(ValueError):
    """A calibration input or file is unusable."""


def check_camera(camera_height_m: float, camera_pitch_deg: float) -> None:
    """CalibrationError naming the value unless 0 < height and |pitch| <= MAX_PITCH_DEG."""
    if not (isinstance(camera_height_m, (int, float)) and math.isfinite(camera_height_m)):
        raise CalibrationError(f"camera_height_m must be a finite number, got {camera_height_m!r}")
    if camera_height_m <= 0:
        raise CalibrationError(
            f"camera_height_m must be > 0 (lens above floor), got {camera_height_m}"
        )
    if not (
        isinstance(camera_pitch_deg, (int, float))
        and math.isfinite(camera_pitch_deg)
        and abs(camera_pitch_deg) <= MAX_PITCH_DEG
    ):
        raise CalibrationError(
            f"camera_pitch_deg must be within +-{MAX_PITCH_DEG:g} deg (down positive), "
            f"got {camera_pitch_deg!r}"
        )


def _positive(name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise CalibrationError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def focal_length_px(box_width_px: float, distance_m: float, person_width_m: float) -> float:
    """Eq. 4: f = a * d / h, in pixels."""
    return (
        _positive("box_width_px", box_width_px)
        * _positive("distance_m", distance_m)
        / _positive("person_width_m", person_width_m)
    )


def distance_m(box_width_px: float, focal_length_px: float, person_width_m: float) -> float:
    """Eq. 5: d* = w * f / Bx, in metres."""
    return (
        _positive("person_width_m", person_width_m)
        * _positive("focal_length_px", focal_length_px)
        / _positive("box_width_px", box_width_px)
    )


def lateral_offset_m(
    center_x_px: float, image_width_px: int, focal_length_px: float, range_m: float
) -> float:
    """Pinhole lateral offset of a point at ``range_m``; left of the optical axis is positive."""
    return (image_width_px / 2.0 - center_x_px) * range_m / focal_length_px


@dataclass(frozen=True)
class Calibration:
    """What the node needs to turn box widths into metres.

    silhouette_per_box: the reference person's silhouette width (her pose network mask,
    keypoints.silhouette_width_px) over her box width, in the same reference images
    (``calibrate --silhouette``); a silhouette width divided by it is the box width Eq. 5
    was calibrated on. 0 = not measured.
    lens_focal_length_px: the lens's vertical focal length as ``calibrate --ground`` measured
    it from a feet row at the mount's height (0 = not measured; camera_info's fy, where
    given, is the lens's instead).
    ground: the camera the ground plane ranges feet rows by (ranging.ground.GroundCamera:
    the lens and the mount), composed by params.calibration; None = the width alone. Not
    in the file: the mount is the node's ~camera_height_m / ~camera_pitch_deg.
    """

    focal_length_px: float
    person_width_m: float = PAPER_PERSON_WIDTH_M
    reference_distance_m: float = PAPER_REFERENCE_DISTANCE_M
    image_width_px: int = 640
    image_height_px: int = 480
    silhouette_per_box: float = 0.0
    lens_focal_length_px: float = 0.0
    ground: GroundCamera | None = None

    def __post_init__(self) -> None:
        _positive("focal_length_px", self.focal_length_px)
        _positive("person_width_m", self.person_width_m)
        _positive("reference_distance_m", self.reference_distance_m)
        for name in ("silhouette_per_box", "lens_focal_length_px"):
            if getattr(self, name) != 0.0:
                _positive(name, getattr(self, name))

    def distance_m(self, box_width_px: float) -> float:
        return distance_m(box_width_px, self.focal_length_px, self.person_width_m)

    def save(
        self,
        path: Path,
        box_widths_px: Sequence[float] = (),
        silhouette_widths_px: Sequence[float] = (),
    ) -> None:
        data = {
            "focal_length_px": round(self.focal_length_px, 3),
            "person_width_m": self.person_width_m,
            "reference_distance_m": self.reference_distance_m,
            "image_width_px": self.image_width_px,
            "image_height_px": self.image_height_px,
        }
        if self.silhouette_per_box:
            data["silhouette_per_box"] = round(self.silhouette_per_box, 4)
        if self.lens_focal_length_px:
            data["lens_focal_length_px"] = round(float(self.lens_focal_length_px), 2)
        if box_widths_px:
            data["reference_box_widths_px"] = [round(float(w), 1) for w in box_widths_px]
        if silhouette_widths_px:
            data["reference_silhouette_widths_px"] = [
                round(float(w), 1) for w in silhouette_widths_px
            ]
        header = (
            "# Written by `rosrun person_following calibrate`: f = a*d/h (paper Eq. 4)\n"
            "# with a = median reference box width (px), d = reference distance,\n"
            "# h = the person's real width: it scales box widths only. lens_focal_length_px,\n"
            "# if present, is the lens's vertical focal length: with the node's\n"
            "# ~camera_height_m / ~camera_pitch_deg it ranges feet rows (ranging/ground.py).\n"
            "# Read by people_and_distance _calibration:=\n"
        )
        Path(path).write_text(header + yaml.safe_dump(data, sort_keys=False))

    @classmethod
    def load(cls, path: Path) -> Calibration:
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise CalibrationError(f"cannot read calibration {path}: {exc}") from None
        if not isinstance(data, dict) or "focal_length_px" not in data:
            raise CalibrationError(f"calibration {path} has no focal_length_px")
        if "camera_height_m" in data or "camera_pitch_deg" in data:
            raise CalibrationError(
                f"calibration {path}: camera_height_m / camera_pitch_deg are the mount's, set "
                "as the node's ~camera_height_m / ~camera_pitch_deg (the TF's numbers); "
                "run `calibrate --ground` again for the lens_focal_length_px it now writes"
            )
        keys = (
            "focal_length_px",
            "person_width_m",
            "reference_distance_m",
            "image_width_px",
            "image_height_px",
            "silhouette_per_box",
            "lens_focal_length_px",
        )
        try:
            return cls(**{k: data[k] for k in keys if k in data})
        except (CalibrationError, TypeError) as exc:
            raise CalibrationError(f"calibration {path}: {exc}") from None

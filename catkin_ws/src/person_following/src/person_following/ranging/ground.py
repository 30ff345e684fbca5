"""The ground-plane range: a person's distance from the row of their feet alone.

A camera ``camera_height_m`` above a flat floor, pitched down by ``camera_pitch_deg``,
sees a floor point at forward distance d on the image row v where

    d = h / tan(pitch + atan((v - c_y) / f))     (level camera: d = f * h / (v - c_y))

whatever the person's width or pose (MPF ranges by the ankles the same way). f and c_y are
the lens's (camera_info's fy and cy, or the vertical focal length ``calibrate --ground``
measured), h and the pitch the mount's (the ~camera_* parameters the TF publishes):
GroundCamera, one model of the camera. Eq. 4's f is a box scale and ranges widths only.
The row is
the bottom of the person's box, but only where that bottom is the feet (``feet_row_px``):
a box cut by the image's bottom ends at the image, not at the feet, and a box whose bottom
another (nearer) person's box covers ends where the occluder's body starts.

For the target the pose network's person mask gives a sharper feet row than the box
(detection.keypoints.mask_feet_row_px: within 1.5 px where the box's bottom was 0-28 px
off); it runs every few frames, and FeetRows carries its row to the frames between.

The calibrate CLI solves the same equation the other way (``solve_focal_length_px``) from a
person at a known distance whose feet are in view, or a floor mark, at the mount's height.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from person_following.boxes import BOTTOM_CUT_PX
from person_following.ranging.distance import CalibrationError, check_camera

# A feet row this few px below the horizon gives no range: at the horizon d goes to
# infinity and one px of box error is metres (450 px lens 1.4 m up: 10 px = 63 m).
MIN_FEET_DROP_PX = 20.0
# A nearer person's box that covers this much of the feet row's span hides the feet.
HIDDEN_FEET_OVERLAP = 0.25


def _below_axis_rad(row_px: float, principal_row_px: float, focal_length_px: float) -> float:
    return math.atan2(row_px - principal_row_px, focal_length_px)


def head_row_distance_m(
    rise_px: float, focal_length_px: float, person_height_m: float, camera_height_m: float
) -> float:
    """A level camera's distance to a person ``person_height_m`` tall whose head is
    ``rise_px`` rows above the horizon, seen from ``camera_height_m``: f * (H - h) / rise;
    inf where the head is not above the horizon or the person no taller than the lens."""
    above_m = person_height_m - camera_height_m
    if rise_px <= 0 or above_m <= 0:
        return math.inf
    return focal_length_px * above_m / rise_px


def ground_distance_m(
    feet_row_px: float,
    focal_length_px: float,
    principal_row_px: float,
    camera_height_m: float,
    camera_pitch_deg: float = 0.0,
) -> float:
    """Forward distance (m) of the floor point seen on image row ``feet_row_px``; NaN when
    that row is less than MIN_FEET_DROP_PX below the horizon (no usable range)."""
    below_rad = math.radians(camera_pitch_deg) + _below_axis_rad(
        feet_row_px, principal_row_px, focal_length_px
    )
    if below_rad <= math.atan2(MIN_FEET_DROP_PX, focal_length_px):
        return math.nan
    return camera_height_m / math.tan(below_rad)


def feet_row_rate_px_s(
    distance_m: float,
    rate_mps: float,
    focal_length_px: float,
    camera_height_m: float,
    camera_pitch_deg: float = 0.0,
) -> float:
    """How fast (px/s, down positive) the feet row of a person ``distance_m`` away, whose
    range changes by ``rate_mps``, moves: the derivative of v = c_y + f tan(atan(h / d) -
    pitch); NaN where either is not known."""
    if not (math.isfinite(distance_m) and distance_m > 0 and math.isfinite(rate_mps)):
        return math.nan
    below_rad = math.atan2(camera_height_m, distance_m) - math.radians(camera_pitch_deg)
    d_below = -camera_height_m / (distance_m**2 + camera_height_m**2)
    return focal_length_px * d_below * rate_mps / math.cos(below_rad) ** 2


def ground_sigma_m(
    distance_m: float, focal_length_px: float, camera_height_m: float, row_sigma_px: float
) -> float:
    """One-sigma range error (m) of ``ground_distance_m`` for a feet row off by
    ``row_sigma_px``: dd/dv = d^2 / (f h) (level camera; a small pitch changes it little)."""
    return distance_m * distance_m / (focal_length_px * camera_height_m) * row_sigma_px


def solve_focal_length_px(
    feet_row_px: float,
    distance_m: float,
    principal_row_px: float,
    camera_height_m: float,
    camera_pitch_deg: float = 0.0,
) -> float:
    """The lens's vertical focal length (px) that puts a floor point ``distance_m`` ahead on
    ``feet_row_px``, seen from ``camera_height_m`` at ``camera_pitch_deg``: (v - c_y) /
    tan(atan(h / d) - pitch); CalibrationError where that point is not below the axis's
    row the same way the row is (no focal length fits)."""
    below_axis_rad = math.atan2(camera_height_m, distance_m) - math.radians(camera_pitch_deg)
    drop_px = feet_row_px - principal_row_px
    if abs(below_axis_rad) < 1e-6 or drop_px * below_axis_rad <= 0:
        raise CalibrationError(
            f"the feet row {feet_row_px:.1f} px does not fit a floor point {distance_m:g} m "
            f"ahead of a lens {camera_height_m:g} m up at {camera_pitch_deg:g} deg (feet in "
            "view? --camera-height and --camera-pitch as mounted?)"
        )
    return drop_px / math.tan(below_axis_rad)


@dataclass(frozen=True)
class GroundCamera:
    """The camera as the ground plane needs it: the lens's vertical focal length and
    principal row (px) and the mount's lens height (m) and pitch (deg, down positive)."""

    focal_length_px: float
    principal_row_px: float
    height_m: float
    pitch_deg: float = 0.0

    def __post_init__(self) -> None:
        check_camera(self.height_m, self.pitch_deg)
        for name in ("focal_length_px", "principal_row_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise CalibrationError(f"the lens's {name} must be > 0, got {value!r}")

    def distance_m(self, feet_row_px: float) -> float:
        """ground_distance_m of a feet row (NaN: too near the horizon)."""
        return ground_distance_m(
            feet_row_px, self.focal_length_px, self.principal_row_px, self.height_m, self.pitch_deg
        )

    def feet_row_px(self, distance_m: float) -> float:
        """The row (px) of a floor point ``distance_m`` ahead (ground_distance_m inverted)."""
        below_axis_rad = math.atan2(self.height_m, distance_m) - math.radians(self.pitch_deg)
        return self.principal_row_px + self.focal_length_px * math.tan(below_axis_rad)

    def sigma_m(self, distance_m: float, row_sigma_px: float) -> float:
        return ground_sigma_m(distance_m, self.focal_length_px, self.height_m, row_sigma_px)

    def row_rate_px_s(self, distance_m: float, rate_mps: float) -> float:
        return feet_row_rate_px_s(
            distance_m, rate_mps, self.focal_length_px, self.height_m, self.pitch_deg
        )


def feet_row_px(
    box_tlwh: Sequence[float],
    image_height_px: int,
    others_tlwh: Sequence[Sequence[float]] = (),
    bottom_margin_px: float = BOTTOM_CUT_PX,
) -> float | None:
    """The row (px) of the person's feet, or None when the box's bottom is not their feet:
    - cut by the image: the bottom within ``bottom_margin_px`` of the image's last row;
    - hidden: another box ends lower (a nearer person, on a flat floor) and covers the
      bottom row over at least HIDDEN_FEET_OVERLAP of this box's width."""
    x, y, w, h = (float(v) for v in box_tlwh)
    bottom = y + h
    if w <= 0 or h <= 0 or bottom >= image_height_px - bottom_margin_px:
        return None
    for ox, oy, ow, oh in others_tlwh:
        if oy + oh <= bottom or not oy <= bottom:
            continue  # ends higher (farther away), or starts below her feet
        overlap = min(x + w, ox + ow) - max(x, ox)
        if overlap >= HIDDEN_FEET_OVERLAP * w:
            return None
    return bottom


@dataclass(frozen=True)
class FeetRow:
    """A feet row (px) and its one-sigma error (px)."""

    row_px: float
    sigma_px: float


# The legs go on below the frame: no feet row, whatever the box's bottom says.
CUT = FeetRow(math.inf, math.inf)


class FeetRows:
    """The target's feet row from her mask (measured every few frames) carried to every
    frame: on a frame the mask measured, its row; between, the row extrapolated from the last
    two measured rows (a walker's feet move ~5 px a frame at 3 m, 15 fps), or from the last
    one where there is one only, at the rate her range changes (walk_in_man's feet coming
    into view walking away, held, read him 3.5-6.3 % near), or held where that rate is not
    known, each no older than ``max_age_s``. A mask that shows her
    legs going on below the frame gives CUT until the next measurement (the box's bottom may
    stop short of the image's and look like feet); one that finds no feet row drops what was
    kept (the box's bottom is used). reset() on a new target.

    On walk, walk_in_man and walk_in_wide with the mask every third frame, the extrapolated
    rows ranged to 0.5-0.6 % median, 1.3-1.6 % p95 (the box's bottom: 2.7-4.4 %, 6.4-12.3 %).
    """

    def __init__(
        self,
        max_age_s: float = 0.35,
        measured_sigma_px: float = 1.5,
        extrapolated_sigma_px: float = 2.5,
        held_sigma_px: float = 4.0,
    ) -> None:
        self.max_age_s = max_age_s
        self.measured_sigma_px = measured_sigma_px
        self.extrapolated_sigma_px = extrapolated_sigma_px
        self.held_sigma_px = held_sigma_px
        self.reset()

    def reset(self) -> None:
        self._rows: deque[tuple[float, float]] = deque(maxlen=2)  # (stamp s, row px)
        self._cut_s = math.nan  # when the mask last showed the legs cut by the frame

    def update(
        self, stamp_s: float, measured_px: float | None, rows_per_s: float = math.nan
    ) -> FeetRow | None:
        """The feet row at ``stamp_s`` (s), CUT, or None (use the box's bottom).
        ``measured_px``: the mask's row this frame (inf: cut by the frame; nan: the mask ran
        and found none; None: it did not run).
        ``rows_per_s``: how fast her feet row moves by her range's rate (feet_row_rate_px_s;
        NaN: not known), for carrying a single measured row."""
        last_s = self._rows[-1][0] if self._rows else self._cut_s
        if math.isfinite(last_s) and stamp_s < last_s:
            self.reset()  # time went back: a replay started over
        if measured_px is not None:
            if not math.isfinite(measured_px):
                self.reset()
                if math.isinf(measured_px):
                    self._cut_s = stamp_s
                    return CUT
                return None
            self._cut_s = math.nan
            self._rows.append((stamp_s, float(measured_px)))
            return FeetRow(float(measured_px), self.measured_sigma_px)
        if stamp_s - self._cut_s <= self.max_age_s:
            return CUT
        fresh = [(t, r) for t, r in self._rows if stamp_s - t <= self.max_age_s]
        if not fresh:
            return None
        t1, r1 = fresh[-1]
        slope = rows_per_s
        if len(fresh) == 2 and t1 > fresh[0][0]:
            slope = (r1 - fresh[0][1]) / (t1 - fresh[0][0])  # two measured: their own
        if math.isfinite(slope):
            return FeetRow(r1 + slope * (stamp_s - t1), self.extrapolated_sigma_px)
        return FeetRow(r1, self.held_sigma_px)

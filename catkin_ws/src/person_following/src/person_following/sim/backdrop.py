"""The world's background as the robot's camera sees it from its pose. ROS-free.

A real photo cannot be re-photographed from another place, so it is hung as a
wall: a cylinder of radius ``radius_m`` around the robot's start, lined with copies
of the photo side by side, every other one mirrored (an even count, so the seams,
the wrap-around included, are mirror seams and do not jump). Each frame looks at
that wall through the pinhole camera from the robot's true pose: a column of the
image is a ray from the robot at its bearing; where the ray meets the wall gives the
panorama column (so the background pans as the robot turns, with parallax as it
moves), and how far away the wall is there gives the vertical scale (it grows as the
robot drives toward it). The horizon stays at the photo's middle row.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from person_following.sim.scene import Camera, SceneError

from .world import Pose2D

DEFAULT_TILES = 4  # copies of the photo around the wall (even: mirror seams only)
DEFAULT_RADIUS_M = 10.0  # the wall's distance from the robot's start


class Panorama:
    """panorama = Panorama(photo_bgr, camera); panorama.view(pose) -> HxWx3 uint8."""

    def __init__(
        self,
        photo_bgr: np.ndarray,
        camera: Camera,
        tiles: int = DEFAULT_TILES,
        radius_m: float = DEFAULT_RADIUS_M,
    ) -> None:
        if photo_bgr.ndim != 3 or photo_bgr.shape[2] != 3 or photo_bgr.dtype != np.uint8:
            raise SceneError(f"background must be HxWx3 uint8, got {photo_bgr.shape}")
        if tiles < 2 or tiles % 2:
            raise SceneError(f"tiles must be an even number >= 2, got {tiles}")
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise SceneError(f"radius_m must be > 0, got {radius_m}")
        self.camera = camera
        self.radius_m = radius_m
        # At the start the wall shows at the camera's own scale (panorama px per rad = f):
        # each copy is the photo resized to 2 pi f / tiles columns (4 copies of a 4:3
        # photo: 10 % wider than it is), the camera's height in rows.
        tile_px = round(2.0 * math.pi * camera.focal_length_px / tiles)
        photo = cv2.resize(photo_bgr, (tile_px, camera.height_px), interpolation=cv2.INTER_AREA)
        strip = [photo if k % 2 == 0 else cv2.flip(photo, 1) for k in range(tiles)]
        self.image = np.ascontiguousarray(np.hstack(strip))
        self.px_per_rad = self.image.shape[1] / (2.0 * math.pi)
        self._start_col = tile_px / 2.0  # straight ahead at the start: the first photo's middle
        # Each camera column's bearing off the optical axis (left positive).
        u = np.arange(camera.width_px, dtype=np.float64)
        self._bearing = np.arctan2(camera.cx_px - u, camera.focal_length_px)
        self._rows = (np.arange(camera.height_px) - camera.cy_px).astype(np.float32)[:, None]
        self._map_x = np.empty((camera.height_px, camera.width_px), np.float32)

    def view(self, pose: Pose2D) -> np.ndarray:
        """The background the camera sees from ``pose`` (HxWx3 uint8)."""
        cam = self.camera
        angle = pose.yaw_rad + self._bearing
        dx, dy = np.cos(angle), np.sin(angle)
        # Where each column's ray leaves the circle |p + t d| = R (t > 0: inside it).
        b = pose.x_m * dx + pose.y_m * dy
        c = pose.x_m**2 + pose.y_m**2 - self.radius_m**2
        t = -b + np.sqrt(np.maximum(b * b - c, 0.0))
        t = np.maximum(t, 0.05 * self.radius_m)
        world_angle = np.arctan2(pose.y_m + t * dy, pose.x_m + t * dx)
        # Panorama columns grow to the right, i.e. clockwise seen from above.
        cols = np.mod(self._start_col - world_angle * self.px_per_rad, self.image.shape[1])
        # A wall t metres away: image px per wall metre f/t; panorama px per metre k/R.
        scale = t * self.px_per_rad / (cam.focal_length_px * self.radius_m)
        self._map_x[:] = cols.astype(np.float32)
        map_y = self._rows * scale.astype(np.float32)
        map_y += np.float32(self.image.shape[0] / 2.0)
        return cv2.remap(
            self.image, self._map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101
        )

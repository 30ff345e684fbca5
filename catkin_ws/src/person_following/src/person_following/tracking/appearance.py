"""What a person looks like: HSV colour histograms of parts of the body.

A box is cut into horizontal parts (upper torso, lower torso, legs) and each part
gets its own histogram, so a blue jacket over black trousers is not the same as
a black jacket over blue trousers. Only the central columns of the box are used:
the box edges are mostly background, and spread arms. Chromatic pixels go into a
hue x saturation histogram; dark or grey pixels, whose hue is noise, go into a
value histogram instead, so a grey-clad person still has a signature.

Similarity is the Bhattacharyya coefficient per part (1 = identical, 0 = disjoint),
averaged over the parts. A descriptor is a (parts, bins) float32 array, each row
summing to 1 (or all zero for a part with no pixels, which compares as 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

HUE_RANGE = 180  # OpenCV 8-bit hue is 0..179


class AppearanceError(ValueError):
    """An appearance parameter is out of range."""


@dataclass(frozen=True)
class AppearanceConfig:
    """Which parts of a box are described, and how finely.

    parts: (top, bottom) fractions of the box height, top = 0.
    columns: (left, right) fractions of the box width.
    """

    parts: tuple[tuple[float, float], ...] = ((0.15, 0.33), (0.33, 0.52), (0.52, 0.80))
    columns: tuple[float, float] = (0.25, 0.75)
    hue_bins: int = 16
    saturation_bins: int = 4
    value_bins: int = 8
    min_saturation: int = 50  # below: hue is unreliable, the pixel counts as grey
    min_value: int = 40  # below: too dark for hue
    min_part_px: int = 24  # a part with fewer pixels is not described

    def __post_init__(self) -> None:
        for top, bottom in self.parts:
            if not 0.0 <= top < bottom <= 1.0:
                raise AppearanceError(f"part ({top}, {bottom}) must satisfy 0 <= top < bottom <= 1")
        if not 0.0 <= self.columns[0] < self.columns[1] <= 1.0:
            raise AppearanceError(f"columns {self.columns} must satisfy 0 <= left < right <= 1")
        if min(self.hue_bins, self.saturation_bins, self.value_bins) < 1:
            raise AppearanceError("histogram bin counts must be >= 1")

    @property
    def bins(self) -> int:
        return self.hue_bins * self.saturation_bins + self.value_bins


def _part_histogram(hsv: np.ndarray, cfg: AppearanceConfig) -> np.ndarray:
    h = hsv[..., 0].ravel().astype(np.int32)
    s = hsv[..., 1].ravel().astype(np.int32)
    v = hsv[..., 2].ravel().astype(np.int32)
    chromatic = (s >= cfg.min_saturation) & (v >= cfg.min_value)
    sat_span = 256 - cfg.min_saturation
    hs_index = (h * cfg.hue_bins // HUE_RANGE) * cfg.saturation_bins + np.minimum(
        (s - cfg.min_saturation) * cfg.saturation_bins // sat_span, cfg.saturation_bins - 1
    )
    v_index = cfg.hue_bins * cfg.saturation_bins + v * cfg.value_bins // 256
    index = np.where(chromatic, hs_index, v_index)
    hist = np.bincount(index, minlength=cfg.bins).astype(np.float32)
    total = hist.sum()
    return hist / total if total > 0 else hist


def describe(
    frame_bgr: np.ndarray, box_tlwh: tuple[float, float, float, float], cfg: AppearanceConfig
) -> np.ndarray | None:
    """(parts, bins) descriptor of the person in ``box_tlwh`` (px), or None if the box is
    too small or outside ``frame_bgr`` (HxWx3 uint8)."""
    x, y, w, h = box_tlwh
    img_h, img_w = frame_bgr.shape[:2]
    x0 = int(round(x + cfg.columns[0] * w))
    x1 = int(round(x + cfg.columns[1] * w))
    x0, x1 = max(0, x0), min(img_w, x1)
    if x1 - x0 < 2:
        return None
    rows = []
    for top, bottom in cfg.parts:
        y0 = max(0, int(round(y + top * h)))
        y1 = min(img_h, int(round(y + bottom * h)))
        if (y1 - y0) * (x1 - x0) < cfg.min_part_px:
            rows.append(np.zeros(cfg.bins, np.float32))
            continue
        hsv = cv2.cvtColor(frame_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
        rows.append(_part_histogram(hsv, cfg))
    out = np.stack(rows)
    return out if out.any() else None


def similarity(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """Mean Bhattacharyya coefficient of two (parts, bins) descriptors, in [0, 1].

    A part missing in either counts as 0: an unknown part is no evidence of identity.
    """
    if a is None or b is None:
        return 0.0
    return float(np.mean(np.sum(np.sqrt(a * b), axis=1)))


def similarity_matrix(a: list[np.ndarray | None], b: list[np.ndarray | None]) -> np.ndarray:
    """(len(a), len(b)) pairwise similarity()."""
    out = np.zeros((len(a), len(b)))
    for i, da in enumerate(a):
        for j, db in enumerate(b):
            out[i, j] = similarity(da, db)
    return out


def blend(model: np.ndarray | None, new: np.ndarray, rate: float) -> np.ndarray:
    """Exponential moving average of two descriptors, rows renormalised; ``rate`` in [0, 1]
    is the weight of ``new``. A part missing in ``model`` is taken from ``new`` outright."""
    if model is None:
        return new.copy()
    out = (1.0 - rate) * model + rate * new
    missing = ~model.any(axis=1)
    out[missing] = new[missing]
    sums = out.sum(axis=1, keepdims=True)
    return np.where(sums > 0, out / np.maximum(sums, 1e-12), out).astype(np.float32)

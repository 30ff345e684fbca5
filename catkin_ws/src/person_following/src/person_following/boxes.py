"""Box formats and overlaps (the tracker, the evaluations, the simulator's metrics).

tlwh: (top-left x, top-left y, width, height) in pixels, as the detector returns.
xyah: (centre x, centre y, aspect = width / height, height), the Kalman filter's
measurement: aspect and height change slowly for a walking person, width alone does not.
tlbr: (x0, y0, x1, y1) in pixels.
"""

from __future__ import annotations

import numpy as np

# A detector's box of someone whose legs the image's bottom cuts ends up to 8 px above it
# (YOLO's: rows 472-475 of 480 for woman_blue at 1.0-1.2 m): a bottom edge this near the
# image's counts as cut there.
BOTTOM_CUT_PX = 12.0
# A box's left, right or top edge this near the image's counts as cut there: one value
# for the target's looks, the ranging, the distance filter and the safety check.
EDGE_MARGIN_PX = 4.0


def tlwh_to_xyah(box_tlwh: np.ndarray) -> np.ndarray:
    """(4,) tlwh px -> (4,) xyah."""
    x, y, w, h = np.asarray(box_tlwh, dtype=float)
    h = max(h, 1e-6)
    return np.array([x + w / 2.0, y + h / 2.0, w / h, h])


def xyah_to_tlwh(box_xyah: np.ndarray) -> np.ndarray:
    """(4,) xyah -> (4,) tlwh px."""
    cx, cy, a, h = np.asarray(box_xyah, dtype=float)[:4]
    w = a * h
    return np.array([cx - w / 2.0, cy - h / 2.0, w, h])


def tlwh_to_tlbr(boxes_tlwh: np.ndarray) -> np.ndarray:
    """(N, 4) tlwh -> (N, 4) tlbr."""
    b = np.asarray(boxes_tlwh, dtype=float).reshape(-1, 4)
    return np.concatenate([b[:, :2], b[:, :2] + b[:, 2:]], axis=1)


def intersection_tlwh(a: tuple | list, b: tuple | list) -> float:
    """Area (px^2) two tlwh boxes share; 0 when they do not overlap."""
    iw = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    ih = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    return iw * ih if iw > 0 and ih > 0 else 0.0


def iou_tlwh(a: tuple | list, b: tuple | list) -> float:
    """Intersection over union of two tlwh boxes (px); 0 when they do not overlap."""
    inter = intersection_tlwh(a, b)
    if inter == 0:
        return 0.0
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def inside_fraction_tlwh(a: tuple | list, b: tuple | list) -> float:
    """How much of box ``a``'s area lies inside box ``b`` (0..1)."""
    return intersection_tlwh(a, b) / max(1, a[2] * a[3])


def cut_by_side(box_tlwh: tuple | list, image_width_px: float, margin_px: float) -> bool:
    """Whether the box reaches within ``margin_px`` of the image's left or right side: the
    person is partly out of view."""
    x, _, w, _ = box_tlwh
    return x <= margin_px or x + w >= image_width_px - margin_px


def side_hidden(
    box_tlwh: tuple | list, others_tlwh: list, margin_px: float = EDGE_MARGIN_PX
) -> bool:
    """Whether a nearer person's box (ending as low or lower, and taller) covers this box's
    left or right edge by more than ``margin_px``: the person goes on behind them, and the
    box's width is a part of theirs (bags/partly_hidden.bag: read 55 % too far by it)."""
    x, y, w, h = box_tlwh
    for ox, oy, ow, oh in others_tlwh:
        if oy + oh < y + h or oh <= h or oy >= y + h:
            continue  # farther away (ends higher, or no taller), or wholly below
        if ox < x < ox + ow - margin_px or ox + margin_px < x + w < ox + ow:
            return True
    return False


def iou_matrix(boxes_a_tlwh: np.ndarray, boxes_b_tlwh: np.ndarray) -> np.ndarray:
    """(N, M) intersection over union of (N, 4) and (M, 4) tlwh boxes; (N, M) zeros if empty."""
    a = tlwh_to_tlbr(boxes_a_tlwh)
    b = tlwh_to_tlbr(boxes_b_tlwh)
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-9), 0.0)


def covered_fraction(boxes_tlwh: np.ndarray) -> np.ndarray:
    """(N,) for each of N tlwh boxes, the largest fraction of its area that one other
    box covers (0 = overlaps no other box).

    Used to tell an unoccluded person from one whose box another person's box overlaps.
    """
    t = tlwh_to_tlbr(boxes_tlwh)
    n = len(t)
    if n < 2:
        return np.zeros(n)
    x0 = np.maximum(t[:, None, 0], t[None, :, 0])
    y0 = np.maximum(t[:, None, 1], t[None, :, 1])
    x1 = np.minimum(t[:, None, 2], t[None, :, 2])
    y1 = np.minimum(t[:, None, 3], t[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    np.fill_diagonal(inter, 0.0)
    area = np.maximum((t[:, 2] - t[:, 0]) * (t[:, 3] - t[:, 1]), 1e-9)
    return inter.max(axis=1) / area

"""Assignment of detections to tracks: cost matrices in, (matches, unmatched) out."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from person_following.boxes import iou_matrix

INFEASIBLE = 1e6  # a cost no threshold accepts; keeps the solver's matrix finite


def linear_assignment(
    cost: np.ndarray, max_cost: float
) -> tuple[list[tuple[int, int]], list[int], list[int]]:
    """Minimum-cost one-to-one assignment of rows to columns.

    cost: (N, M) array; pairs costing more than ``max_cost`` are never matched.
    Returns (matches as (row, col) pairs, unmatched rows, unmatched columns), each sorted.
    """
    cost = np.asarray(cost, dtype=float)
    n, m = cost.shape if cost.ndim == 2 else (0, 0)
    if n == 0 or m == 0:
        return [], list(range(n)), list(range(m))
    safe = np.where(np.isfinite(cost) & (cost <= max_cost), cost, INFEASIBLE)
    rows, cols = linear_sum_assignment(safe)
    matches = [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if safe[r, c] <= max_cost]
    matched_rows = {r for r, _ in matches}
    matched_cols = {c for _, c in matches}
    return (
        sorted(matches),
        [r for r in range(n) if r not in matched_rows],
        [c for c in range(m) if c not in matched_cols],
    )


def iou_cost(tracks_tlwh: np.ndarray, detections_tlwh: np.ndarray) -> np.ndarray:
    """(N, M) 1 - IoU between N track boxes and M detection boxes (tlwh px)."""
    return 1.0 - iou_matrix(tracks_tlwh, detections_tlwh)


def fuse_appearance(
    iou_cost_nm: np.ndarray, appearance_cost_nm: np.ndarray, appearance_weight: float
) -> np.ndarray:
    """Blend of IoU cost and appearance cost (both 0 = same, 1 = different), weights summing
    to 1. Pairs without any overlap keep an infeasible cost: appearance alone would let a
    track jump across the image to a look-alike.
    """
    fused = (1.0 - appearance_weight) * iou_cost_nm + appearance_weight * appearance_cost_nm
    return np.where(iou_cost_nm >= 1.0, INFEASIBLE, fused)

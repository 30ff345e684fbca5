"""Annotated frames as the paper's Figure 2: boxes, score, distance, region lines, state;
plus each track's id, and the target's id and state (locked / occluded / searching / lost)."""

from __future__ import annotations

import cv2
import numpy as np

from person_following.control.regions import RegionConfig

from .pipeline import FrameResult

_TARGET = (0, 220, 0)
_OTHER = (0, 160, 255)
_LINE = (255, 200, 0)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def annotate(
    frame_bgr: np.ndarray, result: FrameResult, regions: RegionConfig, note: str = ""
) -> np.ndarray:
    """A copy of ``frame_bgr`` with the detections and the robot's decision drawn on it."""
    out = frame_bgr.copy()
    h = out.shape[0]
    for x in (regions.left_bound_px, regions.right_bound_px):
        cv2.line(out, (int(x), 0), (int(x), h - 1), _LINE, 1)
    for person in result.people:
        x, y, w, bh = person.detection.box_tlwh
        colour = _TARGET if person is result.target else _OTHER
        cv2.rectangle(out, (x, y), (x + w, y + bh), colour, 2)
        ident = f"#{person.track_id} " if person.track_id >= 0 else ""
        label = (
            f"{ident}person {person.detection.score:.2f} {person.distance_m:.2f} m "
            f"({person.range_cue})"
        )
        if person is result.target:
            label = f"TARGET {label}"
        cv2.putText(out, label, (x, max(y - 6, 12)), _FONT, 0.5, colour, 1, cv2.LINE_AA)
    cmd = result.command
    status = (
        f"{result.state}: {cmd.label} v={cmd.linear_mps:+.2f} m/s w={cmd.angular_rps:+.2f} rad/s"
    )
    target = ""
    if result.target_state:
        ident = f"#{result.target_id}" if result.target_id >= 0 else "none"
        target = f"target {ident} {result.target_state}"
    for text, row in ((status, 22), (target, 44), (note, 66)):
        if text:
            cv2.putText(out, text, (8, row), _FONT, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(out, text, (8, row), _FONT, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    return out

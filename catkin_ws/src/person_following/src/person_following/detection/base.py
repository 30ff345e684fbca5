"""The one detector interface: what every model family returns and how it is configured.

Everything after the detector (tracker, distance, controllers, the node) sees only
``Detector.detect(frame) -> list[Detection]``; which network made the boxes is in
``Detector.backend`` for logs and reports, and nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

# The families make_detector knows, in the order the comparison lists them.
DETECTORS = ("yolo", "ssdlite", "hog")


class DetectorError(RuntimeError):
    """The model is missing, corrupt, or cannot be loaded; or a frame is unusable."""


@dataclass(frozen=True)
class Detection:
    """One person found in a frame.

    box_tlwh: (x, y, w, h) in pixels, top-left origin.
    score: detection confidence in [0, 1].
    """

    box_tlwh: tuple[int, int, int, int]
    score: float

    @property
    def center_x(self) -> float:
        return self.box_tlwh[0] + self.box_tlwh[2] / 2.0


@dataclass(frozen=True)
class DetectorConfig:
    """Everything that selects and tunes the network. Paths may be empty for the default.

    detector: the model family, one of DETECTORS. "yolo" with backend "opencv" is
    the paper's detector exactly (cv2.dnn on the darknet files).
    model/config/input_size_px/backend/extra: YOLO only (the other families carry
    one fixed, sha256-checked network each, at the input size it was trained for).
    """

    detector: str = "yolo"
    model: str = ""  # .weights (darknet) or .onnx; "" = the default YOLOv3-tiny
    config: str = ""  # darknet .cfg (ignored for .onnx)
    input_size_px: int = 416
    confidence: float = 0.4
    nms: float = 0.3
    threads: int = 0  # 0 = the library's default (all cores)
    backend: str = "opencv"  # YOLO: one of yolo_opencv.BACKENDS
    extra: dict = field(default_factory=dict)


class Detector(Protocol):
    """What the pipeline needs of a detector."""

    @property
    def backend(self) -> str:
        """Which network runs and how, e.g. ``opencv-dnn:yolov3-tiny.weights@416``."""
        ...

    def detect(self, frame_bgr: np.ndarray) -> list[Detection]:
        """People in ``frame_bgr`` (HxWx3 uint8 BGR), highest score first."""
        ...


def check_frame(frame: np.ndarray) -> None:
    """Raise DetectorError unless ``frame`` is a non-empty HxWx3 uint8 image."""
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8:
        raise DetectorError("frame must be a uint8 numpy array")
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.shape[0] < 8 or frame.shape[1] < 8:
        raise DetectorError(f"frame must be HxWx3 with H, W >= 8, got shape {frame.shape}")


def validate_common(cfg: DetectorConfig) -> None:
    """Checks every family shares; raise DetectorError naming the first bad value."""
    if cfg.detector not in DETECTORS:
        raise DetectorError(f"detector must be one of {', '.join(DETECTORS)}, got {cfg.detector!r}")
    for name in ("confidence", "nms"):
        value = getattr(cfg, name)
        if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
            raise DetectorError(f"{name} must be in [0, 1], got {value!r}")
    # Only YOLO's input is configurable, but a bad value is an error whichever runs.
    if not (32 <= cfg.input_size_px <= 1024 and cfg.input_size_px % 32 == 0):
        raise DetectorError(
            f"input_size_px must be a multiple of 32 in [32, 1024], got {cfg.input_size_px}"
        )
    if not isinstance(cfg.threads, int) or cfg.threads < 0:
        raise DetectorError(f"threads must be an int >= 0, got {cfg.threads!r}")


def score_logit(score: float) -> float:
    """The logit whose sigmoid is ``score`` (clamped off 0 and 1): thresholding a raw
    logit at it is thresholding the score, without a sigmoid per anchor."""
    score = min(max(score, 1e-6), 1 - 1e-6)
    return math.log(score / (1.0 - score))


def sorted_by_score(found: list[Detection]) -> list[Detection]:
    return sorted(found, key=lambda d: -d.score)

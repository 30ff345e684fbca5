"""Person detection: one interface (base.Detector), one module per model family.

    from person_following.detection import make_detector, DetectorConfig, DetectorError

Families (DetectorConfig.detector, the node's ~detector):
  * yolo: a darknet YOLO, the paper's detector. backend "opencv" runs it in cv2.dnn
    exactly as the paper (yolo_opencv); "onnxruntime"/"onnxruntime-int8" run this
    project's ONNX export of the same network (yolo_onnx, darknet_export, quantize).
  * ssdlite: a one-class pedestrian SSDLite-MobileNetV2 in onnxruntime
    (ssdlite, its ONNX export by ssdlite_export and tf_graph, no TensorFlow).
  * hog: OpenCV's pretrained HOG + linear SVM people detector (hog).
Beside them, not a detector: keypoints.PoseLandmarker, MediaPipe's pose landmark
network in one person's box (shoulders for a width poses do not change: posewidth).
Model files come from pinned packages, checked by sha256; prepare derives the rest.
"""

from __future__ import annotations

from .base import (
    DETECTORS,
    Detection,
    Detector,
    DetectorConfig,
    DetectorError,
    check_frame,
    validate_common,
)

__all__ = [
    "DETECTORS",
    "Detection",
    "Detector",
    "DetectorConfig",
    "DetectorError",
    "check_frame",
    "make_detector",
    "validate",
]


def validate(cfg: DetectorConfig) -> None:
    """Raise DetectorError naming the first bad value of ``cfg``."""
    validate_common(cfg)
    if cfg.detector != "yolo" and (cfg.model or cfg.config):
        # A darknet/ONNX file given to another family would be silently ignored.
        from .prepare import resolve_model

        resolve_model(cfg)  # a path that does not exist is named as such first
        raise DetectorError(
            f"model (and model_config) are YOLO files: set detector to yolo, not {cfg.detector!r}"
        )
    if cfg.detector == "ssdlite":
        from .ssdlite import validate_ssdlite

        validate_ssdlite(cfg)
    if cfg.detector == "yolo":
        from .yolo_opencv import validate_yolo

        validate_yolo(cfg)


def make_detector(cfg: DetectorConfig | None = None) -> Detector:
    """The detector ``cfg`` names (default: the paper's YOLO in cv2.dnn)."""
    cfg = cfg or DetectorConfig()
    validate(cfg)
    if cfg.detector == "ssdlite":
        from .ssdlite import SsdLite

        return SsdLite(cfg)
    if cfg.detector == "hog":
        from .hog import HogPeople

        return HogPeople(cfg)
    if cfg.backend == "opencv":
        from .yolo_opencv import OpenCvYolo

        return OpenCvYolo(cfg)
    from .yolo_onnx import OnnxYolo

    return OnnxYolo.from_config(cfg)

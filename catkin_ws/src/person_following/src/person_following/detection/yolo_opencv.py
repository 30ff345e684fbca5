"""The paper's detector: a darknet YOLO through OpenCV's DNN module.

cv2.dnn_DetectionModel on darknet cfg + weights, input 416x416, scale 1/255,
swapRB, confidence 0.4, NMS 0.3: the reference every other backend and family is
compared with. Any darknet cfg/weights pair (the paper's own yolov4-tiny files)
or an ONNX export goes through the same code path. The default network is the
darknet YOLOv3-tiny COCO model (prepare.default_model_paths, sha256-checked).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .base import (
    Detection,
    DetectorConfig,
    DetectorError,
    check_frame,
    sorted_by_score,
    validate_common,
)
from .prepare import PERSON_CLASS_ID, resolve_model

# How a YOLO runs: cv2.dnn (the paper's); onnxruntime on this project's ONNX export of
# the same network (yolo_onnx), optionally int8-quantized.
BACKENDS = ("opencv", "onnxruntime", "onnxruntime-int8")


def validate_yolo(cfg: DetectorConfig) -> None:
    """Raise DetectorError naming the first bad YOLO value."""
    validate_common(cfg)
    if cfg.backend not in BACKENDS:
        raise DetectorError(f"backend must be one of {', '.join(BACKENDS)}, got {cfg.backend!r}")


def load_net(model: Path, darknet_cfg: Path | None) -> cv2.dnn.Net:
    """A cv2.dnn network from darknet files (or ONNX when ``darknet_cfg`` is None)."""
    try:
        if darknet_cfg is None:
            net = cv2.dnn.readNetFromONNX(str(model))
        else:
            net = cv2.dnn.readNetFromDarknet(str(darknet_cfg), str(model))
    except cv2.error as exc:
        raise DetectorError(f"cannot load model {model}: {exc.msg.strip()}") from None
    if net.empty():
        raise DetectorError(f"cannot load model {model}: empty network")
    return net


class OpenCvYolo:
    """YOLO person detector in cv2.dnn on BGR uint8 frames of any size."""

    def __init__(self, cfg: DetectorConfig | None = None) -> None:
        self.cfg = cfg or DetectorConfig()
        validate_yolo(self.cfg)
        model, darknet_cfg = resolve_model(self.cfg)
        self.model_path = model
        net = load_net(model, darknet_cfg)
        if self.cfg.threads > 0:
            cv2.setNumThreads(self.cfg.threads)
        self._model = cv2.dnn_DetectionModel(net)
        size = self.cfg.input_size_px
        self._model.setInputParams(size=(size, size), scale=1.0 / 255.0, swapRB=True)
        self._model.setNmsAcrossClasses(False)

    @property
    def backend(self) -> str:
        return f"opencv-dnn:{self.model_path.name}@{self.cfg.input_size_px}"

    def detect(self, frame_bgr: np.ndarray) -> list[Detection]:
        """People in ``frame_bgr`` (HxWx3 uint8), highest score first."""
        check_frame(frame_bgr)
        try:
            class_ids, scores, boxes = self._model.detect(
                frame_bgr, confThreshold=self.cfg.confidence, nmsThreshold=self.cfg.nms
            )
        except cv2.error as exc:
            raise DetectorError(f"detection failed: {exc.msg.strip()}") from None
        return sorted_by_score(
            [
                Detection(box_tlwh=tuple(int(v) for v in box), score=float(score))
                for cid, score, box in zip(
                    np.ravel(class_ids), np.ravel(scores), boxes, strict=True
                )
                if int(cid) == PERSON_CLASS_ID
            ]
        )

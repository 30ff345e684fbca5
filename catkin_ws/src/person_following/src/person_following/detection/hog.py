"""OpenCV's HOG + linear SVM people detector (Dalal & Triggs), pretrained, shipped inside OpenCV.

No model file: the SVM comes with cv2 (``HOGDescriptor_getDefaultPeopleDetector``,
trained on upright full-body pedestrians, a 64x128 window). It is here as the
classic baseline of the comparison: cheap to have, but it needs the whole body in
view and misses people close to the camera.

The score is the SVM margin mapped into [0, 1) by 1 - exp(-margin), so that
~confidence means the same direction as for the networks (higher = surer).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .base import Detection, DetectorConfig, DetectorError, check_frame, sorted_by_score

WORK_WIDTH_PX = 320  # frames are searched at this width: 640 px takes ~4x as long
WIN_STRIDE_PX = (8, 8)
PYRAMID_SCALE = 1.05


class HogPeople:
    """HOG people detector on BGR uint8 frames of any size."""

    def __init__(self, cfg: DetectorConfig | None = None) -> None:
        self.cfg = cfg or DetectorConfig(detector="hog")
        if self.cfg.threads > 0:
            cv2.setNumThreads(self.cfg.threads)
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
        # score = 1 - exp(-margin) >= confidence  <=>  margin >= -ln(1 - confidence)
        self._margin_min = -math.log(max(1e-6, 1.0 - self.cfg.confidence))

    @property
    def backend(self) -> str:
        return f"opencv-hog:default-people@{WORK_WIDTH_PX}w"

    def detect(self, frame_bgr: np.ndarray) -> list[Detection]:
        """People in ``frame_bgr`` (HxWx3 uint8), highest score first."""
        check_frame(frame_bgr)
        h, w = frame_bgr.shape[:2]
        scale = min(1.0, WORK_WIDTH_PX / w)
        small = frame_bgr
        if scale < 1:
            small = cv2.resize(frame_bgr, (round(w * scale), round(h * scale)))
        if small.shape[0] < 128 or small.shape[1] < 64:
            return []  # smaller than the detection window: nobody can be found
        try:
            rects, margins = self._hog.detectMultiScale(
                small, hitThreshold=0.0, winStride=WIN_STRIDE_PX, scale=PYRAMID_SCALE
            )
        except cv2.error as exc:
            raise DetectorError(f"detection failed: {exc.msg.strip()}") from None
        if len(rects) == 0:
            return []
        margins = np.ravel(margins)
        keep = [i for i in range(len(rects)) if margins[i] >= self._margin_min]
        if not keep:
            return []
        boxes = [[int(round(v / scale)) for v in rects[i]] for i in keep]
        scores = [float(1.0 - math.exp(-margins[i])) for i in keep]
        kept = cv2.dnn.NMSBoxes(boxes, scores, 0.0, self.cfg.nms)
        return sorted_by_score(
            [Detection(tuple(boxes[i]), scores[i]) for i in np.ravel(kept).astype(int)]
        )

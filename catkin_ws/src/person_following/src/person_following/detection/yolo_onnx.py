"""YOLO person detection with onnxruntime on this project's own darknet export.

Why not cv2.dnn: on this 2-core machine onnxruntime's AVX-512 kernels run the
same network about 3x faster (~21 vs ~60 ms at 416x416, measured quiet). By
default the frame is stretched to a square exactly as cv2.dnn does, so the
boxes are the reference's to a pixel. Letterboxing (a 640x480 frame to 416x320,
~25% fewer pixels) is ~20% faster, but this network answers an undistorted
frame differently: on the bags boxes move ~14 px on average (bench --quality).

Hot path per frame: one resize into a preallocated letterbox canvas, one cast
into a preallocated input tensor, one run with inputs and outputs bound to
preallocated buffers, then a decode that only looks at anchors whose
objectness logit passes the threshold (a few dozen numbers, not 100k).

The decode mirrors cv2.dnn_DetectionModel (argmax class, int boxes clipped to
the frame, per-class greedy NMS) so both backends answer the same question;
tests/unit/test_onnx_backend.py checks them against each other.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .base import Detection, DetectorConfig, DetectorError, check_frame, score_logit
from .darknet_export import META_KEY
from .ort import make_session
from .prepare import PERSON_CLASS_ID, prepare_model, resolve_model
from .yolo_opencv import validate_yolo

LETTERBOX_PAD = 127  # darknet letterboxes with 0.5 grey
MAX_GEOMETRIES = 4  # frame sizes kept prepared (bounded; a node sees one)


def model_meta(session) -> dict:  # noqa: ANN001 - onnxruntime.InferenceSession
    meta = session.get_modelmeta().custom_metadata_map.get(META_KEY)
    if meta is None:
        raise DetectorError(
            "ONNX model lacks person_following metadata (export it with "
            "python -m person_following.detection.darknet_export)"
        )
    return json.loads(meta)


@dataclass
class _Geometry:
    """Letterbox and buffers for one frame size."""

    scale: float  # frame px -> net px
    offset_x_px: int
    offset_y_px: int
    resized: np.ndarray  # view into canvas where the frame goes
    canvas: np.ndarray  # net_h x net_w x 3 uint8
    blob: np.ndarray  # 1 x 3 x net_h x net_w float32
    outputs: list[np.ndarray]
    binding: object
    stretch_xy: tuple[float, float]  # net px -> frame px when stretching


class OnnxYolo:
    """Person detector on an ONNX export of a darknet YOLO.

    letterbox=False (default): the frame is stretched to input_size_px square, as cv2.dnn does.
    letterbox=True: input_size_px is the net input's long side; the short side is
    the frame's aspect scaled and padded up to the net's multiple (416 -> 416x320 for 640x480).
    """

    def __init__(
        self,
        model: Path,
        input_size_px: int = 416,
        confidence: float = 0.4,
        nms: float = 0.3,
        threads: int = 2,
        letterbox: bool = False,
    ) -> None:
        self.model_path = model
        self.session = make_session(model, threads)
        meta = model_meta(self.session)
        self.input_name = meta["input"]
        self.multiple_px = int(meta["input_multiple_px"])
        self.heads = meta["heads"]
        self.output_names = [h["output"] for h in self.heads]
        self.input_size_px = input_size_px
        self.confidence = confidence
        self.nms = nms
        self.letterbox = letterbox
        # Objectness >= conf is needed for score = obj * p(class) >= conf, so
        # anchors are pre-filtered on the raw logit without any sigmoid.
        self._obj_logit_min = score_logit(confidence)
        self._anchors = [np.asarray(h["anchors_px"], np.float32) for h in self.heads]
        self._geometries: dict[tuple[int, int], _Geometry] = {}
        self.precision = "fp32"

    @classmethod
    def from_config(cls, cfg: DetectorConfig) -> OnnxYolo:
        """The detector a config names: darknet files are exported (and quantized) first."""
        validate_yolo(cfg)
        model, darknet_cfg = resolve_model(cfg)
        int8 = cfg.backend.endswith("int8")
        if darknet_cfg is not None:
            model = prepare_model(model, darknet_cfg, "int8" if int8 else "fp32")
        elif int8:
            raise DetectorError(
                "backend onnxruntime-int8 needs darknet weights (it quantizes them)"
            )
        det = cls(
            model,
            input_size_px=cfg.input_size_px,
            confidence=cfg.confidence,
            nms=cfg.nms,
            threads=cfg.threads,
            letterbox=bool(cfg.extra.get("letterbox", False)),
        )
        det.precision = "int8" if int8 else "fp32"
        return det

    @property
    def backend(self) -> str:
        shape = "letterbox" if self.letterbox else "square"
        runtime = "onnxruntime-int8" if self.precision == "int8" else "onnxruntime"
        return f"{runtime}:{self.model_path.name}@{self.input_size_px}/{shape}"

    # --- geometry ---------------------------------------------------------------
    def _round_up(self, v: float) -> int:
        m = self.multiple_px
        return max(m, int(math.ceil(v / m - 1e-9)) * m)

    def net_size(self, frame_w: int, frame_h: int) -> tuple[int, int]:
        """(net_w, net_h) for a frame size."""
        if not self.letterbox:
            return self.input_size_px, self.input_size_px
        s = self.input_size_px / max(frame_w, frame_h)
        return self._round_up(frame_w * s), self._round_up(frame_h * s)

    def _geometry(self, frame_w: int, frame_h: int) -> _Geometry:
        key = (frame_w, frame_h)
        geo = self._geometries.get(key)
        if geo is not None:
            return geo
        if len(self._geometries) >= MAX_GEOMETRIES:
            self._geometries.clear()
        net_w, net_h = self.net_size(frame_w, frame_h)
        canvas = np.full((net_h, net_w, 3), LETTERBOX_PAD, np.uint8)
        if self.letterbox:
            s = self.input_size_px / max(frame_w, frame_h)
            rw, rh = min(net_w, round(frame_w * s)), min(net_h, round(frame_h * s))
            ox, oy = (net_w - rw) // 2, (net_h - rh) // 2
            scale = s
        else:
            rw, rh, ox, oy, scale = net_w, net_h, 0, 0, 1.0
        blob = np.zeros((1, 3, net_h, net_w), np.float32)
        outputs = []
        binding = self.session.io_binding()
        binding.bind_cpu_input(self.input_name, blob)
        for head in self.heads:
            s_px = head["stride"]
            channels = len(head["anchors_px"]) * (5 + head["classes"])
            out = np.zeros((1, channels, net_h // s_px, net_w // s_px), np.float32)
            binding.bind_output(head["output"], "cpu", 0, np.float32, out.shape, out.ctypes.data)
            outputs.append(out)
        geo = _Geometry(
            scale=scale,
            offset_x_px=ox,
            offset_y_px=oy,
            resized=canvas[oy : oy + rh, ox : ox + rw],
            canvas=canvas,
            blob=blob,
            outputs=outputs,
            binding=binding,
            stretch_xy=(frame_w / net_w, frame_h / net_h),
        )
        self._geometries[key] = geo
        return geo

    # --- per frame ----------------------------------------------------------------
    def infer(self, frame_bgr: np.ndarray) -> _Geometry:
        """Letterbox ``frame_bgr`` and run the net; the raw heads are in ``.outputs``."""
        h, w = frame_bgr.shape[:2]
        geo = self._geometry(w, h)
        rh, rw = geo.resized.shape[:2]
        if (rw, rh) == (w, h):
            geo.resized[...] = frame_bgr
        else:
            # dst= writes straight into the canvas: no per-frame image allocation.
            cv2.resize(frame_bgr, (rw, rh), dst=geo.resized, interpolation=cv2.INTER_LINEAR)
        np.copyto(geo.blob[0], geo.canvas.transpose(2, 0, 1), casting="unsafe")
        try:
            self.session.run_with_iobinding(geo.binding)
        except Exception as exc:  # noqa: BLE001 - onnxruntime's error types are not public API
            raise DetectorError(f"detection failed: {exc}") from None
        return geo

    def detect(self, frame_bgr: np.ndarray) -> list[Detection]:
        """People in ``frame_bgr`` (HxWx3 uint8 BGR), highest score first."""
        check_frame(frame_bgr)
        geo = self.infer(frame_bgr)
        frame_h, frame_w = frame_bgr.shape[:2]
        boxes, scores = [], []
        for head, out, anchors in zip(self.heads, geo.outputs, self._anchors, strict=True):
            self._decode_head(head, out, anchors, geo, frame_w, frame_h, boxes, scores)
        if not boxes:
            return []
        keep = nms_tlwh(np.asarray(boxes, np.int64), np.asarray(scores), self.nms)
        return [Detection(box_tlwh=tuple(boxes[i]), score=float(scores[i])) for i in keep]

    def _decode_head(
        self,
        head: dict,
        out: np.ndarray,
        anchors: np.ndarray,
        geo: _Geometry,
        frame_w: int,
        frame_h: int,
        boxes: list,
        scores: list,
    ) -> None:
        n_anchors = anchors.shape[0]
        _, _, grid_h, grid_w = out.shape
        raw = out.reshape(n_anchors, 5 + head["classes"], grid_h, grid_w)
        a, gy, gx = np.nonzero(raw[:, 4] >= self._obj_logit_min)
        if a.size == 0:
            return
        cand = raw[a, :, gy, gx]  # n x (5 + classes)
        cls = cand[:, 5:]
        is_person = np.argmax(cls, axis=1) == PERSON_CLASS_ID
        obj = _sigmoid(cand[:, 4])
        score = obj * _sigmoid(cls[:, PERSON_CLASS_ID])
        # cv2.dnn keeps a box when score > threshold (NMSBoxes is strict).
        ok = is_person & (score > self.confidence)
        if not ok.any():
            return
        cand, a, gy, gx, score = cand[ok], a[ok], gy[ok], gx[ok], score[ok]
        sxy = head["scale_x_y"]
        stride = head["stride"]
        cx = (gx + _sigmoid(cand[:, 0]) * sxy - (sxy - 1) / 2) * stride
        cy = (gy + _sigmoid(cand[:, 1]) * sxy - (sxy - 1) / 2) * stride
        bw = np.exp(cand[:, 2]) * anchors[a, 0]
        bh = np.exp(cand[:, 3]) * anchors[a, 1]
        if self.letterbox:
            inv = 1.0 / geo.scale
            cx = (cx - geo.offset_x_px) * inv
            cy = (cy - geo.offset_y_px) * inv
            bw, bh = bw * inv, bh * inv
        else:
            sx, sy = geo.stretch_xy
            cx, cy, bw, bh = cx * sx, cy * sy, bw * sx, bh * sy
        for i in range(score.size):
            boxes.append(
                _clip_tlwh(int(cx[i]), int(cy[i]), int(bw[i]), int(bh[i]), frame_w, frame_h)
            )
            scores.append(float(score[i]))


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _clip_tlwh(cx: int, cy: int, w: int, h: int, frame_w: int, frame_h: int) -> tuple:
    """Integer box from its centre, clipped into the frame as cv2.dnn_DetectionModel does."""
    left = max(0, min(cx - w // 2, frame_w - 1))
    top = max(0, min(cy - h // 2, frame_h - 1))
    return (left, top, max(1, min(w, frame_w - left)), max(1, min(h, frame_h - top)))


def nms_tlwh(boxes_tlwh: np.ndarray, scores: np.ndarray, iou_max: float) -> list[int]:
    """Greedy NMS: indices kept, best score first; a box goes if IoU > ``iou_max`` with a kept one.

    boxes_tlwh: n x 4 (x, y, w, h) px. OpenCV's own NMSBoxes, the one cv2.dnn's
    DetectionModel applies, so this backend keeps exactly the boxes the reference keeps.
    """
    kept = cv2.dnn.NMSBoxes(
        np.asarray(boxes_tlwh).tolist(), np.asarray(scores, float).tolist(), 0.0, iou_max
    )
    return [int(i) for i in np.ravel(kept)]

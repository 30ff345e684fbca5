"""int8 static quantization of the darknet ONNX export, calibrated on real photos.

Calibration frames are the people/animal photos Debian's darknet package
installs (the set-up installs it) and their mirror images, stretched to
416x416 as the node feeds them. They are fixed files, so the quantized model is
reproducible from the sha256-checked weights alone. Activation ranges are the
99.999th percentile, not min/max: on the bags that halved the p95 box-edge
error against fp32 (43 -> 27 px); it is still several px on average, which is
why int8 is an option and not the default (bench --quality shows it).

The yolo head convolutions stay float: they produce the box regression and
class logits, where int8 rounding moves boxes by pixels, and they are ~2% of
the network's work.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from . import darknet_export
from .base import DetectorError

CALIBRATION_DIR = Path("/usr/share/darknet/data")
CALIBRATION_PHOTOS = (
    "person.jpg", "dog.jpg", "horses.jpg", "kite.jpg", "giraffe.jpg", "eagle.jpg", "scream.jpg",
)  # fmt: skip
# (w, h); one size only: the percentile calibrator cannot merge histograms of several shapes.
CALIBRATION_SIZES_PX = ((416, 416),)
CALIBRATION_PERCENTILE = 99.999


def calibration_blobs() -> list[np.ndarray]:
    """1x3xHxW float32 BGR 0..255 tensors, the export's input convention."""
    blobs = []
    for name in CALIBRATION_PHOTOS:
        img = cv2.imread(str(CALIBRATION_DIR / name), cv2.IMREAD_COLOR)
        if img is None:
            raise DetectorError(
                f"calibration photo missing: {CALIBRATION_DIR / name} (Debian package darknet); "
                "run `make setup`"
            )
        for flipped in (img, img[:, ::-1]):
            for w, h in CALIBRATION_SIZES_PX:
                canvas = cv2.resize(flipped, (w, h))
                blobs.append(canvas.transpose(2, 0, 1)[None].astype(np.float32))
    return blobs


class _Reader:
    """onnxruntime.quantization's CalibrationDataReader protocol over calibration_blobs()."""

    def __init__(self, input_name: str) -> None:
        self._it: Iterator[np.ndarray] = iter(calibration_blobs())
        self._name = input_name

    def get_next(self) -> dict | None:
        blob = next(self._it, None)
        return None if blob is None else {self._name: blob}


def quantize_model(fp32_path: Path, out_path: Path) -> Path:
    """Write the int8 (QDQ, per-channel weights) model of ``fp32_path`` to ``out_path``."""
    import onnx
    from onnx import helper
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static

    model = onnx.load(str(fp32_path))
    meta = darknet_export.read_meta(fp32_path)
    heads = {h["output"] for h in meta["heads"]}
    # The yolo outputs are Identity(conv): keep those convs in float.
    feeding = {
        n.input[0] for n in model.graph.node if n.op_type == "Identity" and n.output[0] in heads
    }
    exclude = [n.name for n in model.graph.node if n.op_type == "Conv" and n.output[0] in feeding]
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_suffix(".tmp.onnx")
    # The calibrator prints progress on stdout; the node's and bench's stdout are theirs.
    with contextlib.redirect_stdout(sys.stderr):
        quantize_static(
            str(fp32_path),
            str(tmp),
            _Reader(meta["input"]),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            # 7-bit weights: on x86 without AVX-512 VNNI, onnxruntime's u8 x s8 kernel
            # (VPMADDUBSW) saturates its int16 sums with 8-bit ones; a person the fp32
            # model scores 0.6+ went missing on such a machine (AMD EPYC, AVX2).
            reduce_range=True,
            calibrate_method=CalibrationMethod.Percentile,
            nodes_to_exclude=exclude,
            extra_options={"CalibPercentile": CALIBRATION_PERCENTILE},
        )
    quant = onnx.load(str(tmp))
    meta["quantized"] = {
        "format": "QDQ u8/s8 per-channel, 7-bit weights",
        "calibration": list(CALIBRATION_PHOTOS),
        "percentile": CALIBRATION_PERCENTILE,
    }
    del quant.metadata_props[:]
    helper.set_model_props(quant, {darknet_export.META_KEY: json.dumps(meta)})
    onnx.save(quant, str(tmp))
    tmp.replace(out_path)  # atomic: a crash never leaves a half-written cache entry
    return out_path

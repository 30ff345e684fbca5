"""Darknet cfg + weights -> ONNX, for onnxruntime.

Written for this project from the darknet file formats; it covers what
YOLOv3-tiny and YOLOv4-tiny use: convolutional (batch norm folded into the
convolution), leaky/linear/relu/logistic activations, maxpool (darknet's
padding rule, so size=2 stride=1 pads only right and bottom), route (with
groups/group_id), upsample, shortcut and yolo.

The graph differs from darknet's own input convention on purpose:
  * input ``images``: float32 N x 3 x H x W, **BGR, 0..255** (an OpenCV frame
    cast to float). The 1/255 scale and the BGR->RGB swap are folded into the
    first convolution's weights, so the hot path does no per-pixel arithmetic
    beyond the letterbox resize and a cast; zero padding is unchanged by the
    fold because 0 maps to 0.
  * H and W are symbolic (any multiple of 32), so one file serves any letterbox.
  * each yolo layer's input (the raw logits, N x A*(5+C) x H/s x W/s) is a graph
    output; the decode (sigmoid, anchors, NMS) is yolo_onnx's job, which
    reads the anchors, masks and strides from the model's metadata (JSON under
    META_KEY), so no constant is retyped between exporter and decoder.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .files import sha256_file, write_atomic

META_KEY = "person_following.yolo"
EXPORTER_VERSION = 1  # bump when the graph changes, so cached exports are rebuilt
OPSET = 13
INPUT_NAME = "images"
LEAKY_SLOPE = 0.1  # darknet's leaky activation
# darknet normalises with (x - mean) / (sqrt(var) + eps), not sqrt(var + eps).
DARKNET_BN_EPS = 1e-6
_ACTIVATIONS = ("leaky", "linear", "relu", "logistic")


class ExportError(ValueError):
    """The cfg/weights pair is malformed or uses a layer this exporter does not know."""


@dataclass
class Section:
    """One ``[name]`` block of a darknet cfg: its options as strings."""

    name: str
    options: dict[str, str] = field(default_factory=dict)
    line: int = 0

    def int(self, key: str, default: int | None = None) -> int:
        if key not in self.options:
            if default is None:
                raise ExportError(f"[{self.name}] at cfg line {self.line}: missing {key}=")
            return default
        try:
            return int(self.options[key])
        except ValueError:
            raise ExportError(
                f"[{self.name}] at cfg line {self.line}: {key}={self.options[key]!r} is not an int"
            ) from None

    def float(self, key: str, default: float) -> float:
        return float(self.options.get(key, default))

    def ints(self, key: str) -> list[int]:
        raw = self.options.get(key, "")
        return [int(v) for v in raw.replace(" ", "").split(",") if v]


def parse_cfg(text: str) -> list[Section]:
    """Sections of a darknet cfg in file order; the first must be [net]."""
    sections: list[Section] = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].split(";", 1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            if not line.endswith("]"):
                raise ExportError(f"cfg line {number}: unterminated section header {raw!r}")
            sections.append(Section(line[1:-1].strip().lower(), line=number))
        elif "=" in line and sections:
            key, value = line.split("=", 1)
            sections[-1].options[key.strip()] = value.strip()
        else:
            raise ExportError(f"cfg line {number}: expected [section] or key=value, got {raw!r}")
    if not sections or sections[0].name not in ("net", "network"):
        raise ExportError("cfg must start with a [net] section")
    return sections


class WeightReader:
    """Sequential float32 reader over a darknet .weights file (after its header)."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 16:
            raise ExportError(f"weights file too short ({len(data)} bytes)")
        major, minor, _revision = np.frombuffer(data, np.int32, 3)
        # Newer darknet writes "images seen" as 64 bits; the version says which.
        seen_bytes = 8 if (major * 10 + minor) >= 2 and major < 1000 and minor < 1000 else 4
        body = data[12 + seen_bytes :]
        if len(body) % 4:
            raise ExportError("weights file body is not a whole number of float32s")
        self._values = np.frombuffer(body, np.float32)
        self._pos = 0

    def take(self, count: int) -> np.ndarray:
        if self._pos + count > self._values.size:
            raise ExportError(
                f"weights file too short for the cfg: need {self._pos + count} floats, "
                f"have {self._values.size}"
            )
        out = self._values[self._pos : self._pos + count]
        self._pos += count
        return out

    @property
    def remaining(self) -> int:
        return self._values.size - self._pos


@dataclass
class _Layer:
    tensor: str
    channels: int
    stride: int  # total downsampling relative to the input


def _pool_pads(size: int, stride: int, padding: int) -> list[int]:
    """ONNX pads [top, left, bottom, right] reproducing darknet's maxpool geometry.

    darknet: out = (in + padding - size) / stride + 1 with the window starting
    at -padding/2 (C integer division), so the odd part of the padding goes to
    the right/bottom; yolov3-tiny's size=2 stride=1 pool pads 0 before, 1 after.
    """
    del stride  # the geometry depends on it only through ONNX's own formula
    before = padding // 2
    after = padding - before
    if after < 0 or size < 1:
        raise ExportError(f"bad maxpool size={size} padding={padding}")
    return [before, before, after, after]


def export(
    cfg_text: str, weights: bytes, source: dict[str, str] | None = None
) -> tuple[bytes, dict]:
    """Serialized ONNX model and its metadata for a darknet cfg/weights pair.

    ``source`` (e.g. the files' sha256) is recorded in the metadata so a cached
    export can be checked against the weights it came from.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    sections = parse_cfg(cfg_text)
    net = sections[0]
    in_channels = net.int("channels", 3)
    reader = WeightReader(weights)
    nodes: list = []
    inits: list = []
    layers: list[_Layer] = []
    heads: list[dict] = []
    prev = _Layer(INPUT_NAME, in_channels, 1)
    first_conv_pending = True

    def const(name: str, array: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(array, name))
        return name

    for index, sec in enumerate(sections[1:]):
        name = f"l{index:03d}_{sec.name}"
        if sec.name == "convolutional":
            filters = sec.int("filters")
            size = sec.int("size", 1)
            stride = sec.int("stride", 1)
            groups = sec.int("groups", 1)
            padding = size // 2 if sec.int("pad", 0) else sec.int("padding", 0)
            activation = sec.options.get("activation", "logistic")
            if activation not in _ACTIVATIONS:
                raise ExportError(
                    f"[convolutional] #{index}: activation {activation!r} unsupported"
                )
            if prev.channels % groups or filters % groups:
                raise ExportError(f"[convolutional] #{index}: groups={groups} does not divide")
            bias = reader.take(filters).astype(np.float32)
            if sec.int("batch_normalize", 0):
                scale, mean, var = (reader.take(filters) for _ in range(3))
                gain = (scale / (np.sqrt(var) + DARKNET_BN_EPS)).astype(np.float32)
                bias = bias - mean * gain
            else:
                gain = np.ones(filters, np.float32)
            kernel = reader.take(filters * (prev.channels // groups) * size * size)
            kernel = (
                kernel.reshape(filters, prev.channels // groups, size, size)
                * gain[:, None, None, None]
            )
            if (
                first_conv_pending
                and prev.tensor == INPUT_NAME
                and groups == 1
                and prev.channels == 3
            ):
                # Fold the input convention: BGR 0..255 in, RGB 0..1 as trained.
                kernel = kernel[:, ::-1] / 255.0
                first_conv_pending = False
            conv_out = f"{name}_conv"
            nodes.append(
                helper.make_node(
                    "Conv",
                    [
                        prev.tensor,
                        const(f"{name}_w", kernel.astype(np.float32)),
                        const(f"{name}_b", bias.astype(np.float32)),
                    ],
                    [conv_out],
                    kernel_shape=[size, size],
                    strides=[stride, stride],
                    pads=[padding] * 4,
                    group=groups,
                    name=f"{name}_conv",
                )
            )
            out = conv_out
            if activation != "linear":
                out = f"{name}_act"
                op = {"leaky": "LeakyRelu", "relu": "Relu", "logistic": "Sigmoid"}[activation]
                extra = {"alpha": LEAKY_SLOPE} if op == "LeakyRelu" else {}
                nodes.append(helper.make_node(op, [conv_out], [out], name=out, **extra))
            layer = _Layer(out, filters, prev.stride * stride)
        elif sec.name == "maxpool":
            size = sec.int("size", 1)
            stride = sec.int("stride", 1)
            padding = sec.int("padding", size - 1)
            out = f"{name}_out"
            nodes.append(
                helper.make_node(
                    "MaxPool",
                    [prev.tensor],
                    [out],
                    kernel_shape=[size, size],
                    strides=[stride, stride],
                    pads=_pool_pads(size, stride, padding),
                    name=out,
                )
            )
            layer = _Layer(out, prev.channels, prev.stride * stride)
        elif sec.name == "route":
            refs = [r if r >= 0 else index + r for r in sec.ints("layers")]
            if not refs or any(not 0 <= r < index for r in refs):
                raise ExportError(
                    f"[route] #{index}: layers={sec.options.get('layers')} out of range"
                )
            groups = sec.int("groups", 1)
            group_id = sec.int("group_id", 0)
            parts, channels = [], 0
            for r in refs:
                src = layers[r]
                if groups == 1:
                    parts.append(src.tensor)
                    channels += src.channels
                    continue
                if src.channels % groups:
                    raise ExportError(
                        f"[route] #{index}: {src.channels} channels / groups={groups}"
                    )
                part = src.channels // groups
                sliced = f"{name}_part{len(parts)}"
                nodes.append(
                    helper.make_node(
                        "Slice",
                        [
                            src.tensor,
                            const(f"{sliced}_start", np.array([part * group_id], np.int64)),
                            const(f"{sliced}_end", np.array([part * (group_id + 1)], np.int64)),
                            const(f"{sliced}_axis", np.array([1], np.int64)),
                        ],
                        [sliced],
                        name=sliced,
                    )
                )
                parts.append(sliced)
                channels += part
            strides = {layers[r].stride for r in refs}
            if len(strides) != 1:
                raise ExportError(f"[route] #{index}: joins layers of different resolution")
            if len(parts) == 1:
                layer = _Layer(parts[0], channels, strides.pop())
            else:
                out = f"{name}_cat"
                nodes.append(helper.make_node("Concat", parts, [out], axis=1, name=out))
                layer = _Layer(out, channels, strides.pop())
        elif sec.name == "upsample":
            stride = sec.int("stride", 2)
            out = f"{name}_out"
            nodes.append(
                helper.make_node(
                    "Resize",
                    [
                        prev.tensor,
                        "",
                        const(f"{name}_scales", np.array([1, 1, stride, stride], np.float32)),
                    ],
                    [out],
                    mode="nearest",
                    coordinate_transformation_mode="asymmetric",
                    nearest_mode="floor",
                    name=out,
                )
            )
            if prev.stride % stride:
                raise ExportError(f"[upsample] #{index}: stride {stride} above the input's")
            layer = _Layer(out, prev.channels, prev.stride // stride)
        elif sec.name == "shortcut":
            ref = sec.int("from")
            ref = ref if ref >= 0 else index + ref
            if sec.options.get("activation", "linear") != "linear":
                raise ExportError(f"[shortcut] #{index}: only linear activation is supported")
            other = layers[ref]
            if other.channels != prev.channels or other.stride != prev.stride:
                raise ExportError(f"[shortcut] #{index}: shapes differ")
            out = f"{name}_add"
            nodes.append(helper.make_node("Add", [prev.tensor, other.tensor], [out], name=out))
            layer = _Layer(out, prev.channels, prev.stride)
        elif sec.name == "yolo":
            anchors = sec.ints("anchors")
            mask = sec.ints("mask") or list(range(len(anchors) // 2))
            classes = sec.int("classes", 80)
            if len(anchors) % 2 or any(not 0 <= m < len(anchors) // 2 for m in mask):
                raise ExportError(f"[yolo] #{index}: anchors/mask inconsistent")
            if prev.channels != len(mask) * (5 + classes):
                raise ExportError(
                    f"[yolo] #{index}: input has {prev.channels} channels, "
                    f"mask*(5+classes) = {len(mask) * (5 + classes)}"
                )
            if sec.int("new_coords", 0):
                raise ExportError(f"[yolo] #{index}: new_coords=1 (scaled-YOLOv4) unsupported")
            out = f"yolo_{index}"
            nodes.append(helper.make_node("Identity", [prev.tensor], [out], name=out))
            heads.append(
                {
                    "output": out,
                    "stride": prev.stride,
                    "classes": classes,
                    "anchors_px": [[anchors[2 * m], anchors[2 * m + 1]] for m in mask],
                    "scale_x_y": sec.float("scale_x_y", 1.0),
                }
            )
            layer = _Layer(prev.tensor, prev.channels, prev.stride)
        else:
            raise ExportError(f"layer [{sec.name}] (#{index}) is not supported by this exporter")
        layers.append(layer)
        prev = layer

    if not heads:
        raise ExportError("cfg has no [yolo] layer")
    if reader.remaining:
        raise ExportError(f"weights file has {reader.remaining} floats the cfg does not use")
    if first_conv_pending:
        raise ExportError("the first layer must be a 3-channel convolution (input fold)")
    meta = {
        "exporter_version": EXPORTER_VERSION,
        "input": INPUT_NAME,
        "input_format": "float32 NCHW BGR 0..255",
        "input_multiple_px": max(h["stride"] for h in heads),
        "trained_size_px": [net.int("width", 416), net.int("height", 416)],
        "heads": heads,
        "source": source or {},
    }
    graph = helper.make_graph(
        nodes,
        "darknet",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, [1, in_channels, "H", "W"])],
        [
            helper.make_tensor_value_info(
                h["output"],
                TensorProto.FLOAT,
                [1, len(h["anchors_px"]) * (5 + h["classes"]), None, None],
            )
            for h in heads
        ],
        inits,
    )
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="person_following"
    )
    model.ir_version = 8  # readable by every onnxruntime >= 1.10
    helper.set_model_props(model, {META_KEY: json.dumps(meta)})
    onnx.checker.check_model(model)
    return model.SerializeToString(), meta


def read_meta(model_path: Path) -> dict:
    """The exporter's metadata of an ONNX file; ExportError if it has none."""
    import onnx

    model = onnx.load(str(model_path), load_external_data=False)
    for prop in model.metadata_props:
        if prop.key == META_KEY:
            return json.loads(prop.value)
    raise ExportError(f"{model_path} was not exported by person_following.detection.darknet_export")


def export_files(cfg_path: Path, weights_path: Path, out_path: Path) -> dict:
    """Export a cfg/weights pair to ``out_path`` (written atomically); returns the metadata."""
    source = {
        "cfg": cfg_path.name,
        "cfg_sha256": sha256_file(cfg_path),
        "weights": weights_path.name,
        "weights_sha256": sha256_file(weights_path),
    }
    blob, meta = export(cfg_path.read_text(), weights_path.read_bytes(), source)
    write_atomic(out_path, blob)
    return meta


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m person_following.detection.darknet_export",
        description="Export a darknet YOLO cfg + weights to ONNX (BGR 0..255 input, raw heads).",
    )
    ap.add_argument("cfg", type=Path)
    ap.add_argument("weights", type=Path)
    ap.add_argument("output", type=Path)
    args = ap.parse_args(argv)
    try:
        meta = export_files(args.cfg, args.weights, args.output)
    except (ExportError, OSError) as exc:
        print(f"export failed: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.output}: {len(meta['heads'])} yolo heads")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

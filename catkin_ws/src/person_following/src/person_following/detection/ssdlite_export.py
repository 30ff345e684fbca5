"""The pedestrian SSDLite's frozen TensorFlow graph -> ONNX, for onnxruntime. No TensorFlow.

The package ships a TensorFlow object-detection export: a MobileNetV2 feature
extractor and six SSD box predictors, wrapped in a preprocessing map and a
postprocessing (anchors, decode, NMS) built of TensorFlow control flow. Written for
this project from the GraphDef (read by tf_graph) and ONNX's operator set, this
keeps the nodes from the feature extractor's input to the twelve predictor
convolutions and converts them one by one from TensorFlow's NHWC to ONNX's NCHW:

    Conv2D -> Conv (HWIO weights -> OIHW)      DepthwiseConv2dNative -> Conv, group = C
    FusedBatchNorm -> BatchNormalization      Relu6 -> Clip(0, 6)
    BiasAdd / Add -> Add                      Identity -> (alias)

TensorFlow's "SAME" padding is ONNX's SAME_UPPER (the odd pixel at the end). The
input is ``image`` (1 x 3 x 300 x 300, RGB in [-1, 1], as ssdlite.py feeds it); the
outputs are the predictors' raw NCHW maps, decoded by ssdlite.py.

Why not cv2.dnn with a text graph (readNetFromTensorflow(pb, pbtxt)): tried; it runs the
subgraph, but ~3x slower than onnxruntime here (43 vs 14 ms, quiet machine), and its
1x1 predictor (a 3x3 stride-2 "SAME" convolution on a 2x2 map, where TensorFlow pads
only after) answers differently from this export, whose other eleven outputs agree with
it to 1e-5.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .files import write_atomic
from .tf_graph import GraphError, Node, read_graph

EXPORTER_VERSION = 2  # bump when the graph changes, so cached exports are rebuilt
OPSET = 13
INPUT_SHAPE = ("N", 3, 300, 300)  # N: a batch of views of one frame
INPUT_NODE = "FeatureExtractor/MobilenetV2/MobilenetV2/input"
PLACEHOLDER = "image"
PREDICTORS = 6
# Per predictor: the box regression (4 per anchor) and class logit (2 per anchor) heads.
_HEADS = ("BoxEncodingPredictor", "ClassPredictor")
BOX_OUTPUTS, CLASS_OUTPUTS = (
    tuple(f"BoxPredictor_{i}/{head}/BiasAdd" for i in range(PREDICTORS)) for head in _HEADS
)


def needed(inputs: dict[str, list[str]]) -> set[str]:
    """Names of the nodes that compute the predictor outputs from INPUT_NODE.

    ``inputs``: node name -> the names of its inputs (without ":n" or "^").
    """
    missing = [n for n in (INPUT_NODE, *BOX_OUTPUTS, *CLASS_OUTPUTS) if n not in inputs]
    if missing:
        raise GraphError(f"not the expected SSDLite graph: no node {missing[0]}")
    keep: set[str] = set()
    todo = [*BOX_OUTPUTS, *CLASS_OUTPUTS]
    while todo:
        name = todo.pop()
        if name in keep:
            continue
        keep.add(name)
        if name != INPUT_NODE:
            todo += inputs.get(name, [])
    if any(n.startswith(("Preprocessor/", "Postprocessor/")) for n in keep - {INPUT_NODE}):
        raise GraphError("SSDLite graph: the predictors depend on pre/postprocessing nodes")
    return keep


def export(pb: bytes) -> bytes:
    """Serialized ONNX model of the SSDLite subgraph of a frozen graph."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes = read_graph(pb)
    keep = needed({n: [_name(i) for i in v.inputs] for n, v in nodes.items()})
    consts: dict[str, np.ndarray] = {}
    alias: dict[str, str] = {INPUT_NODE: PLACEHOLDER}
    out_nodes, inits = [], []

    def const_of(name: str) -> np.ndarray:
        name = _name(name)
        while name not in consts and nodes[name].op == "Identity":
            name = _name(nodes[name].inputs[0])
        if name not in consts:
            raise GraphError(f"{name} is not a constant")
        return consts[name]

    def init(name: str, value: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(value), name))
        return name

    def src(name: str) -> str:
        name = _name(name)
        return alias.get(name, name)

    for name, node in nodes.items():
        if name not in keep or name == INPUT_NODE:
            continue
        if node.op == "Const":
            consts[name] = node.value()
            continue
        if node.op == "Identity":
            if _name(node.inputs[0]) not in consts:
                alias[name] = src(node.inputs[0])
            continue
        out_nodes += _convert(node, name, src, const_of, init, helper)
    outputs = [
        helper.make_tensor_value_info(src(o), TensorProto.FLOAT, ["N", "C", "H", "W"])
        for o in BOX_OUTPUTS + CLASS_OUTPUTS
    ]
    graph = helper.make_graph(
        out_nodes,
        "ssdlite",
        [helper.make_tensor_value_info(PLACEHOLDER, TensorProto.FLOAT, INPUT_SHAPE)],
        outputs,
        inits,
    )
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="person_following"
    )
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model.SerializeToString()


def export_file(frozen_pb: Path, out: Path) -> None:
    """Write the ONNX of ``frozen_pb`` to ``out`` (atomically)."""
    write_atomic(out, export(frozen_pb.read_bytes()))


def _name(ref: str) -> str:
    """A node input reference without control-dependency mark or output index."""
    return ref.lstrip("^").split(":")[0]


def _conv_attrs(node: Node) -> dict:
    strides = node.ints("strides") or [1, 1, 1, 1]
    dilations = node.ints("dilations") or [1, 1, 1, 1]
    if node.string("data_format") not in ("", "NHWC"):
        raise GraphError(f"{node.name}: data_format {node.string('data_format')} unsupported")
    padding = node.string("padding")
    if padding not in ("SAME", "VALID"):
        raise GraphError(f"{node.name}: padding {padding!r} unsupported")
    return {
        "strides": strides[1:3],
        "dilations": dilations[1:3],
        "auto_pad": "SAME_UPPER" if padding == "SAME" else "VALID",
    }


def _convert(node: Node, name: str, src, const_of, init, helper) -> list:  # noqa: ANN001
    """ONNX nodes for one TensorFlow node (weights go in as initializers)."""
    op = node.op
    if op in ("Conv2D", "DepthwiseConv2dNative"):
        k = const_of(node.inputs[1])
        if op == "Conv2D":
            w, group = k.transpose(3, 2, 0, 1), 1  # HWIO -> OIHW
        else:
            h, w_, c, m = k.shape  # H x W x C x multiplier -> (C*M) x 1 x H x W, group C
            w, group = k.transpose(2, 3, 0, 1).reshape(c * m, 1, h, w_), c
        conv_in = [src(node.inputs[0]), init(f"{name}/W", w)]
        return [
            helper.make_node(
                "Conv",
                conv_in,
                [name],
                name=name,
                kernel_shape=list(w.shape[2:]),
                group=group,
                **_conv_attrs(node),
            )  # fmt: skip
        ]
    if op in ("FusedBatchNorm", "FusedBatchNormV3"):
        params = [init(f"{name}/{i}", const_of(node.inputs[i])) for i in range(1, 5)]
        return [
            helper.make_node(
                "BatchNormalization",
                [src(node.inputs[0]), *params],
                [name],
                name=name,
                epsilon=node.float("epsilon", 1e-3),
            )  # fmt: skip
        ]
    if op == "Relu6":
        lo = init(f"{name}/min", np.array(0.0, np.float32))
        hi = init(f"{name}/max", np.array(6.0, np.float32))
        return [helper.make_node("Clip", [src(node.inputs[0]), lo, hi], [name], name=name)]
    if op == "BiasAdd":
        b = const_of(node.inputs[1]).reshape(1, -1, 1, 1)
        return [
            helper.make_node("Add", [src(node.inputs[0]), init(f"{name}/b", b)], [name], name=name)
        ]
    if op == "Add" or op == "AddV2":
        return [helper.make_node("Add", [src(i) for i in node.inputs], [name], name=name)]
    raise GraphError(f"{name}: op {op} is not supported by this exporter")

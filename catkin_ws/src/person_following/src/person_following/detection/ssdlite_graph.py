"""The text graph description that lets cv2.dnn run the pedestrian SSDLite's frozen graph.

The package ships a TensorFlow object-detection export: a MobileNetV2 feature
extractor and six SSD box predictors, wrapped in a preprocessing map and a
postprocessing (anchor generation, decode, NMS) built of TensorFlow control flow
that cv2.dnn cannot run. No TensorFlow is needed here: OpenCV dumps the binary
GraphDef as text (``cv2.dnn.writeTextGraph``); this module keeps only the nodes
from the feature extractor's input to the twelve predictor convolutions, feeds
them from a placeholder, and writes that as the text graph. cv2.dnn then reads
the weights from the original .pb by node name (readNetFromTensorflow(pb, pbtxt)).
The preprocessing (resize to 300x300, x * 2/255 - 1) and the postprocessing are
ssdlite.py's, in numpy.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import cv2

from .base import DetectorError
from .files import write_atomic

VERSION = 1  # bump when the pruning changes, so cached text graphs are rebuilt
INPUT_NODE = "FeatureExtractor/MobilenetV2/MobilenetV2/input"
PLACEHOLDER = "image"
PREDICTORS = 6
# Per predictor: the box regression (4 per anchor) and class logit (2 per anchor) heads;
# cv2.dnn fuses each BiasAdd into its Conv2D, so the outputs carry the Conv2D names.
_HEADS = ("BoxEncodingPredictor", "ClassPredictor")
BOX_OUTPUTS, CLASS_OUTPUTS = (
    tuple(f"BoxPredictor_{i}/{head}/BiasAdd" for i in range(PREDICTORS)) for head in _HEADS
)
NET_OUTPUTS = tuple(f"BoxPredictor_{i}/{head}/Conv2D" for head in _HEADS for i in range(PREDICTORS))

_NODE = re.compile(r"^node \{\n.*?^\}\n", re.S | re.M)
_NAME = re.compile(r'^  name: "([^"]+)"', re.M)
_OP = re.compile(r'^  op: "([^"]+)"', re.M)
_INPUT = re.compile(r'^  input: "\^?([^":]+)(?::\d+)?"', re.M)


def prune(text: str) -> str:
    """The text graph reduced to what computes the predictor outputs from the placeholder."""
    blocks = {}
    inputs = {}
    for block in _NODE.findall(text):
        name = _NAME.search(block).group(1)
        blocks[name] = block
        inputs[name] = _INPUT.findall(block)
    missing = [n for n in (INPUT_NODE, *BOX_OUTPUTS, *CLASS_OUTPUTS) if n not in blocks]
    if missing:
        raise DetectorError(f"not the expected SSDLite graph: no node {missing[0]}")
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
        raise DetectorError("SSDLite graph: the predictors depend on pre/postprocessing nodes")
    placeholder = (
        f'node {{\n  name: "{PLACEHOLDER}"\n  op: "Placeholder"\n'
        '  attr {\n    key: "dtype"\n    value {\n      type: DT_FLOAT\n    }\n  }\n}\n'
    )
    entry = (
        f'node {{\n  name: "{INPUT_NODE}"\n  op: "Identity"\n  input: "{PLACEHOLDER}"\n'
        '  attr {\n    key: "T"\n    value {\n      type: DT_FLOAT\n    }\n  }\n}\n'
    )
    # Weights stay out of the text: cv2.dnn takes every Const from the .pb by name (a
    # Const in both is a duplicate layer), so the text names the Const itself, not its
    # "/read" Identity. File order is kept: the dump lists every node after its inputs.
    consts = {n for n in keep if _op(blocks[n]) == "Const"}
    reads = {n for n in keep if _op(blocks[n]) == "Identity" and set(inputs[n]) <= consts}
    body = []
    for name, block in blocks.items():
        if name not in keep or name == INPUT_NODE or name in consts or name in reads:
            continue
        for read in set(inputs[name]) & reads:
            block = block.replace(f'input: "{read}"', f'input: "{inputs[read][0]}"')
        body.append(block)
    return placeholder + entry + "".join(body)


def _op(block: str) -> str:
    return _OP.search(block).group(1)


def write_text_graph(frozen_pb: Path, out: Path) -> None:
    """Derive the pruned text graph of ``frozen_pb`` into ``out`` (atomically)."""
    with tempfile.TemporaryDirectory() as tmp:
        dump = Path(tmp) / "full.pbtxt"
        try:
            cv2.dnn.writeTextGraph(str(frozen_pb), str(dump))
        except cv2.error as exc:
            raise DetectorError(f"cannot read {frozen_pb}: {exc.msg.strip()}") from None
        text = dump.read_text()
    write_atomic(out, prune(text).encode())

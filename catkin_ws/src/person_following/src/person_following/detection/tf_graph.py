"""A frozen TensorFlow GraphDef read without TensorFlow: nodes, attributes, constant tensors.

Protocol-buffer wire format (varints, length-delimited fields) decoded here for the
few messages a frozen graph uses; the field numbers are those of TensorFlow's public
schemas (graph.proto, node_def.proto, attr_value.proto, tensor.proto, tensor_shape.proto):

    GraphDef     1: node (NodeDef)*
    NodeDef      1: name  2: op  3: input*  5: attr (map entry: 1 key, 2 AttrValue)
    AttrValue    1: list  2: s  3: i  4: f  5: b  6: type  7: shape  8: tensor
    ListValue    2: s*  3: i* (packed)  4: f* (packed)
    TensorProto  1: dtype  2: tensor_shape  4: tensor_content  5: float_val*  7: int_val*
    TensorShape  2: dim (1: size)
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from .base import DetectorError

# TensorFlow DataType enum values -> numpy (only what a detection graph's constants use).
DTYPES = {1: np.float32, 3: np.int32, 9: np.int64}


class GraphError(DetectorError):
    """The bytes are not a GraphDef this reader understands."""


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(buf):
            raise GraphError("truncated varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7


def fields(buf: bytes) -> Iterator[tuple[int, int | bytes]]:
    """(field number, value) of a message: ints for varint/fixed fields, bytes otherwise."""
    pos = 0
    while pos < len(buf):
        key, pos = _varint(buf, pos)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, pos = _varint(buf, pos)
        elif wire == 2:
            size, pos = _varint(buf, pos)
            value = buf[pos : pos + size]
            pos += size
        elif wire == 5:
            value = struct.unpack_from("<I", buf, pos)[0]
            pos += 4
        elif wire == 1:
            value = struct.unpack_from("<Q", buf, pos)[0]
            pos += 8
        else:
            raise GraphError(f"unsupported wire type {wire}")
        yield number, value


def _packed_varints(value: int | bytes) -> list[int]:
    if isinstance(value, int):
        return [value]
    out, pos = [], 0
    while pos < len(value):
        v, pos = _varint(value, pos)
        out.append(v - (1 << 64) if v >= 1 << 63 else v)
    return out


def _floats(value: int | bytes) -> list[float]:
    if isinstance(value, int):
        return [struct.unpack("<f", struct.pack("<I", value))[0]]
    return list(np.frombuffer(value, "<f4"))


def tensor(buf: bytes) -> np.ndarray:
    """A TensorProto as a numpy array."""
    dtype, dims, content, floats, ints = 1, [], b"", [], []
    for number, value in fields(buf):
        if number == 1:
            dtype = value
        elif number == 2:
            for n, dim in fields(value):
                if n == 2:
                    dims.append(next((v for k, v in fields(dim) if k == 1), 0))
        elif number == 4:
            content = value
        elif number == 5:
            floats += _floats(value)
        elif number == 7:
            ints += _packed_varints(value)
    if dtype not in DTYPES:
        raise GraphError(f"tensor dtype {dtype} not supported")
    np_type = DTYPES[dtype]
    count = int(np.prod(dims)) if dims else 1
    if content:
        arr = np.frombuffer(content, np.dtype(np_type).newbyteorder("<")).astype(np_type)
    else:
        vals = floats if np_type == np.float32 else ints
        # A constant filled with one value stores it once.
        arr = (
            np.full(count, vals[0] if vals else 0, np_type)
            if len(vals) <= 1
            else np.array(vals, np_type)
        )
    return arr.reshape(dims) if dims else arr.reshape(())


@dataclass
class Node:
    """One NodeDef: attributes kept raw (AttrValue bytes) and decoded on demand."""

    name: str
    op: str
    inputs: list[str] = field(default_factory=list)
    attrs: dict[str, bytes] = field(default_factory=dict)

    def attr(self, key: str) -> dict[int, list]:
        """The attribute's AttrValue fields: number -> values (lists for list fields)."""
        out: dict[int, list] = {}
        for number, value in fields(self.attrs.get(key, b"")):
            out.setdefault(number, []).append(value)
        return out

    def ints(self, key: str) -> list[int]:
        lst = self.attr(key).get(1)
        if not lst:
            return []
        return [v for n, raw in fields(lst[0]) if n == 3 for v in _packed_varints(raw)]

    def string(self, key: str) -> str:
        return self.attr(key).get(2, [b""])[0].decode()

    def float(self, key: str, default: float) -> float:
        vals = self.attr(key).get(4)
        return _floats(vals[0])[0] if vals else default

    def value(self) -> np.ndarray:
        """The tensor of a Const node."""
        raw = self.attr("value").get(8)
        if not raw:
            raise GraphError(f"node {self.name} has no tensor value")
        return tensor(raw[0])


def read_graph(data: bytes) -> dict[str, Node]:
    """The nodes of a serialized GraphDef by name, in file order."""
    nodes: dict[str, Node] = {}
    for number, raw in fields(data):
        if number != 1:
            continue
        node = Node("", "")
        for n, value in fields(raw):
            if n == 1:
                node.name = value.decode()
            elif n == 2:
                node.op = value.decode()
            elif n == 3:
                node.inputs.append(value.decode())
            elif n == 5:
                entry = dict(fields(value))
                node.attrs[entry.get(1, b"").decode()] = entry.get(2, b"")
        nodes[node.name] = node
    if not nodes:
        raise GraphError("no nodes: not a GraphDef")
    return nodes

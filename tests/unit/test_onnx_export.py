"""The darknet -> ONNX exporter against OpenCV's own darknet reader, layer for layer."""

from __future__ import annotations

import cv2
import numpy as np
import onnxruntime as ort
import pytest
from person_following.detection import darknet_export as dx
from person_following.detection.prepare import default_model_paths

# A small network with every layer kind yolov3-tiny and yolov4-tiny use: route
# groups/group_id (v4-tiny's CSP split), darknet's stride-1 maxpool (asymmetric
# pad), upsample, a two-input route, two yolo heads, scale_x_y.
TINY_CFG = """
[net]
width=64
height=64
channels=3

[convolutional]
batch_normalize=1
filters=8
size=3
stride=1
pad=1
activation=leaky

[maxpool]
size=2
stride=2

[convolutional]
batch_normalize=1
filters=16
size=3
stride=1
pad=1
activation=leaky

[route]
layers=-1
groups=2
group_id=1

[convolutional]
batch_normalize=1
filters=8
size=3
stride=1
pad=1
activation=leaky

[route]
layers = -1,-2

[convolutional]
batch_normalize=1
filters=16
size=1
stride=1
pad=1
activation=leaky

[route]
layers=-5,-1

[maxpool]
size=2
stride=2

[maxpool]
size=2
stride=1

[convolutional]
batch_normalize=1
filters=32
size=3
stride=1
pad=1
activation=leaky

[convolutional]
size=1
stride=1
pad=1
filters=21
activation=linear

[yolo]
mask = 3,4,5
anchors = 10,14, 23,27, 37,58, 81,82, 135,169, 344,319
classes=2
num=6
scale_x_y = 1.05

[route]
layers = -4

[convolutional]
batch_normalize=1
filters=8
size=1
stride=1
pad=1
activation=leaky

[upsample]
stride=2

[route]
layers = -1, 6

[convolutional]
size=1
stride=1
pad=1
filters=21
activation=linear

[yolo]
mask = 0,1,2
anchors = 10,14, 23,27, 37,58, 81,82, 135,169, 344,319
classes=2
num=6
"""
# (filters, input channels, kernel, batch norm) of TINY_CFG's convolutions, in order.
TINY_CONVS = [(8, 3, 3, 1), (16, 8, 3, 1), (8, 8, 3, 1), (16, 16, 1, 1), (32, 32, 3, 1),
              (21, 32, 1, 0), (8, 32, 1, 1), (21, 24, 1, 0)]  # fmt: skip


def tiny_weights(seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    parts = [np.array([0, 2, 0], np.int32).tobytes(), np.array([0], np.uint64).tobytes()]
    for filters, channels, k, bn in TINY_CONVS:
        parts.append(rng.normal(0, 0.1, filters).astype(np.float32).tobytes())  # biases
        if bn:
            parts.append(rng.uniform(0.5, 1.5, filters).astype(np.float32).tobytes())  # scales
            parts.append(rng.normal(0, 0.1, filters).astype(np.float32).tobytes())  # mean
            parts.append(rng.uniform(0.5, 2.0, filters).astype(np.float32).tobytes())  # var
        w = rng.normal(0, 1.0 / np.sqrt(channels * k * k), filters * channels * k * k)
        parts.append(w.astype(np.float32).tobytes())
    return b"".join(parts)


def _session(blob: bytes) -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    return ort.InferenceSession(blob, so, providers=["CPUExecutionProvider"])


def _opencv_heads(net: cv2.dnn.Net, image: np.ndarray, size_wh: tuple[int, int]) -> list:
    """OpenCV's raw yolo-head logits: the conv just before each yolo layer's permute."""
    names = net.getLayerNames()
    heads = [names[i - 1] for i, n in enumerate(names) if n.startswith("permute_")]
    net.setInput(cv2.dnn.blobFromImage(image, 1 / 255.0, size_wh, swapRB=True, crop=False))
    return list(net.forward(heads))


def _ours(sess: ort.InferenceSession, image: np.ndarray, size_wh: tuple[int, int]) -> list:
    resized = cv2.resize(image, size_wh)
    return sess.run(None, {"images": resized.transpose(2, 0, 1)[None].astype(np.float32)})


@pytest.fixture(scope="module")
def photo():
    return cv2.imread("/usr/share/darknet/data/person.jpg")


def test_tiny_network_matches_opencv_darknet(tmp_path, photo):
    weights = tiny_weights()
    (tmp_path / "t.cfg").write_text(TINY_CFG)
    (tmp_path / "t.weights").write_bytes(weights)
    blob, meta = dx.export(TINY_CFG, weights)
    net = cv2.dnn.readNetFromDarknet(str(tmp_path / "t.cfg"), str(tmp_path / "t.weights"))
    # A non-square input too: the export's H and W are symbolic.
    for size in [(64, 64), (96, 64)]:
        want = _opencv_heads(net, photo, size)
        got = _ours(_session(blob), photo, size)
        assert [g.shape for g in got] == [w.shape for w in want]
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=1e-3, atol=1e-3)
    assert [h["stride"] for h in meta["heads"]] == [4, 2]
    assert meta["heads"][0]["anchors_px"] == [[81, 82], [135, 169], [344, 319]]
    assert meta["heads"][0]["scale_x_y"] == pytest.approx(1.05)


def test_yolov3_tiny_export_matches_opencv(photo):
    weights, cfg = default_model_paths()
    blob, meta = dx.export(cfg.read_text(), weights.read_bytes())
    net = cv2.dnn.readNetFromDarknet(str(cfg), str(weights))
    want = _opencv_heads(net, photo, (416, 416))
    got = _ours(_session(blob), photo, (416, 416))
    for g, w in zip(got, want, strict=True):
        assert g.shape == w.shape
        np.testing.assert_allclose(g, w, rtol=1e-3, atol=2e-3)
    assert meta["trained_size_px"] == [416, 416] and meta["input_multiple_px"] == 32


def test_darknet_maxpool_padding_is_right_and_bottom():
    # size=2 stride=1 (yolov3-tiny's 13x13 pool) keeps the size: pad 0 before, 1 after.
    assert dx._pool_pads(2, 1, 1) == [0, 0, 1, 1]
    assert dx._pool_pads(2, 2, 1) == [0, 0, 1, 1]
    assert dx._pool_pads(3, 1, 2) == [1, 1, 1, 1]


@pytest.mark.parametrize(
    ("cfg", "weights", "match"),
    [
        ("[convolutional]\nfilters=2\n", b"\0" * 100, r"\[net\]"),
        ("[net]\n[convolutional]\nfilters=4\nsize=1\n[yolo]\n", b"\0" * 16, "too short"),
        ("[net]\n[convolutional]\nfilters=2\nsize=1\nactivation=mish\n", b"\0" * 100, "mish"),
        ("[net]\n[local]\n", b"\0" * 20, "not supported"),
        ("[net]\nwidth=64\nthis is not cfg\n", b"\0" * 20, "key=value"),
    ],
)
def test_bad_cfg_or_weights_raise_export_error(cfg, weights, match):
    with pytest.raises(dx.ExportError, match=match):
        dx.export(cfg, weights)


def test_leftover_weights_are_an_error():
    with pytest.raises(dx.ExportError, match="does not use"):
        dx.export(TINY_CFG, tiny_weights() + b"\0" * 8)


def test_export_files_writes_atomically_with_source_shas(tmp_path):
    (tmp_path / "t.cfg").write_text(TINY_CFG)
    (tmp_path / "t.weights").write_bytes(tiny_weights())
    meta = dx.export_files(tmp_path / "t.cfg", tmp_path / "t.weights", tmp_path / "out" / "t.onnx")
    assert dx.read_meta(tmp_path / "out" / "t.onnx") == meta
    assert len(meta["source"]["weights_sha256"]) == 64
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["t.onnx"]
    assert (
        dx.main([str(tmp_path / "t.cfg"), str(tmp_path / "t.weights"), str(tmp_path / "c.onnx")])
        == 0
    )
    assert dx.main([str(tmp_path / "t.cfg"), str(tmp_path / "nope"), str(tmp_path / "d.onnx")]) == 1

"""The onnxruntime backends against the cv2.dnn reference, on real photos and bag frames."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from person_following.detection import DetectorConfig, DetectorError, files, make_detector, prepare
from person_following.detection import yolo_onnx as ob
from person_following.tools.quality import edge_diff_px, match

PHOTOS = Path("/usr/share/darknet/data")
BAGS = Path(__file__).resolve().parents[2] / "bags"


def frames() -> list[np.ndarray]:
    """The darknet photos plus 640x480 compositions of the woman at several places and sizes."""
    out = [cv2.imread(str(p)) for p in sorted(PHOTOS.glob("*.jpg"))]
    person = cv2.imread(str(PHOTOS / "person.jpg"))
    for shift, scale in [(0, 1.0), (-150, 1.0), (160, 1.0), (0, 0.6), (100, 0.45)]:
        small = cv2.resize(person, None, fx=scale, fy=scale)
        frame = np.zeros((480, 640, 3), np.uint8)
        h, w = small.shape[:2]
        y, x = (480 - h) // 2, (640 - w) // 2
        frame[y : y + h, x : x + w] = small
        out.append(np.roll(frame, shift, axis=1))
    return out


@pytest.fixture(scope="module")
def ref():
    return make_detector(DetectorConfig(threads=2))


def _detector(backend: str, letterbox: bool):
    return make_detector(DetectorConfig(backend=backend, threads=2, extra={"letterbox": letterbox}))


@pytest.mark.parametrize(
    ("backend", "letterbox", "tol_px"),
    [
        ("onnxruntime", False, 1),  # same geometry as cv2.dnn: the same answer
        ("onnxruntime-int8", False, 6),
        ("onnxruntime", True, 16),  # aspect kept: the net sees a different image
    ],
)
def test_same_people_as_opencv(ref, backend, letterbox, tol_px):
    det = _detector(backend, letterbox)
    for frame in frames():
        want, got = ref.detect(frame), det.detect(frame)
        strong = [d for d in want if d.score > 0.6]  # borderline ones may flip either way
        pairs = match(want, got, 0.5)
        assert {i for i, _ in pairs} >= {want.index(d) for d in strong}
        for i, j in pairs:
            assert edge_diff_px(want[i].box_tlwh, got[j].box_tlwh) <= tol_px
        if not letterbox and backend == "onnxruntime":
            assert len(got) == len(want)
            for i, j in pairs:
                assert got[j].score == pytest.approx(want[i].score, abs=1e-3)


def test_woman_in_person_jpg_as_the_reference_sees_her():
    det = make_detector(DetectorConfig(backend="onnxruntime"))
    found = det.detect(cv2.imread(str(PHOTOS / "person.jpg")))
    assert len(found) == 1 and found[0].score > 0.9
    x, y, w, h = found[0].box_tlwh
    assert 150 < x < 220 and 250 < h < 330 and w < h / 2
    assert det.detect(np.zeros((480, 640, 3), np.uint8)) == []


@pytest.mark.skipif(not (BAGS / "walk.bag").is_file(), reason="bags/walk.bag not built")
def test_bag_frames_agree(ref):
    from person_following.tools.framesets import read_bag

    det = _detector("onnxruntime", letterbox=False)
    for f in read_bag(BAGS / "walk.bag")[::15]:
        img = f.decode()
        want, got = ref.detect(img), det.detect(img)
        pairs = match(want, got, 0.5)
        assert len(pairs) == len(want) == len(got)
        assert all(edge_diff_px(want[i].box_tlwh, got[j].box_tlwh) <= 1 for i, j in pairs)


def test_letterbox_geometry_and_bounded_cache():
    det = make_detector(DetectorConfig(backend="onnxruntime", threads=1, extra={"letterbox": True}))
    yolo = det
    assert yolo.net_size(640, 480) == (416, 320)
    assert yolo.net_size(480, 640) == (320, 416)
    assert yolo.net_size(640, 424) == (416, 288)
    for w in range(64, 64 + 32 * (ob.MAX_GEOMETRIES + 2), 32):
        det.detect(np.zeros((48, w, 3), np.uint8))
        assert len(yolo._geometries) <= ob.MAX_GEOMETRIES


def test_hot_path_reuses_its_buffers():
    det = make_detector(DetectorConfig(backend="onnxruntime", threads=1))
    frame = cv2.imread(str(PHOTOS / "person.jpg"))
    geo = det.infer(frame)
    blob, outs = geo.blob.ctypes.data, [o.ctypes.data for o in geo.outputs]
    first = [o.copy() for o in geo.outputs]
    geo2 = det.infer(frame)
    assert geo2.blob.ctypes.data == blob and [o.ctypes.data for o in geo2.outputs] == outs
    for a, b in zip(first, geo2.outputs, strict=True):
        np.testing.assert_array_equal(a, b)  # outputs land in the bound buffers


def test_nms_keeps_best_and_drops_overlaps():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [50, 50, 10, 10], [0, 0, 10, 10]])
    scores = np.array([0.5, 0.9, 0.7, 0.9])
    assert ob.nms_tlwh(boxes, scores, 0.3) == [1, 2]
    assert ob.nms_tlwh(boxes, scores, 1.0) == [1, 3, 2, 0]


def test_cache_is_keyed_by_the_files(tmp_path, monkeypatch):
    monkeypatch.setenv(files.CACHE_ENV, str(tmp_path / "cache"))
    weights, cfg = prepare.default_model_paths()
    path = prepare.prepare_model(weights, cfg, "fp32")
    assert path.parent == tmp_path / "cache" and path.is_file()
    assert prepare.prepare_model(weights, cfg, "fp32") == path  # second call: no re-export
    copy = tmp_path / "other.weights"
    copy.write_bytes(weights.read_bytes()[:-4] + b"\0\0\0\0")
    assert prepare.derived_model_path(copy, cfg) != path
    with pytest.raises(DetectorError, match="precision"):
        prepare.derived_model_path(weights, cfg, "fp16")


def test_onnx_without_our_metadata_is_refused(tmp_path):
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 8, 8])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3, 8, 8])
    g = helper.make_graph([helper.make_node("Identity", ["images"], ["y"])], "g", [x], [y])
    model = helper.make_model(g, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(tmp_path / "foreign.onnx"))
    with pytest.raises(DetectorError, match="metadata"):
        make_detector(DetectorConfig(model=str(tmp_path / "foreign.onnx"), backend="onnxruntime"))
    with pytest.raises(DetectorError, match="int8"):
        make_detector(
            DetectorConfig(model=str(tmp_path / "foreign.onnx"), backend="onnxruntime-int8")
        )


def test_bad_backend_is_named():
    with pytest.raises(DetectorError, match="backend"):
        make_detector(DetectorConfig(backend="tensorrt"))


@pytest.mark.parametrize("frame", [np.zeros((0, 0, 3), np.uint8), np.zeros((480, 640), np.uint8)])
def test_unusable_frames_raise(frame):
    with pytest.raises(DetectorError):
        make_detector(DetectorConfig(backend="onnxruntime")).detect(frame)

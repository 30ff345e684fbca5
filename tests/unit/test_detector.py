"""The real YOLOv3-tiny on real photos that install offline (Debian's darknet package)."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from person_following.detection import DetectorConfig, DetectorError, make_detector
from person_following.detection import prepare as det

PHOTOS = Path("/usr/share/darknet/data")


@pytest.fixture(scope="module")
def yolo():
    return make_detector()


def test_finds_the_woman_in_person_jpg(yolo):
    found = yolo.detect(cv2.imread(str(PHOTOS / "person.jpg")))
    assert len(found) == 1
    x, y, w, h = found[0].box_tlwh
    assert found[0].score > 0.9
    # She stands left of centre, taller than wide (the dog and horse are not people).
    assert 150 < x < 220 and 250 < h < 330 and w < h / 2


@pytest.mark.parametrize("photo", ["dog.jpg", "giraffe.jpg", "horses.jpg", "eagle.jpg"])
def test_nobody_in_photos_without_people(yolo, photo):
    assert yolo.detect(cv2.imread(str(PHOTOS / photo))) == []


def test_blank_frame_has_nobody(yolo):
    assert yolo.detect(np.zeros((480, 640, 3), np.uint8)) == []


@pytest.mark.parametrize(
    "frame", [np.zeros((0, 0, 3), np.uint8), np.zeros((480, 640), np.uint8), "x"]
)
def test_unusable_frames_raise_detector_error(yolo, frame):
    with pytest.raises(DetectorError):
        yolo.detect(frame)


def test_default_model_is_verified_by_sha256():
    weights, cfg = det.default_model_paths(verify=True)
    assert weights.stat().st_size == 35_434_956 and cfg.suffix == ".cfg"


def test_corrupt_model_names_the_setup_command(tmp_path, monkeypatch):
    # A copy of the model folder with a truncated weights file.
    weights, cfg = det.default_model_paths(verify=False)
    (tmp_path / cfg.name).write_bytes(cfg.read_bytes())
    (tmp_path / weights.name).write_bytes(weights.read_bytes()[:1000])
    monkeypatch.setattr(det, "default_model_dir", lambda: tmp_path)
    with pytest.raises(DetectorError, match="corrupt.*make setup"):
        make_detector()


def test_missing_model_names_the_setup_command(tmp_path, monkeypatch):
    monkeypatch.setattr(det, "default_model_dir", lambda: tmp_path)
    with pytest.raises(DetectorError, match="missing.*make setup"):
        make_detector()


def test_other_darknet_files_go_through_the_same_path(tmp_path):
    weights, cfg = det.default_model_paths()
    with pytest.raises(DetectorError, match="cfg not found"):
        make_detector(DetectorConfig(model=str(weights), config=str(tmp_path / "none.cfg")))
    yolo = make_detector(DetectorConfig(model=str(weights), config=str(cfg), input_size_px=320))
    assert yolo.detect(cv2.imread(str(PHOTOS / "person.jpg")))
    bad = tmp_path / "garbage.weights"
    bad.write_bytes(b"\0" * 100)
    (tmp_path / "garbage.cfg").write_text("[net]\nwidth=416\n")
    with pytest.raises(DetectorError, match="cannot load model"):
        make_detector(DetectorConfig(model=str(bad)))


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        ({"input_size_px": 300}, "input_size_px"),
        ({"confidence": 1.5}, "confidence"),
        ({"nms": float("nan")}, "nms"),
        ({"model": "/nonexistent.weights"}, "not found"),
    ],
)
def test_bad_detector_config(cfg, match):
    with pytest.raises(DetectorError, match=match):
        make_detector(DetectorConfig(**cfg))

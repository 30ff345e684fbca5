"""Every detector family behind the one interface, on real photos that install offline."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from person_following.detection import (
    DETECTORS,
    Detection,
    DetectorConfig,
    DetectorError,
    make_detector,
    prepare,
    ssdlite,
    tf_graph,
)

PHOTOS = Path("/usr/share/darknet/data")


@pytest.fixture(scope="module", params=DETECTORS)
def family(request):
    return make_detector(DetectorConfig(detector=request.param, threads=2))


def test_each_family_finds_the_woman_and_only_her(family):
    found = family.detect(cv2.imread(str(PHOTOS / "person.jpg")))
    assert len(found) == 1 and isinstance(found[0], Detection), family.backend
    x, y, w, h = found[0].box_tlwh
    # She stands left of centre, 250-330 px tall (the dog and the horse are not people).
    assert 140 < x < 230 and 240 < h < 340 and w < h / 1.5, family.backend
    for photo in ("dog.jpg", "giraffe.jpg", "horses.jpg", "eagle.jpg"):
        assert family.detect(cv2.imread(str(PHOTOS / photo))) == [], (family.backend, photo)
    assert family.detect(np.zeros((480, 640, 3), np.uint8)) == []


@pytest.mark.parametrize("frame", [np.zeros((0, 0, 3), np.uint8), np.zeros((480, 640), np.uint8)])
def test_each_family_refuses_unusable_frames(family, frame):
    with pytest.raises(DetectorError):
        family.detect(frame)


def test_ssdlite_matches_the_papers_yolo_box_on_person_jpg():
    photo = cv2.imread(str(PHOTOS / "person.jpg"))
    yolo = make_detector(DetectorConfig(detector="yolo"))
    ssd = make_detector(DetectorConfig(detector="ssdlite", threads=1))
    (a,), (b,) = yolo.detect(photo), ssd.detect(photo)
    assert b.score > 0.9
    assert max(abs(p - q) for p, q in zip(a.box_tlwh, b.box_tlwh, strict=True)) < 12


def test_ssdlite_anchors_fit_its_predictors():
    anchors = ssdlite.anchors_cyxhw()
    # 19x19x3 + (10x10 + 5x5 + 3x3 + 2x2 + 1x1) x 6, the SSD layout the graph's heads have.
    assert anchors.shape == (1917, 4)
    assert np.all((anchors[:, :2] > 0) & (anchors[:, :2] < 1)) and np.all(anchors[:, 2:] > 0)


def test_confidence_threshold_is_honoured():
    photo = cv2.imread(str(PHOTOS / "person.jpg"))
    for name in DETECTORS:
        strict = make_detector(DetectorConfig(detector=name, confidence=0.999, threads=1))
        assert all(d.score >= 0.999 for d in strict.detect(photo)), name


def test_corrupt_or_missing_ssdlite_graph_names_the_setup(tmp_path, monkeypatch):
    monkeypatch.setattr(prepare, "package_dir", lambda *_: tmp_path)
    with pytest.raises(DetectorError, match="missing.*make setup"):
        make_detector(DetectorConfig(detector="ssdlite"))
    (tmp_path / prepare.SSDLITE_GRAPH).write_bytes(b"\x0a\x03abc")
    with pytest.raises(DetectorError, match="corrupt.*make setup"):
        make_detector(DetectorConfig(detector="ssdlite"))


def test_graph_reader_refuses_garbage():
    with pytest.raises(DetectorError):
        tf_graph.read_graph(b"\xff\xff\xff")
    with pytest.raises(DetectorError):
        tf_graph.read_graph(b"")


def test_graph_reader_decodes_a_constant():
    # A one-node GraphDef written by hand in the wire format: Const "c" = float32 [2] {1, 2}.
    content = np.array([1.0, 2.0], "<f4").tobytes()
    shape = b"\x12\x02\x08\x02"  # TensorShapeProto{dim {size: 2}}
    tensor = b"\x08\x01" + b"\x12" + bytes([len(shape)]) + shape + b"\x22\x08" + content
    attr_value = b"\x42" + bytes([len(tensor)]) + tensor
    entry = b"\x0a\x05value" + b"\x12" + bytes([len(attr_value)]) + attr_value
    node = b"\x0a\x01c" + b"\x12\x05Const" + b"\x2a" + bytes([len(entry)]) + entry
    graph = tf_graph.read_graph(b"\x0a" + bytes([len(node)]) + node)
    assert graph["c"].op == "Const"
    np.testing.assert_array_equal(graph["c"].value(), [1.0, 2.0])


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        ({"detector": "mediapipe"}, "detector must be one of"),
        ({"detector": "ssdlite", "confidence": 2.0}, "confidence"),
        ({"detector": "hog", "nms": -0.1}, "nms"),
        ({"threads": -1}, "threads"),
    ],
)
def test_bad_config_is_named(cfg, match):
    with pytest.raises(DetectorError, match=match):
        make_detector(DetectorConfig(**cfg))


def test_node_parameter_names_the_detector_and_its_calibration():
    from person_following import params

    with pytest.raises(params.ParamError, match=r"~detector must be one of"):
        params.validate(params.resolve({"detector": "mediapipe"}))
    # Each family ranges with its own calibration: its boxes are its own.
    yolo = params.calibration(params.resolve({"detector": "yolo"}))
    ssd = params.calibration(params.resolve({"detector": "ssdlite"}))
    assert yolo.focal_length_px != ssd.focal_length_px
    assert params.defaults()["detector"] in DETECTORS


def test_a_yolo_file_given_to_another_family_is_refused():
    from person_following import params

    weights, _ = prepare.default_model_paths()
    with pytest.raises(params.ParamError, match=r"~model .*detector to yolo"):
        params.validate(params.resolve({"detector": "ssdlite", "model": str(weights)}))
    # The paper's own files drop in with the paper's detector.
    params.validate(params.resolve({"detector": "yolo", "model": str(weights)}))


def _man_grey_alone(bag_name: str) -> list[tuple]:
    """(frame, his box) where man_grey is the only person in view, wholly."""
    from person_following.io.bagio import read_frames

    bag = Path(__file__).resolve().parents[2] / "bags" / bag_name
    alone = []
    for frame in read_frames(bag):
        seen = [p for p in frame.truth["people"] if p.get("box_tlwh") and p["visible"] >= 0.99]
        if len(seen) == 1 and seen[0]["name"] == "man_grey":
            alone.append((frame.frame_bgr, seen[0]["box_tlwh"]))
    return alone


def _found(det, img, box) -> bool:  # noqa: ANN001
    from person_following.boxes import iou_tlwh

    return any(iou_tlwh(d.box_tlwh, box) >= 0.5 for d in det.detect(img))


@pytest.mark.parametrize("second_pass", ["grey", "zoom", "tiles"])
def test_ssdlite_second_pass_finds_the_grey_man_the_colour_pass_misses(second_pass):
    """man_grey (a grey-scale photo composited into the colour street) standing alone,
    wholly in view, 3 m away in reenter.bag: the colour pass scores him below 0.4."""
    alone = _man_grey_alone("reenter.bag")
    assert len(alone) >= 5
    colour = make_detector(DetectorConfig(detector="ssdlite", threads=2))
    both = make_detector(
        DetectorConfig(detector="ssdlite", threads=2, extra={"second_pass": second_pass})
    )
    assert f"+{second_pass}" in both.backend

    frames = alone[:: max(1, len(alone) // 8)]
    by_colour = sum(_found(colour, img, box) for img, box in frames)
    by_both = sum(_found(both, img, box) for img, box in frames)
    assert by_both >= by_colour + len(frames) // 2, (by_colour, by_both, len(frames))


def test_the_zoom_and_the_tiles_find_the_far_man_the_whole_frame_passes_miss():
    """man_grey 4 m away crossing behind the target (crossing_behind.bag), 61 px wide: the
    whole frame at 300x300 gives him 29 px, and neither its colour nor its grey pass
    finds most of his views; the zoom and the tiles, twice the pixels, find most."""
    from person_following.io.bagio import read_frames

    bag = Path(__file__).resolve().parents[2] / "bags" / "crossing_behind.bag"
    views = []
    for frame in read_frames(bag):
        for p in frame.truth["people"]:
            if p["name"] == "man_grey" and p.get("box_tlwh") and p["visible"] >= 0.99:
                views.append((frame.frame_bgr, p["box_tlwh"]))
    views = views[::4]
    assert len(views) >= 15

    def share(second_pass: str) -> float:
        det = make_detector(
            DetectorConfig(detector="ssdlite", threads=2, extra={"second_pass": second_pass})
        )
        return sum(_found(det, img, box) for img, box in views) / len(views)

    grey, zoom, tiles = share("grey"), share("zoom"), share("tiles")
    assert grey <= 0.6 and zoom >= 0.75 and tiles >= 0.85, (grey, zoom, tiles)


def test_the_zoom_keeps_the_far_man_it_found_from_frame_to_frame():
    """man_grey 4 m away, wholly in view, in every consecutive frame of crossing_behind.bag:
    in some the whole frame scores him below the zoom's floor (0.03), or a background box
    outranks him; the zoom looks again where it found him a frame before and misses him in
    none. Looking at the best candidate alone, it missed 11 of these frames."""
    from person_following.boxes import iou_tlwh
    from person_following.io.bagio import read_frames

    bag = Path(__file__).resolve().parents[2] / "bags" / "crossing_behind.bag"
    zoom = make_detector(
        DetectorConfig(detector="ssdlite", threads=2, extra={"second_pass": "zoom"})
    )
    views = found = 0
    for frame in read_frames(bag):
        got = zoom.detect(frame.frame_bgr)  # every frame, in order, as the node does
        for p in frame.truth["people"]:
            if p["name"] == "man_grey" and p.get("box_tlwh") and p["visible"] >= 0.99:
                views += 1
                found += any(iou_tlwh(d.box_tlwh, p["box_tlwh"]) >= 0.3 for d in got)
    assert views >= 60
    assert found == views, (found, views)


def test_the_zoom_forgets_a_person_who_is_gone():
    """After a frame where the zoom found man_grey, a frame of the empty street: the
    square where he was is looked at again, holds nobody, and no box comes of it."""
    from person_following.boxes import iou_tlwh
    from person_following.io.bagio import read_frames

    bags = Path(__file__).resolve().parents[2] / "bags"
    street = cv2.resize(cv2.imread(str(bags / "backgrounds" / "street.jpg")), (640, 480))
    colour = make_detector(DetectorConfig(detector="ssdlite", threads=2))
    zoom = make_detector(
        DetectorConfig(detector="ssdlite", threads=2, extra={"second_pass": "zoom"})
    )
    assert colour.detect(street) == [] and zoom.detect(street) == []
    for frame in read_frames(bags / "crossing_behind.bag"):
        him = [p for p in frame.truth["people"] if p["name"] == "man_grey" and p.get("box_tlwh")]
        if not him or him[0]["visible"] < 0.99:
            continue
        box = him[0]["box_tlwh"]
        if any(iou_tlwh(d.box_tlwh, box) >= 0.3 for d in colour.detect(frame.frame_bgr)):
            continue
        if any(iou_tlwh(d.box_tlwh, box) >= 0.3 for d in zoom.detect(frame.frame_bgr)):
            break  # the zoom found him, and remembers where
    else:
        pytest.fail("the zoom found man_grey in no frame where the colour pass missed him")
    assert zoom.detect(street) == []
    assert zoom.detect(street) == []


def test_the_zoom_square_is_around_the_candidate_and_inside_the_frame():
    """The zoom's square: around the candidate, 1.5x its longer side, inside the frame."""
    from person_following.detection.ssdlite import zoom_square

    assert zoom_square((42, 198, 61, 200), 480, 640) == (0, 148, 300)  # kept inside
    assert zoom_square((300, 300, 20, 40), 480, 640) == (235, 245, 150)  # at least 150
    assert zoom_square((0, 0, 640, 480), 480, 640) == (80, 0, 480)  # at most the frame, centred


def test_the_crop_beside_a_found_person_is_narrow_and_inside_the_frame():
    """The look at a weak box overlapping a found one: twice its width, 1.5x its height,
    around it and inside the frame; what touches its inner sides was cut by it."""
    from person_following.detection.ssdlite import _cut_by_crop, beside_crop

    assert beside_crop((300, 197, 82, 279), 480, 640) == (259, 62, 164, 418)
    assert beside_crop((600, 300, 60, 200), 480, 640) == (520, 180, 120, 300)  # kept inside
    assert beside_crop((0, 0, 640, 480), 480, 640) == (0, 0, 640, 480)  # at most the frame
    crop = (259, 62, 164, 418)
    assert _cut_by_crop((259, 150, 60, 300), crop, 640)  # the nearer person, cut on the left
    assert _cut_by_crop((380, 150, 43, 300), crop, 640)  # ... on the right
    assert not _cut_by_crop((300, 197, 82, 279), crop, 640)  # the one looked at
    assert not _cut_by_crop((0, 150, 60, 300), (0, 0, 164, 480), 640)  # the frame's own side


def test_only_a_shorter_box_is_someone_behind_a_found_person():
    """A candidate for the crop beside someone found is farther than them: shorter. A box
    round her, or wider about her, overlaps and sticks out too, but is her again."""
    from person_following.detection.base import Detection
    from person_following.detection.ssdlite import _behind

    red = [Detection((203, 178, 163, 300), 0.96)]
    assert _behind((318, 201, 61, 264), red)  # the woman half behind her (partly_hidden)
    assert not _behind((100, 60, 236, 400), red)  # a box round her
    assert not _behind((250, 170, 150, 310), red)  # shifted, as tall as she is
    assert _behind((500, 100, 60, 400), red)  # overlaps nobody: nobody to be behind


def test_the_zoom_rescores_a_weak_box_and_adds_no_other():
    """A frame where the whole frame's pass scores man_grey below the threshold: with the
    zoom he is found, once, and everyone found without it is still found as before."""
    from person_following.boxes import iou_tlwh
    from person_following.io.bagio import read_frames

    bag = Path(__file__).resolve().parents[2] / "bags" / "reenter.bag"
    colour = make_detector(DetectorConfig(detector="ssdlite", threads=2))
    zoom = make_detector(
        DetectorConfig(detector="ssdlite", threads=2, extra={"second_pass": "zoom"})
    )
    checked = 0
    for frame in read_frames(bag):
        him = [p for p in frame.truth["people"] if p["name"] == "man_grey" and p.get("box_tlwh")]
        if not him or him[0]["visible"] < 0.99:
            continue
        plain = colour.detect(frame.frame_bgr)
        if any(iou_tlwh(d.box_tlwh, him[0]["box_tlwh"]) >= 0.3 for d in plain):
            continue
        got = zoom.detect(frame.frame_bgr)
        on_him = [d for d in got if iou_tlwh(d.box_tlwh, him[0]["box_tlwh"]) >= 0.3]
        assert len(on_him) == 1 and on_him[0].score >= 0.4
        assert len(got) == len(plain) + 1
        assert all(d in got for d in plain)
        checked += 1
        if checked == 5:
            break
    assert checked == 5


@pytest.mark.parametrize("second_pass", ["zoom", "tiles"])
def test_a_second_pass_adds_no_box_to_the_near_people(second_pass):
    """Near people (the real close-range photos, wider than a tile): each tile sees a part
    of them, cut by its inner edge or inside the whole frame's box, and the zoom finds
    nobody new beside them: the boxes are the whole frame's, unchanged."""
    import cv2
    import yaml

    root = Path(__file__).resolve().parents[1] / "data" / "closerange"
    spec = yaml.safe_load((root / "set.yaml").read_text())
    colour = make_detector(DetectorConfig(detector="ssdlite", threads=2))
    second = make_detector(
        DetectorConfig(detector="ssdlite", threads=2, extra={"second_pass": second_pass})
    )
    for item in spec["images"]:
        frame = cv2.imread(str(root / item["file"]))
        a = [d.box_tlwh for d in colour.detect(frame)]
        b = [d.box_tlwh for d in second.detect(frame)]
        assert b == a, (item["file"], a, b)


def test_a_bad_second_pass_is_named():
    from person_following import params

    with pytest.raises(
        params.ParamError, match=r"~second_pass must be one of zoom, tiles, grey, none"
    ):
        params.validate(params.resolve({"second_pass": "both"}))
    with pytest.raises(params.ParamError, match=r"unknown parameter\(s\): ~grey_pass"):
        params.resolve({"grey_pass": False})


def test_the_zoom_does_not_box_again_someone_the_whole_frame_found():
    """follow_sim's zig_zag, woman_blue standing 1.1 m ahead (tests/data/zoom_duplicate.jpg):
    the whole frame finds her at 0.94; a square round a weak box beside her found her
    again at 0.97, a second box on her (IoU 0.9) that the tracker made a second track
    and the look-alike rule her twin, so the robot stood still ("ambiguous")."""
    from person_following.boxes import iou_tlwh

    frame = cv2.imread(str(Path(__file__).resolve().parents[1] / "data" / "zoom_duplicate.jpg"))
    zoom = make_detector(  # the node's defaults: zoom_below = confidence
        DetectorConfig(
            detector="ssdlite",
            threads=2,
            confidence=0.4,
            extra={"second_pass": "zoom", "zoom_below": 0.4},
        )
    )
    (her,) = zoom.detect(frame)
    assert her.score > 0.9 and 140 <= her.box_tlwh[2] <= 170  # her whole body, ~150 px wide
    # The square itself still sees her: it is the merge that keeps one box of her.
    colour = make_detector(DetectorConfig(detector="ssdlite", threads=2, confidence=0.4))
    assert [iou_tlwh(d.box_tlwh, her.box_tlwh) > 0.9 for d in colour.detect(frame)] == [True]


def test_someone_half_behind_a_nearer_person_is_no_part_of_her():
    """bags/partly_hidden.bag: woman_blue walks in from 5 m behind woman_red, who stands at
    1.7 m and hides 25-50 % of her. Where she is nearer, the whole frame draws one box over
    both (woman_red's, 80 % of woman_blue's inside it), scores her own 0.01-0.08, and the
    square around it 0.26-0.46: the crop beside woman_red's box, which leaves woman_red
    mostly out, finds her at 0.9 and more. She sticks out of woman_red's box, so she is
    somebody, not a part of her (found in 3 of the 66 frames she is >= 60 % visible in
    with the square alone and the part rule; 51 with the square alone; now all 66)."""
    from person_following.boxes import iou_tlwh
    from person_following.detection.ssdlite import _part_of, _sticks_out
    from person_following.io.bagio import read_frames

    red = (205.0, 180.0, 140.0, 300.0)
    assert not _part_of((299.0, 210.0, 67.0, 219.0), red)  # beside her, 63 % inside
    assert _part_of((215.0, 190.0, 120.0, 140.0), red)  # her upper body
    merged = (203.0, 178.0, 163.0, 300.0)  # woman_red's box, drawn over both
    blue = (300.0, 197.0, 82.0, 279.0)
    assert _part_of(blue, merged) and _sticks_out(blue, merged)
    assert not _sticks_out((215.0, 190.0, 120.0, 140.0), red)
    zoom = make_detector(
        DetectorConfig(
            detector="ssdlite",
            threads=2,
            confidence=0.2,
            extra={"second_pass": "zoom", "zoom_below": 0.4},
        )
    )
    seen = found = strangers = 0
    for frame in read_frames(Path(__file__).resolve().parents[2] / "bags" / "partly_hidden.bag"):
        boxes = [d.box_tlwh for d in zoom.detect(frame.frame_bgr)]
        people = frame.truth["people"]
        strangers += sum(all(iou_tlwh(b, q["box_tlwh"]) < 0.3 for q in people) for b in boxes)
        blue = next(q for q in people if q["name"] == "woman_blue")
        if blue["visible"] >= 0.6:
            seen += 1
            found += any(iou_tlwh(b, blue["box_tlwh"]) >= 0.3 for b in boxes)
    assert seen == 66 and found == 66 and strangers == 0, (found, strangers)

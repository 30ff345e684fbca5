"""Appearance: the same person matches across range and position, someone else does not."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from person_following.sim.scene import Cutout, Person, SceneRenderer
from person_following.tracking import appearance as app

BAGS = Path(__file__).resolve().parents[2] / "bags"
CFG = app.AppearanceConfig()


@pytest.fixture(scope="module")
def render():
    bg = cv2.imread(str(BAGS / "backgrounds" / "street.jpg"))
    cast = {
        n: Cutout.load(BAGS / "people" / f"{n}.png", 1.7, name=n)
        for n in ("woman_blue", "woman_red", "man_grey")
    }
    renderer = SceneRenderer(bg, noise_sigma=3.0, brightness_jitter=0.05, seed=3)

    def look(name: str, lateral_m: float, distance_m: float, seed: int) -> np.ndarray:
        frame, truth = renderer.render([Person(cast[name], lateral_m, distance_m)], seed)
        frame = cv2.imdecode(cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 75])[1], 1)
        return app.describe(frame, truth[0].box_tlwh, CFG)

    return look


def test_descriptor_shape_and_normalisation(render):
    d = render("woman_blue", 0.0, 2.5, 0)
    assert d.shape == (len(CFG.parts), CFG.bins)
    assert d.sum(axis=1) == pytest.approx(np.ones(len(CFG.parts)), abs=1e-5)


@pytest.mark.parametrize(("lateral_m", "distance_m"), [(0.0, 2.5), (0.8, 3.5), (-0.5, 2.0)])
def test_same_person_matches_elsewhere_and_at_another_range(render, lateral_m, distance_m):
    ref = render("woman_blue", 0.0, 2.5, 0)
    assert app.similarity(ref, render("woman_blue", lateral_m, distance_m, 11)) > 0.85


@pytest.mark.parametrize("other", ["woman_red", "man_grey"])
def test_different_person_is_refused(render, other):
    # woman_red is the same woman mirrored with the jacket recoloured: a look-alike.
    ref = render("woman_blue", 0.0, 2.5, 0)
    sim = app.similarity(ref, render(other, 0.0, 2.5, 5))
    assert sim < 0.45


def test_missing_parts_and_boxes():
    frame = np.zeros((100, 100, 3), np.uint8)
    assert app.describe(frame, (200, 200, 10, 30), CFG) is None  # outside the frame
    assert app.describe(frame, (10, 10, 1, 1), CFG) is None  # too small
    assert app.similarity(None, np.ones((3, CFG.bins))) == 0.0


def test_grey_clothes_still_have_a_signature():
    dark = np.full((200, 80, 3), 40, np.uint8)
    light = np.full((200, 80, 3), 200, np.uint8)
    d_dark = app.describe(dark, (0, 0, 80, 200), CFG)
    d_light = app.describe(light, (0, 0, 80, 200), CFG)
    assert app.similarity(d_dark, d_dark) == pytest.approx(1.0)
    assert app.similarity(d_dark, d_light) < 0.1


def test_blend_moves_slowly_and_stays_normalised():
    a = np.zeros((3, CFG.bins), np.float32)
    a[:, 0] = 1.0
    b = np.zeros_like(a)
    b[:, 1] = 1.0
    mixed = app.blend(a, b, 0.1)
    assert mixed[:, 0] == pytest.approx(0.9) and mixed[:, 1] == pytest.approx(0.1)
    assert app.blend(None, b, 0.1) == pytest.approx(b)


def test_bad_config_is_named():
    with pytest.raises(app.AppearanceError, match="part"):
        app.AppearanceConfig(parts=((0.5, 0.2),))

"""The pinhole renderer's geometry, layering, clipping and determinism (no detector)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from person_following.sim.scene import (
    Camera,
    Cutout,
    Person,
    SceneError,
    SceneRenderer,
    load_cast,
    region_of,
)

ROOT = Path(__file__).resolve().parents[2]
PEOPLE_YAML = ROOT / "bags" / "people" / "people.yaml"
CAMERA = Camera(focal_length_px=450.0, width_px=640, height_px=480, height_m=1.4)


def solid_cutout(
    name: str, colour: tuple[int, int, int], w: int = 40, h: int = 170, height_m: float = 1.7
) -> Cutout:
    bgra = np.zeros((h, w, 4), np.uint8)
    bgra[..., :3] = colour
    bgra[..., 3] = 255
    return Cutout(name, bgra, height_m)


def renderer(**kw) -> SceneRenderer:
    return SceneRenderer(np.zeros((480, 640, 3), np.uint8), CAMERA, **kw)


def painted(frame: np.ndarray) -> tuple[int, int, int, int]:
    """(x, y, w, h) of the non-black pixels."""
    ys, xs = np.nonzero(frame.max(axis=2) > 127)
    return xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1


@pytest.mark.parametrize("distance_m", [3.0, 4.0, 5.5, 8.0])
def test_pixel_height_is_f_h_over_d(distance_m):
    person = solid_cutout("a", (255, 255, 255))
    frame, (truth,) = renderer().render([Person(person, 0.0, distance_m)])
    _, y, _, h = painted(frame)
    want_h = CAMERA.focal_length_px * person.height_m / distance_m
    assert abs(h - want_h) <= 1.0
    assert truth.box_tlwh[3] == h
    feet_y = CAMERA.cy_px + CAMERA.focal_length_px * CAMERA.height_m / distance_m
    assert abs(y + h - feet_y) <= 1.0
    assert truth.visible == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("lateral_m", [-1.0, -0.3, 0.0, 0.4, 1.2])
def test_lateral_offset_maps_to_column(lateral_m):
    distance = 4.0
    frame, (truth,) = renderer().render(
        [Person(solid_cutout("a", (255, 255, 255)), lateral_m, distance)]
    )
    x, _, w, _ = painted(frame)
    want_cx = CAMERA.cx_px - CAMERA.focal_length_px * lateral_m / distance
    assert abs(x + w / 2.0 - want_cx) <= 1.0
    assert truth.region == region_of(x + w / 2.0)


def test_regions_follow_the_paper_bounds():
    assert region_of(199.9) == "left"
    assert region_of(200.0) == region_of(320.0) == region_of(440.0) == "middle"
    assert region_of(440.1) == "right"


def test_nearer_person_is_drawn_over_farther():
    near = solid_cutout("near", (0, 0, 255))
    far = solid_cutout("far", (255, 0, 0))
    for people in (
        [Person(far, 0.0, 5.0, 1), Person(near, 0.0, 3.0, 2)],
        [Person(near, 0.0, 3.0, 2), Person(far, 0.0, 5.0, 1)],
    ):
        frame, truths = renderer().render(people)
        centre = frame[240, 320]
        assert tuple(centre) == (0, 0, 255)
        by_name = {t.name: t for t in truths}
        assert by_name["near"].visible == pytest.approx(1.0, abs=1e-3)
        # The far one is narrower than the near one at this range: wholly hidden.
        assert by_name["far"].visible < 0.01
    assert [t.id for t in truths] == [2, 1]  # truth comes back in input order


def test_clipped_at_image_edges():
    person = solid_cutout("a", (255, 255, 255))
    # Close up: taller than the frame; far left: partly off the side.
    frame, (truth,) = renderer().render([Person(person, 0.3, 0.5)])
    x, y, w, h = truth.box_tlwh
    assert x == 0 and y == 0 and y + h == 480
    fx, fy, fw, fh = truth.box_full_tlwh
    assert fx < 0 and fy < 0 and fy + fh > 480
    assert 0.0 < truth.visible < 1.0
    assert truth.visible == pytest.approx(w * h / (fw * fh), abs=0.01)
    assert painted(frame) == (x, y, w, h)
    # Wholly outside: nothing drawn, no box, nothing visible.
    frame, (gone,) = renderer().render([Person(person, 5.0, 2.0)])
    assert frame.max() == 0 and gone.box_tlwh is None and gone.visible == 0.0
    assert gone.region == "left"


def test_alpha_blends_edges():
    bgra = np.zeros((100, 20, 4), np.uint8)
    bgra[..., :3] = 200
    bgra[..., 3] = 255
    bgra[40:60, :, 3] = 128  # a half-transparent band
    cutout = Cutout("b", bgra, 1.0)
    frame, _ = renderer().render([Person(cutout, 0.0, CAMERA.focal_length_px / 100.0)])
    x, y, w, h = painted(frame)
    band = frame[y + 50, x + w // 2]
    assert 90 <= band[0] <= 110  # 200 * 128/255 over black


def test_deterministic_and_jitter_is_seeded():
    person = solid_cutout("a", (120, 130, 140))
    people = [Person(person, 0.2, 3.0)]
    a, _ = renderer(noise_sigma=2.0, brightness_jitter=0.05, seed=7).render(people, 3)
    b, _ = renderer(noise_sigma=2.0, brightness_jitter=0.05, seed=7).render(people, 3)
    c, _ = renderer(noise_sigma=2.0, brightness_jitter=0.05, seed=7).render(people, 4)
    clean, _ = renderer().render(people)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.abs(a.astype(int) - clean.astype(int)).mean() < 8


def test_bad_inputs_raise():
    person = solid_cutout("a", (255, 255, 255))
    with pytest.raises(SceneError):
        renderer().render([Person(person, 0.0, 0.0)])
    loose = np.zeros((10, 10, 4), np.uint8)
    loose[3:7, 3:7, 3] = 255  # not cropped to its mask: feet would float
    with pytest.raises(SceneError):
        Cutout("loose", loose, 1.7)
    with pytest.raises(SceneError):
        Camera(height_m=0.0)


def test_committed_people_load_and_render():
    cast = load_cast(PEOPLE_YAML)
    assert len(cast) >= 3
    background = np.full((480, 640, 3), 90, np.uint8)
    render = SceneRenderer(background, CAMERA)
    people = [Person(c, 0.6 * k - 0.6, 2.5 + k, k) for k, c in enumerate(cast.values())]
    frame, truths = render.render(people)
    assert frame.shape == (480, 640, 3)
    for cutout, truth in zip(cast.values(), truths, strict=True):
        assert cutout.width_m > 0
        assert truth.box_full_tlwh[3] == round(450.0 * cutout.height_m / truth.distance_m)

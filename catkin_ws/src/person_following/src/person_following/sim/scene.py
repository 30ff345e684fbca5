"""Pinhole-camera compositing of real person cut-outs onto a real background photo.

The camera sits ``height_m`` above a flat floor and looks horizontally, so the horizon
is the principal point's row. A person of real height H (m) standing d metres ahead and
y metres to the left (left positive, as in ``distance.lateral_offset_m``) appears
    f*H/d pixels tall,
    with the feet on the floor row   y_feet = cy + f*height_m/d,
    and the box centre at column     x = cx - f*y/d.
Each cut-out is an RGBA photo of a real person cropped tightly to its alpha mask (top row
= top of the head, bottom row = the feet), so scaling it to f*H/d rows places it exactly.

People are drawn far to near with alpha blending and clipped at the image edges. The
ground truth per person gives the box in pixels (clipped to the image), the region
(left x < 200 px, right x > 440 px, as in the paper), and the visible fraction of the
person's silhouette after clipping and occlusion by nearer people.

ROS-free; used by bags/make_bags.py and, later, by a closed-loop simulator.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

# Region bounds of the paper, in pixels of a 640 px wide frame.
REGION_LEFT_MAX_PX = 200.0
REGION_RIGHT_MIN_PX = 440.0
DEFAULT_FOCAL_LENGTH_PX = 600.0  # a typical 640x480 webcam (about 56 deg horizontal FOV)
DEFAULT_CAMERA_HEIGHT_M = 0.9
MIN_DISTANCE_M = 0.05  # nearer than this the projection is meaningless
CACHE_LIMIT = 256  # scaled cut-outs kept (bounded: the walk changes size every frame)
# A back view from a front one (Cutout.back_view): gains, and the head's share of the height.
BACK_GAIN = 0.8
BACK_HEAD_GAIN = 0.35
BACK_HEAD_FRACTION = 0.13
NOISE_BANK_SIZE = 4  # pre-drawn noise frames; drawing fresh noise costs more than a frame


class SceneError(ValueError):
    """A scene input is unusable (bad cut-out, camera, or placement)."""


@dataclass(frozen=True)
class Camera:
    """Pinhole camera looking horizontally; principal point at the image centre.

    focal_length_px: f in pixels. width_px, height_px: image size. height_m: lens height
    above the floor in metres.
    """

    focal_length_px: float = DEFAULT_FOCAL_LENGTH_PX
    width_px: int = 640
    height_px: int = 480
    height_m: float = DEFAULT_CAMERA_HEIGHT_M

    def __post_init__(self) -> None:
        if not self.focal_length_px > 0 or self.width_px < 8 or self.height_px < 8:
            raise SceneError(f"bad camera {self}")
        if not self.height_m > 0:
            raise SceneError(f"camera height_m must be > 0, got {self.height_m}")

    @property
    def cx_px(self) -> float:
        return self.width_px / 2.0

    @property
    def cy_px(self) -> float:
        return self.height_px / 2.0

    def project(
        self, height_m: float, lateral_m: float, distance_m: float
    ) -> tuple[float, float, float]:
        """(pixel height, box centre x px, feet row y px) of a person standing upright."""
        if not distance_m >= MIN_DISTANCE_M:
            raise SceneError(f"distance_m must be >= {MIN_DISTANCE_M}, got {distance_m}")
        scale = self.focal_length_px / distance_m
        return height_m * scale, self.cx_px - lateral_m * scale, self.cy_px + self.height_m * scale


def region_of(center_x_px: float) -> str:
    """The paper's image region of a box centre: "left", "middle" or "right"."""
    if center_x_px < REGION_LEFT_MAX_PX:
        return "left"
    if center_x_px > REGION_RIGHT_MIN_PX:
        return "right"
    return "middle"


@dataclass(frozen=True, eq=False)
class Cutout:
    """A real person's photo with alpha, cropped to the silhouette.

    bgra: HxWx4 uint8 (OpenCV channel order, alpha last). height_m: the person's real
    height in metres, which the cut-out's pixel height stands for. width_m: the real width
    that a YOLO box width corresponds to (see bags/people/people.yaml), or 0 if unknown.
    """

    name: str
    bgra: np.ndarray
    height_m: float
    width_m: float = 0.0

    def __post_init__(self) -> None:
        image = self.bgra
        if image.ndim != 3 or image.shape[2] != 4 or image.dtype != np.uint8:
            raise SceneError(f"cut-out {self.name} must be HxWx4 uint8, got {image.shape}")
        if not self.height_m > 0:
            raise SceneError(f"cut-out {self.name}: height_m must be > 0")
        if image[0].max(axis=0)[3] == 0 or image[-1].max(axis=0)[3] == 0:
            raise SceneError(f"cut-out {self.name} is not cropped to its alpha mask")

    def back_view(self) -> Cutout:
        """The person from behind, made from the front view (no real back photo installs
        offline): mirrored left to right, darkened to BACK_GAIN (no lit face, shirt front
        or logos facing the camera), and the head to BACK_HEAD_GAIN (hair, not a face)."""
        bgra = cv2.flip(self.bgra, 1).copy()
        bgr = bgra[..., :3].astype(np.float32) * BACK_GAIN
        head_rows = max(1, round(BACK_HEAD_FRACTION * bgra.shape[0]))
        bgr[:head_rows] *= BACK_HEAD_GAIN / BACK_GAIN
        bgra[..., :3] = np.clip(bgr + 0.5, 0, 255).astype(np.uint8)
        return Cutout(f"{self.name}_back", bgra, self.height_m, self.width_m)

    @classmethod
    def load(
        cls, path: Path, height_m: float, width_m: float = 0.0, name: str | None = None
    ) -> Cutout:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None or image.ndim != 3 or image.shape[2] != 4:
            raise SceneError(f"cannot read an RGBA PNG from {path}")
        return cls(name or Path(path).stem, image, height_m, width_m)


def load_cast(people_yaml: Path) -> dict[str, Cutout]:
    """Cut-outs named in a people.yaml (``people: {name: {file, height_m, width_m}}``)."""
    try:
        data = yaml.safe_load(Path(people_yaml).read_text())
        entries = data["people"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise SceneError(f"cannot read people from {people_yaml}: {exc}") from None
    folder = Path(people_yaml).parent
    return {
        name: Cutout.load(
            folder / e["file"], float(e["height_m"]), float(e.get("width_m", 0.0)), name
        )
        for name, e in entries.items()
    }


@dataclass(frozen=True)
class Person:
    """One person in a scene: where they stand, in metres, relative to the camera.

    lateral_m: left of the optical axis is positive. distance_m: forward distance.
    """

    cutout: Cutout
    lateral_m: float
    distance_m: float
    id: int = 0
    target: bool = False


@dataclass(frozen=True)
class PersonTruth:
    """Ground truth of one rendered person.

    box_tlwh: (x, y, w, h) px of the silhouette clipped to the image, or None if it is
    wholly outside. box_full_tlwh: the same before clipping (may extend past the image).
    region: of the clipped box centre (of the projected centre when off-screen).
    visible: fraction of the silhouette's alpha that shows (clipping and occlusion), 0..1.
    """

    id: int
    name: str
    target: bool
    distance_m: float
    lateral_m: float
    region: str
    box_tlwh: tuple[int, int, int, int] | None
    box_full_tlwh: tuple[int, int, int, int]
    visible: float

    def to_dict(self) -> dict:
        """JSON-ready dict (the /ground_truth message's per-person entry)."""
        return {
            "id": self.id,
            "name": self.name,
            "target": self.target,
            "distance_m": round(self.distance_m, 4),
            "lateral_m": round(self.lateral_m, 4),
            "region": self.region,
            "box_tlwh": list(self.box_tlwh) if self.box_tlwh is not None else None,
            "box_full_tlwh": list(self.box_full_tlwh),
            "visible": round(self.visible, 4),
        }


@dataclass
class _Scaled:
    """A cut-out resized for one pixel height, ready to blend (float32)."""

    premultiplied_bgr: np.ndarray  # HxWx3, colour * alpha
    alpha: np.ndarray  # HxW in 0..1
    alpha_sum: float


@dataclass
class SceneRenderer:
    """Renders people onto a background with a pinhole camera.

    background_bgr: HxWx3 uint8 of the camera's size (resized if not).
    noise_sigma: std of additive sensor noise in grey levels (0 = none).
    brightness_jitter: max relative gain change per frame (0.03 = +-3 %).
    seed: seeds the noise bank, so frames are reproducible.
    """

    background_bgr: np.ndarray
    camera: Camera = field(default_factory=Camera)
    noise_sigma: float = 0.0
    brightness_jitter: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        size = (self.camera.width_px, self.camera.height_px)
        bg = self.background_bgr
        if bg.ndim != 3 or bg.shape[2] != 3 or bg.dtype != np.uint8:
            raise SceneError(f"background must be HxWx3 uint8, got {bg.shape} {bg.dtype}")
        if (bg.shape[1], bg.shape[0]) != size:
            bg = cv2.resize(bg, size, interpolation=cv2.INTER_AREA)
        self._background = bg.astype(np.float32)
        self._cache: OrderedDict[tuple[int, int, int], _Scaled] = OrderedDict()
        rng = np.random.default_rng(self.seed)
        shape = (NOISE_BANK_SIZE, self.camera.height_px, self.camera.width_px, 1)
        self._noise = (
            rng.standard_normal(shape, dtype=np.float32) * self.noise_sigma
            if self.noise_sigma > 0
            else None
        )

    def _scaled(self, cutout: Cutout, height_px: int) -> _Scaled:
        src_h, src_w = cutout.bgra.shape[:2]
        width_px = max(1, round(src_w * height_px / src_h))
        key = (id(cutout), height_px, width_px)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        shrink = height_px < src_h
        resized = cv2.resize(
            cutout.bgra,
            (width_px, height_px),
            interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR,
        )
        alpha = resized[..., 3].astype(np.float32) * (1.0 / 255.0)
        scaled = _Scaled(
            resized[..., :3].astype(np.float32) * alpha[..., None], alpha, float(alpha.sum())
        )
        self._cache[key] = scaled
        if len(self._cache) > CACHE_LIMIT:
            self._cache.popitem(last=False)
        return scaled

    def _layout(self, person: Person) -> tuple[_Scaled, int, int]:
        """(scaled cut-out, left px, top px) of one person."""
        height_f, center_x, feet_y = self.camera.project(
            person.cutout.height_m, person.lateral_m, person.distance_m
        )
        scaled = self._scaled(person.cutout, max(1, round(height_f)))
        h, w = scaled.alpha.shape
        return scaled, round(center_x - w / 2.0), round(feet_y) - h

    def _clip(
        self, left: int, top: int, w: int, h: int
    ) -> tuple[slice, slice, slice, slice] | None:
        """(frame rows, frame cols, cut-out rows, cut-out cols) of the overlap, or None."""
        x0, y0 = max(0, left), max(0, top)
        x1, y1 = min(self.camera.width_px, left + w), min(self.camera.height_px, top + h)
        if x0 >= x1 or y0 >= y1:
            return None
        return (
            slice(y0, y1),
            slice(x0, x1),
            slice(y0 - top, y1 - top),
            slice(x0 - left, x1 - left),
        )

    def render(
        self,
        people: Sequence[Person],
        frame_seed: int | None = None,
        background_bgr: np.ndarray | None = None,
    ) -> tuple[np.ndarray, list[PersonTruth]]:
        """Composite ``people`` and return (HxWx3 uint8 BGR frame, truth in input order).

        frame_seed: picks this frame's noise and brightness (None = none); equal seeds
        give equal frames. background_bgr: this frame's background (HxWx3 uint8 of the
        camera's size, e.g. a view of a panorama from the robot's pose); None = the
        renderer's own.
        """
        if background_bgr is None:
            frame = self._background.copy()
        else:
            if background_bgr.shape != self._background.shape:
                raise SceneError(
                    f"background_bgr must be {self._background.shape}, got {background_bgr.shape}"
                )
            frame = background_bgr.astype(np.float32)
        layouts = [self._layout(p) for p in people]
        order = sorted(range(len(people)), key=lambda i: people[i].distance_m)
        # Visibility: walk near to far through the light that nearer people let pass.
        transmit = np.ones(frame.shape[:2], np.float32)
        visible = [0.0] * len(people)
        for i in order:
            scaled, left, top = layouts[i]
            clip = self._clip(left, top, scaled.alpha.shape[1], scaled.alpha.shape[0])
            if clip is None:
                continue
            fr, fc, cr, cc = clip
            alpha = scaled.alpha[cr, cc]
            visible[i] = float((alpha * transmit[fr, fc]).sum()) / max(scaled.alpha_sum, 1e-6)
            transmit[fr, fc] *= 1.0 - alpha
        for i in reversed(order):  # far to near: nearer people end up on top
            scaled, left, top = layouts[i]
            clip = self._clip(left, top, scaled.alpha.shape[1], scaled.alpha.shape[0])
            if clip is None:
                continue
            fr, fc, cr, cc = clip
            roi = frame[fr, fc]
            roi *= (1.0 - scaled.alpha[cr, cc])[..., None]
            roi += scaled.premultiplied_bgr[cr, cc]
        if frame_seed is not None:
            frame = self._jitter(frame, frame_seed)
        np.clip(frame, 0.0, 255.0, out=frame)
        image = (frame + 0.5).astype(np.uint8)
        truths = [
            self._truth(p, layout, vis)
            for p, layout, vis in zip(people, layouts, visible, strict=True)
        ]
        return image, truths

    def _jitter(self, frame: np.ndarray, frame_seed: int) -> np.ndarray:
        rng = np.random.default_rng((self.seed, frame_seed))
        if self.brightness_jitter > 0:
            frame *= np.float32(1.0 + rng.uniform(-self.brightness_jitter, self.brightness_jitter))
        if self._noise is not None:
            frame += self._noise[int(rng.integers(NOISE_BANK_SIZE))]
        return frame

    def _truth(
        self, person: Person, layout: tuple[_Scaled, int, int], visible: float
    ) -> PersonTruth:
        scaled, left, top = layout
        h, w = scaled.alpha.shape
        clip = self._clip(left, top, w, h)
        if clip is None:
            box = None
            _, center_x, _ = self.camera.project(
                person.cutout.height_m, person.lateral_m, person.distance_m
            )
        else:
            fr, fc = clip[0], clip[1]
            box = (fc.start, fr.start, fc.stop - fc.start, fr.stop - fr.start)
            center_x = box[0] + box[2] / 2.0
        return PersonTruth(
            id=person.id,
            name=person.cutout.name,
            target=person.target,
            distance_m=person.distance_m,
            lateral_m=person.lateral_m,
            region=region_of(center_x),
            box_tlwh=box,
            box_full_tlwh=(left, top, w, h),
            visible=min(1.0, visible),
        )


def truths_to_dicts(truths: Sequence[PersonTruth]) -> list[dict]:
    """The "people" list of a /ground_truth message."""
    return [t.to_dict() for t in truths]


def cutouts_by_name(cast: Mapping[str, Cutout], names: Sequence[str]) -> list[Cutout]:
    """The cut-outs ``names`` in order; SceneError naming the first unknown one."""
    missing = [n for n in names if n not in cast]
    if missing:
        raise SceneError(f"unknown person {missing[0]!r}; known: {sorted(cast)}")
    return [cast[n] for n in names]

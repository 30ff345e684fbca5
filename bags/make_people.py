"""Cut real people out of photos that install offline, as RGBA PNGs in bags/people/.

Run once by hand (the PNGs are committed; make_bags.py reads only those):

    apt-get download opencv-doc=4.6.0+dfsg-12 && dpkg -x opencv-doc_*.deb /tmp/opencv-doc
    python bags/make_people.py --opencv-doc-root /tmp/opencv-doc

Each person is found with the real YOLO detector, then separated from its photo with
GrabCut seeded by the YOLO box (plus a few hand-placed background hints for things
touching the person, e.g. the dog's head), cleaned up (largest blob, holes filled, edge
feathered) and cropped tightly to the alpha mask, so the PNG's bottom row is the feet and
its top row the top of the head: scene.py relies on that.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from person_following.detection import Detector, make_detector

HERE = Path(__file__).resolve().parent
DARKNET_DATA = Path("/usr/share/darknet/data")
OPENCV_DOC_DATA = Path("usr/share/doc/opencv-doc/examples/data")

GRABCUT_ITERATIONS = 8
FEATHER_PX = 1.2  # Gaussian sigma of the alpha edge, in source pixels
BOX_MARGIN_PX = 6  # YOLO boxes are a little tight on arms and feet


@dataclass(frozen=True)
class Source:
    """One person in one photo.

    pick_x: a source-image x (px) inside the wanted person's YOLO box.
    background_tlwh: rectangles (x, y, w, h, source px) known to be background.
    foreground_tlwh: rectangles known to be the person (seeds GrabCut).
    """

    name: str
    photo: str  # "darknet:<file>" or "opencv-doc:<file>"
    pick_x: int
    background_tlwh: list[tuple[int, int, int, int]] = field(default_factory=list)
    foreground_tlwh: list[tuple[int, int, int, int]] = field(default_factory=list)
    floor_y_px: int | None = None  # clip the mask below this row (feet cut by the frame)
    region_tlwh: tuple[int, int, int, int] | None = None  # GrabCut's region; None: the box
    foreground_ellipses: list[tuple[int, int, int, int]] = field(
        default_factory=list
    )  # cx cy rx ry


# The man of basketball1.png: head, torso, legs, shoes (hand-placed GrabCut seeds).
MAN_FOREGROUND = [
    (68, 95, 25, 35),
    (55, 150, 50, 100),
    (50, 300, 25, 150),
    (108, 340, 15, 40),
    (112, 380, 14, 90),
    (50, 455, 20, 12),
    (118, 458, 18, 10),
]

SOURCES = [
    # The woman in the blue jacket; the dog's head touches her left boot.
    Source(
        "woman_blue",
        "darknet:person.jpg",
        230,
        background_tlwh=[(150, 280, 52, 70)],
        foreground_tlwh=[(228, 108, 15, 15), (210, 140, 40, 90), (213, 250, 22, 115)],
    ),
    # The man on the left, holding a basketball up (grey-scale camera).
    Source(
        "man_grey",
        "opencv-doc:basketball1.png",
        80,
        background_tlwh=[(118, 88, 70, 70), (101, 60, 12, 80), (88, 400, 12, 60)],
        foreground_tlwh=MAN_FOREGROUND,
    ),
    # The same man in the same photo with the ball he holds up before his chin: a real
    # person holding something up, for the ranging bags. The region reaches past his YOLO
    # box to the ball's right edge.
    Source(
        "man_ball",
        "opencv-doc:basketball1.png",
        80,
        background_tlwh=[
            (101, 60, 12, 80),
            (113, 84, 11, 32),
            (88, 400, 12, 60),
            (188, 80, 10, 80),
        ],
        foreground_tlwh=MAN_FOREGROUND,
        region_tlwh=(10, 53, 180, 427),
        foreground_ellipses=[(151, 120, 27, 26)],  # the ball, traced by eye, inside its edge
    ),
]


def load_photo(spec: str, opencv_doc_root: Path) -> np.ndarray:
    kind, name = spec.split(":", 1)
    path = DARKNET_DATA / name if kind == "darknet" else opencv_doc_root / OPENCV_DOC_DATA / name
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise SystemExit(f"cannot read {path} (see the module docstring for how to get it)")
    return image


def person_box(image: np.ndarray, detector: Detector, pick_x: int) -> tuple[int, ...]:
    for det in detector.detect(image):
        x, y, w, h = det.box_tlwh
        if x <= pick_x <= x + w:
            return det.box_tlwh
    raise SystemExit(f"no YOLO person box contains x={pick_x}")


def cut_out(image: np.ndarray, box_tlwh: tuple[int, ...], src: Source) -> np.ndarray:
    """RGBA (BGRA order) crop of the person, alpha 0..255, tight to the mask."""
    height, width = image.shape[:2]
    if src.region_tlwh is not None:
        x, y, w, h = src.region_tlwh
        x0, y0, x1, y1 = max(0, x), max(0, y), min(width, x + w), min(height, y + h)
    else:
        x, y, w, h = box_tlwh
        x0, y0 = max(0, x - BOX_MARGIN_PX), max(0, y - BOX_MARGIN_PX)
        x1, y1 = min(width, x + w + BOX_MARGIN_PX), min(height, y + h + BOX_MARGIN_PX)
    mask = np.full((height, width), cv2.GC_BGD, np.uint8)
    mask[y0:y1, x0:x1] = cv2.GC_PR_FGD
    for bx, by, bw, bh in src.background_tlwh:
        mask[by : by + bh, bx : bx + bw] = cv2.GC_BGD
    for fx, fy, fw, fh in src.foreground_tlwh:
        mask[fy : fy + fh, fx : fx + fw] = cv2.GC_FGD
    for cx, cy, rx, ry in src.foreground_ellipses:
        cv2.ellipse(mask, (cx, cy), (rx, ry), 0, 0, 360, int(cv2.GC_FGD), -1)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.grabCut(image, mask, None, bgd, fgd, GRABCUT_ITERATIONS, cv2.GC_INIT_WITH_MASK)
    solid = np.isin(mask, (cv2.GC_FGD, cv2.GC_PR_FGD)).astype(np.uint8)
    if src.floor_y_px is not None:
        solid[src.floor_y_px :] = 0
    solid = cv2.morphologyEx(solid, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(solid, connectivity=8)
    if count < 2:
        raise SystemExit(f"{src.name}: GrabCut found no foreground")
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    solid = (labels == biggest).astype(np.uint8)
    # Fill holes: whatever the border-connected background flood does not reach.
    flood = solid.copy()
    cv2.floodFill(flood, np.zeros((height + 2, width + 2), np.uint8), (0, 0), 1)
    solid = solid | (1 - flood)
    alpha = cv2.GaussianBlur(solid.astype(np.float32), (0, 0), FEATHER_PX)
    alpha = np.where(solid > 0, np.maximum(alpha, 0.5), alpha)  # keep the outline solid
    ys, xs = np.nonzero(solid)
    top, bottom, left, right = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    rgba = np.dstack([image, np.clip(alpha * 255.0 + 0.5, 0, 255).astype(np.uint8)])
    return rgba[top:bottom, left:right]


def recolour(
    rgba: np.ndarray, hue_from: tuple[int, int], hue_to: int, min_saturation: int = 60
) -> np.ndarray:
    """Shift the OpenCV hue (0..179) of saturated pixels in ``hue_from`` to ``hue_to``."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgba[..., :3]), cv2.COLOR_BGR2HSV)
    hue, sat = hsv[..., 0], hsv[..., 1]
    picked = (hue >= hue_from[0]) & (hue <= hue_from[1]) & (sat >= min_saturation)
    hsv[..., 0] = np.where(picked, hue_to, hue)
    out = rgba.copy()
    out[..., :3] = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--opencv-doc-root",
        type=Path,
        default=Path("/tmp/opencv-doc"),
        help="where opencv-doc_4.6.0+dfsg-12_all.deb was unpacked (dpkg -x)",
    )
    parser.add_argument("--out", type=Path, default=HERE / "people")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    detector = make_detector()
    cutouts = {}
    for src in SOURCES:
        image = load_photo(src.photo, args.opencv_doc_root)
        box = person_box(image, detector, src.pick_x)
        rgba = cut_out(image, box, src)
        cutouts[src.name] = rgba
        print(f"{src.name}: {src.photo} YOLO box {box} -> cut-out {rgba.shape[1]}x{rgba.shape[0]}")
    # A third, clearly different-looking person: the same real woman, mirrored, her blue
    # jacket turned red. Synthetic variation of a real photo, said so in SOURCES.md.
    cutouts["woman_red"] = recolour(cutouts["woman_blue"][:, ::-1], (95, 130), 176)
    print("woman_red: woman_blue mirrored, blue (hue 95..130) -> red (hue 176)")
    for name, rgba in cutouts.items():
        cv2.imwrite(str(args.out / f"{name}.png"), rgba, [cv2.IMWRITE_PNG_COMPRESSION, 9])

    # The background: Leuven street, cropped to 4:3 with its vanishing point near the
    # image centre (our camera looks horizontally, so the horizon is the middle row).
    street = load_photo("opencv-doc:leuvenA.jpg", args.opencv_doc_root)
    height, width = street.shape[:2]
    crop_h = min(height, int(width * 3 / 4))
    top = max(0, min(height - crop_h, int(height * BACKGROUND_TOP_FRACTION)))
    background = cv2.resize(
        street[top : top + crop_h, :width], (640, 480), interpolation=cv2.INTER_AREA
    )
    cv2.imwrite(
        str(HERE / "backgrounds" / "street.jpg"), background, [cv2.IMWRITE_JPEG_QUALITY, 92]
    )
    print(f"background: leuvenA.jpg {width}x{height} crop top={top} h={crop_h} -> 640x480")
    return 0


BACKGROUND_TOP_FRACTION = 0.0

if __name__ == "__main__":
    raise SystemExit(main())

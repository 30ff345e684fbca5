"""Regenerate every camera bag, the calibration frames and people.yaml, deterministically.

    python bags/make_bags.py            # all of them
    python bags/make_bags.py walk demo  # only these bags (people.yaml is always rewritten)

Real: the people (cut out of photos, see people/SOURCES.md) and the background photo.
Synthetic: where they stand and how they move, composited by person_following.sim.scene's
pinhole camera. Each bag has /camera/image_raw/compressed (sensor_msgs/CompressedImage,
JPEG) at 15 Hz and, right after each image, /ground_truth (std_msgs/String, JSON).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml
from person_following.detection import Detector, make_detector
from person_following.io.bagio import CAMERA_TOPIC as IMAGE_TOPIC
from person_following.io.bagio import TRUTH_TOPIC
from person_following.ranging.distance import PAPER_REFERENCE_DISTANCE_M
from person_following.sim.scene import Camera, Cutout, Person, SceneRenderer, truths_to_dicts
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

HERE = Path(__file__).resolve().parent
PEOPLE_DIR = HERE / "people"
CALIBRATION_DIR = HERE / "calibration"
BACKGROUND = HERE / "backgrounds" / "street.jpg"

# The camera. f = 450 px (70.8 deg horizontal FOV, a wide-angle webcam) and a 1.4 m lens
# height (a telepresence screen at face level) were chosen because with f = 600 px at
# 0.9 m YOLOv3-tiny missed these people nearer than ~1.5 m (only their legs and torso were
# in view); see bags/README.md.
CAMERA = Camera(focal_length_px=450.0, width_px=640, height_px=480, height_m=1.4)
FPS = 15.0
JPEG_QUALITY = 76
BACKGROUND_BLUR_SIGMA_PX = 1.6  # webcam softness; also keeps the bags small
BRIGHTNESS_JITTER = 0.03  # +-3 % gain per frame (auto-exposure flicker)
NOISE_SIGMA = 0.0  # grey levels of sensor noise (0: noise bloats the JPEGs past the size budget)
SEED = 20240
T0_NS = 1_700_000_000 * 10**9  # fixed bag start, so regenerated bags are byte-identical
FRAME_ID = "camera"

# Real heights are assumptions (the photos carry no scale); SOURCES.md says why.
HEIGHTS_M = {"woman_blue": 1.65, "man_grey": 1.78, "woman_red": 1.65, "man_ball": 1.78}
TARGET = "woman_blue"
CALIBRATION_LATERALS_M = (-0.20, -0.08, 0.05, 0.15, 0.25)
# README step 5's `calibrate --ground`: a man standing 3.3 m away, feet in view, in three
# places; tools/ranging.py checks the lens focal length it measures on them.
GROUND_REFERENCE = "man_grey"
GROUND_REFERENCE_DISTANCE_M = 3.3
GROUND_LATERALS_M = (-0.30, 0.0, 0.25)

Frame = list[Person]


@dataclass
class Cast:
    """The people, loaded once."""

    cutouts: dict[str, Cutout]

    def person(
        self, name: str, lateral_m: float, distance_m: float, pid: int, target: bool = False
    ) -> Person:
        return Person(self.cutouts[name], lateral_m, distance_m, pid, target)


def ease(t: float) -> float:
    """Smooth 0..1 ramp (zero speed at both ends) for t in 0..1, clamped."""
    t = min(1.0, max(0.0, t))
    return 0.5 - 0.5 * math.cos(math.pi * t)


def path(t_s: float, keys: list[tuple[float, float, float]]) -> tuple[float, float]:
    """(lateral m, distance m) at t_s along keyframes (t_s, lateral_m, distance_m)."""
    if t_s <= keys[0][0]:
        return keys[0][1], keys[0][2]
    for (t0, y0, d0), (t1, y1, d1) in zip(keys, keys[1:], strict=False):
        if t_s <= t1:
            a = ease((t_s - t0) / (t1 - t0))
            return y0 + a * (y1 - y0), d0 + a * (d1 - d0)
    return keys[-1][1], keys[-1][2]


def sway(t_s: float, amplitude_m: float = 0.015, period_s: float = 1.1) -> float:
    """A standing person's small side-to-side sway, metres."""
    return amplitude_m * math.sin(2.0 * math.pi * t_s / period_s)


def frames_at(duration_s: float) -> list[float]:
    return [i / FPS for i in range(round(duration_s * FPS))]


# --- the bags -------------------------------------------------------------------------


def distance_sweep(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    frames = []
    for k in range(13):
        distance = round(0.9 + 0.2 * k, 3)
        for _ in range(5):
            lateral = float(rng.uniform(-0.02, 0.02))
            frames.append([cast.person(TARGET, lateral, distance, 1, True)])
    return frames


def regions(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    frames = []
    for lateral in (0.7, 0.0, -0.7):  # left, middle, right at 2 m
        frames += [[cast.person(TARGET, lateral + sway(i / FPS), 2.0, 1, True)] for i in range(6)]
    frames += [[cast.person(TARGET, sway(i / FPS), 0.8, 1, True)] for i in range(5)]
    frames += [[cast.person(TARGET, sway(i / FPS), 6.0, 1, True)] for i in range(5)]
    frames += [[] for _ in range(5)]
    return frames


WALK_KEYS = [
    (0.0, 0.0, 1.5),
    (0.5, 0.0, 1.5),
    (3.7, 0.05, 3.5),
    (4.2, 0.05, 3.5),
    (7.4, 0.0, 1.5),
    (7.8, 0.0, 1.5),
    (9.2, 0.6, 1.5),
    (9.6, 0.6, 1.5),
    (11.2, -0.6, 1.5),
    (12.0, -0.6, 1.5),
]


def walk(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    return [
        [cast.person(TARGET, path(t, WALK_KEYS)[0] + sway(t), path(t, WALK_KEYS)[1], 1, True)]
        for t in frames_at(12.0)
    ]


def demo(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    """5 s of the walk: coming back from ~3 m, the step left, and most of the step right."""
    return walk(cast, rng)[round(5.5 * FPS) : round(10.5 * FPS)]


def crossing(front: bool) -> Callable[[Cast, np.random.Generator], list[Frame]]:
    def build(cast: Cast, rng: np.random.Generator) -> list[Frame]:
        target_d, other_d = (2.5, 1.6) if front else (2.0, 4.0)
        other = "woman_red" if front else "man_grey"
        keys = [
            (0.0, 2.2, other_d),
            (0.8, 2.2, other_d),
            (5.5, -2.2, other_d),
            (7.0, -2.2, other_d),
        ]
        frames = []
        for t in frames_at(7.0):
            y, d = path(t, keys)
            frames.append(
                [cast.person(TARGET, sway(t), target_d, 1, True), cast.person(other, y, d, 2)]
            )
        return frames

    return build


def occlusion(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    # The distractor walks in at 1.5 m, stands square in front of the target (3 m) for
    # ~1.2 s (fully hidden ~1 s), then walks out the other side.
    keys = [
        (0.0, 1.4, 1.5),
        (0.6, 1.4, 1.5),
        (2.4, 0.0, 1.5),
        (3.6, 0.0, 1.5),
        (5.4, -1.4, 1.5),
        (7.0, -1.4, 1.5),
    ]
    frames = []
    for t in frames_at(7.0):
        y, d = path(t, keys)
        frames.append([cast.person(TARGET, 0.0, 3.0, 1, True), cast.person("woman_red", y, d, 2)])
    return frames


def reenter(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    # The target walks out past the left edge, stays out ~1.5 s, and comes back; a
    # distractor stands on the right all along.
    keys = [
        (0.0, 0.1, 2.5),
        (0.8, 0.1, 2.5),
        (2.6, 2.6, 2.5),
        (4.4, 2.6, 2.5),
        (6.2, 0.1, 2.5),
        (7.0, 0.1, 2.5),
    ]
    frames = []
    for t in frames_at(7.0):
        y, d = path(t, keys)
        frames.append(
            [cast.person(TARGET, y, d, 1, True), cast.person("man_grey", -0.9 + sway(t), 3.0, 2)]
        )
    return frames


def distractor_middle(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    # The robot locks on the target standing in the middle at 2 m; she then steps into
    # the left region, and a distractor walks in from the right and stays in the middle
    # region within following range: the spot auto-lock would pick if it started now.
    target_keys = [(0.0, 0.0, 2.0), (2.0, 0.0, 2.0), (3.0, 0.85, 2.0), (8.0, 0.85, 2.0)]
    other_keys = [
        (0.0, -2.5, 1.8),
        (2.5, -2.5, 1.8),
        (4.0, 0.0, 1.8),
        (5.5, 0.1, 1.9),
        (8.0, 0.1, 1.9),
    ]
    frames = []
    for t in frames_at(8.0):
        ty, td = path(t, target_keys)
        oy, od = path(t, other_keys)
        frames.append(
            [
                cast.person(TARGET, ty + sway(t), td, 1, True),
                cast.person("woman_red", oy + sway(t + 0.4), od, 2),
            ]
        )
    return frames


# The look-alike: woman_blue's own cut-out mirrored (the other side of her face and bag),
# drawn this much taller and narrower: another person in the same clothes, not a copy.
TWIN_HEIGHT_M = 1.74
TWIN_WIDTH_SCALE = 0.88


def twin_of(cutout: Cutout) -> Cutout:
    """A same-clothes look-alike of ``cutout``: mirrored, narrowed, taller (see above)."""
    mirrored = cv2.flip(cutout.bgra, 1)
    h, w = mirrored.shape[:2]
    narrow = cv2.resize(
        mirrored, (max(1, round(w * TWIN_WIDTH_SCALE)), h), interpolation=cv2.INTER_AREA
    )
    return Cutout(f"{cutout.name}_twin", narrow, TWIN_HEIGHT_M)


def lookalike(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    # The target stands at 2.5 m (auto-lock takes her in the first second). Her twin, in
    # the same clothes, crosses in front of her at 1.6 m right to left (hiding her for
    # about half a second), walks round out of view, and passes behind her at 4 m left to
    # right (hidden by her for a moment).
    twin = twin_of(cast.cutouts[TARGET])
    keys = [
        (0.0, -1.6, 1.6),
        (1.2, -1.6, 1.6),
        (4.4, 1.6, 1.6),
        (5.6, 3.2, 4.0),
        (10.0, -3.2, 4.0),
        (11.0, -3.2, 4.0),
    ]
    frames = []
    for t in frames_at(11.0):
        y, d = path(t, keys)
        frames.append(
            [cast.person(TARGET, sway(t), 2.5, 1, True), Person(twin, y + sway(t + 0.3), d, 2)]
        )
    return frames


# Ranging someone not as wide as the calibrated person: a wider figure
# drawn from woman_red's cut-out (not a real fourth person), and the real man_grey, 11 %
# wider in silhouette than woman_blue, each the target, walking in from 6 m.
WIDE_WIDTH_SCALE = 1.2
WIDE_HEIGHT_M = 1.70
WALK_IN_WIDE_KEYS = [(0.0, 0.0, 6.0), (0.5, 0.0, 6.0), (6.0, 0.05, 1.5), (7.0, 0.05, 1.5)]
WALK_IN_MAN_KEYS = [
    (0.0, 0.0, 6.0),
    (0.5, 0.0, 6.0),
    (5.5, 0.0, 1.5),
    (6.0, 0.0, 1.5),
    (9.0, 0.05, 4.0),
]


def wide_of(cutout: Cutout) -> Cutout:
    """``cutout`` drawn WIDE_WIDTH_SCALE wider and WIDE_HEIGHT_M tall: a broader figure."""
    h, w = cutout.bgra.shape[:2]
    wide = cv2.resize(cutout.bgra, (round(w * WIDE_WIDTH_SCALE), h), interpolation=cv2.INTER_LINEAR)
    return Cutout(f"{cutout.name}_wide", wide, WIDE_HEIGHT_M)


def walk_in_wide(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    wide = wide_of(cast.cutouts["woman_red"])
    return [
        [
            Person(
                wide,
                path(t, WALK_IN_WIDE_KEYS)[0] + sway(t),
                path(t, WALK_IN_WIDE_KEYS)[1],
                1,
                True,
            )
        ]
        for t in frames_at(7.0)
    ]


def walk_in_man(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    return [
        [
            cast.person(
                "man_grey",
                path(t, WALK_IN_MAN_KEYS)[0] + sway(t),
                path(t, WALK_IN_MAN_KEYS)[1],
                1,
                True,
            )
        ]
        for t in frames_at(9.0)
    ]


# The ranging bags: a real person holding something up before his chest, a person partly
# hidden by a nearer one, and a narrower one walking away to 6 m and back.
HOLD_UP_KEYS = [(0.0, 0.0, 6.0), (0.5, 0.0, 6.0), (5.5, 0.0, 1.5), (12.0, 0.0, 1.5)]
# (start s, end s) while man_ball (man_grey with the ball he holds up) stands in for him.
HOLD_UP_BALL_S = ((6.5, 8.5), (9.5, 11.5))
PARTLY_HIDDEN_KEYS = [(0.0, -0.12, 5.0), (0.5, -0.12, 5.0), (6.5, -0.12, 2.6), (8.0, -0.12, 2.6)]
PARTLY_HIDDEN_FRONT = ("woman_red", 0.18, 1.7)  # who stands nearer: lateral m, distance m
NARROW_WIDTH_SCALE = 0.85
NARROW_HEIGHT_M = 1.58
WALK_FAR_NARROW_KEYS = [
    (0.0, 0.0, 1.5),
    (0.5, 0.0, 1.5),
    (6.0, 0.05, 6.0),
    (7.0, 0.05, 6.0),
    (12.5, 0.0, 1.5),
    (13.5, 0.0, 1.5),
]


def hold_up(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    """man_grey walks in from 6 m to 1.5 m and stands; twice for 2 s he is man_ball, the
    same photo with the ball he holds up (its cut-out is wider only on the ball's side, so
    its centre moves by that half: his body stays where it was)."""
    plain, ball = cast.cutouts["man_grey"], cast.cutouts["man_ball"]
    px_m = plain.height_m / plain.bgra.shape[0]
    shift_m = (ball.bgra.shape[1] - plain.bgra.shape[1]) / 2.0 * px_m  # the ball is on his left
    frames = []
    for t in frames_at(12.0):
        y, d = path(t, HOLD_UP_KEYS)
        up = any(a <= t < b for a, b in HOLD_UP_BALL_S)
        name, y = ("man_ball", y + sway(t) - shift_m) if up else ("man_grey", y + sway(t))
        frames.append([cast.person(name, y, d, 1, True)])
    return frames


# hold_up_near: the ball held up at about the paper's 1.143 m from the first frame (s).
HOLD_UP_NEAR_M = 1.1
HOLD_UP_NEAR_BALL_S = ((0.0, 1.5), (3.0, 4.5))


def hold_up_near(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    """man_grey standing at HOLD_UP_NEAR_M, his ball held up before his chest from the very
    first frame (man_ball, as hold_up), lowered for 1.5 s, raised again."""
    plain, ball = cast.cutouts["man_grey"], cast.cutouts["man_ball"]
    px_m = plain.height_m / plain.bgra.shape[0]
    shift_m = (ball.bgra.shape[1] - plain.bgra.shape[1]) / 2.0 * px_m
    frames = []
    for t in frames_at(4.5):
        up = any(a <= t < b for a, b in HOLD_UP_NEAR_BALL_S)
        y = 0.5 * sway(t)
        name, y = ("man_ball", y - shift_m) if up else ("man_grey", y)
        frames.append([cast.person(name, y, HOLD_UP_NEAR_M, 1, True)])
    return frames


def narrow_of(cutout: Cutout) -> Cutout:
    """``cutout`` drawn NARROW_WIDTH_SCALE as wide and NARROW_HEIGHT_M tall."""
    h, w = cutout.bgra.shape[:2]
    size = (round(w * NARROW_WIDTH_SCALE), h)
    narrow = cv2.resize(cutout.bgra, size, interpolation=cv2.INTER_AREA)
    return Cutout(f"{cutout.name}_narrow", narrow, NARROW_HEIGHT_M)


def partly_hidden(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    """The target walks in from 5 m to 2.6 m behind woman_red, who stands at 1.7 m a
    little to the side and hides about half of her, her feet included."""
    name, front_y, front_d = PARTLY_HIDDEN_FRONT
    frames = []
    for t in frames_at(8.0):
        y, d = path(t, PARTLY_HIDDEN_KEYS)
        frames.append(
            [
                cast.person(TARGET, y + sway(t), d, 1, True),
                cast.person(name, front_y + sway(t + 0.4, 0.01), front_d, 2),
            ]
        )
    return frames


def walk_far_narrow(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    narrow = narrow_of(cast.cutouts["woman_blue"])
    frames = []
    for t in frames_at(13.5):
        y, d = path(t, WALK_FAR_NARROW_KEYS)
        frames.append([Person(narrow, y + sway(t), d, 1, True)])
    return frames


# Ranging strangers: dark shoes on a dark floor (the mask ends above the feet), and a man
# the default auto-lock takes only at ~3.5 m, walking in from 5.5 m.
DARK_FLOOR_FROM_ROW = 300  # the street's floor, in the 640x480 frame
DARK_FLOOR_GAIN = 0.45  # its grey ~80 -> ~36
DARK_SHOE_BGR = (38, 38, 40)
SHOE_FRACTION = 0.05  # of the cut-out's height: the shoes and the ankles
WALK_IN_LOCKED_KEYS = [(0.0, 0.0, 5.5), (0.5, 0.0, 5.5), (5.5, 0.05, 1.5), (7.0, 0.05, 1.5)]


def dark_floor(background_bgr: np.ndarray) -> np.ndarray:
    """The background with its floor darkened to DARK_FLOOR_GAIN, over a 40-row ramp."""
    out = cv2.resize(background_bgr, (CAMERA.width_px, CAMERA.height_px)).astype(np.float32)
    rows = np.arange(CAMERA.height_px, dtype=np.float32)
    ramp = np.clip((rows - DARK_FLOOR_FROM_ROW) / 40.0, 0.0, 1.0)
    gain = 1.0 - (1.0 - DARK_FLOOR_GAIN) * ramp
    return np.clip(out * gain[:, None, None] + 0.5, 0, 255).astype(np.uint8)


def dark_shoes_of(cutout: Cutout) -> Cutout:
    """``cutout`` with its bottom SHOE_FRACTION (shoes, ankles) painted DARK_SHOE_BGR."""
    bgra = cutout.bgra.copy()
    rows = max(1, round(SHOE_FRACTION * bgra.shape[0]))
    feet = bgra[-rows:]
    feet[feet[..., 3] > 0, :3] = DARK_SHOE_BGR
    return Cutout(f"{cutout.name}_dark_shoes", bgra, cutout.height_m, cutout.width_m)


def dark_shoes(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    """man_grey in dark shoes on the dark floor (BACKGROUNDS), walking in from 6 m to 1.5 m
    and away to 4 m (as walk_in_man)."""
    man = dark_shoes_of(cast.cutouts["man_grey"])
    frames = []
    for t in frames_at(9.0):
        y, d = path(t, WALK_IN_MAN_KEYS)
        frames.append([Person(man, y + sway(t), d, 1, True)])
    return frames


def walk_in_locked(cast: Cast, rng: np.random.Generator) -> list[Frame]:
    """man_grey walks in from 5.5 m to 1.5 m; tools/ranging.py lets the node's default
    auto-lock take him (at ~3.5 m) instead of picking him on his first frame."""
    frames = []
    for t in frames_at(7.0):
        y, d = path(t, WALK_IN_LOCKED_KEYS)
        frames.append([cast.person("man_grey", y + sway(t), d, 1, True)])
    return frames


# A bag's background in place of the street (the same photo, changed).
BACKGROUNDS: dict[str, Callable[[np.ndarray], np.ndarray]] = {"dark_shoes": dark_floor}

BAGS: dict[str, Callable[[Cast, np.random.Generator], list[Frame]]] = {
    "distance_sweep": distance_sweep,
    "regions": regions,
    "walk": walk,
    "demo": demo,
    "crossing_front": crossing(front=True),
    "crossing_behind": crossing(front=False),
    "occlusion": occlusion,
    "reenter": reenter,
    "distractor_middle": distractor_middle,
    "lookalike": lookalike,
    # Appended, so the bags before them keep their seeds.
    "walk_in_wide": walk_in_wide,
    "walk_in_man": walk_in_man,
    "hold_up": hold_up,
    "partly_hidden": partly_hidden,
    "walk_far_narrow": walk_far_narrow,
    "dark_shoes": dark_shoes,
    "walk_in_locked": walk_in_locked,
    "hold_up_near": hold_up_near,
}


# --- writing ----------------------------------------------------------------------------


def load_renderer(bag: str = "") -> SceneRenderer:
    """The street's renderer, or ``bag``'s changed street (BACKGROUNDS)."""
    background = cv2.imread(str(BACKGROUND), cv2.IMREAD_COLOR)
    if background is None:
        raise SystemExit(f"cannot read {BACKGROUND}")
    if bag in BACKGROUNDS:
        background = BACKGROUNDS[bag](background)
    background = cv2.GaussianBlur(background, (0, 0), BACKGROUND_BLUR_SIGMA_PX)
    return SceneRenderer(
        background, CAMERA, noise_sigma=NOISE_SIGMA, brightness_jitter=BRIGHTNESS_JITTER, seed=SEED
    )


def encode_jpeg(frame_bgr: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", frame_bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise SystemExit("JPEG encoding failed")
    return buf.tobytes()


def write_bag(
    path_out: Path, frames: list[Frame], renderer: SceneRenderer, frame_seed_base: int
) -> None:
    store = get_typestore(Stores.ROS1_NOETIC)
    image_t = store.types["sensor_msgs/msg/CompressedImage"]
    header_t = store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    string_t = store.types["std_msgs/msg/String"]
    path_out.unlink(missing_ok=True)
    with Writer(path_out) as writer:
        image_conn = writer.add_connection(IMAGE_TOPIC, image_t.__msgtype__, typestore=store)
        truth_conn = writer.add_connection(TRUTH_TOPIC, string_t.__msgtype__, typestore=store)
        for i, people in enumerate(frames):
            stamp_ns = T0_NS + round(i * 1e9 / FPS)
            frame, truths = renderer.render(people, frame_seed=frame_seed_base + i)
            header = header_t(
                seq=i,
                stamp=time_t(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
                frame_id=FRAME_ID,
            )
            msg = image_t(
                header=header, format="jpeg", data=np.frombuffer(encode_jpeg(frame), np.uint8)
            )
            writer.write(image_conn, stamp_ns, store.serialize_ros1(msg, image_t.__msgtype__))
            truth = {"stamp_ns": stamp_ns, "frame": i, "people": truths_to_dicts(truths)}
            text = string_t(data=json.dumps(truth, separators=(",", ":")))
            writer.write(truth_conn, stamp_ns, store.serialize_ros1(text, string_t.__msgtype__))


def calibrate_people(renderer: SceneRenderer, cast: Cast, detector: Detector) -> dict:
    """people.yaml content: each person's width_m from YOLO at the reference distance.

    width_m = Bx * d_ref / f: the real width that YOLO's box width stands for, from one
    clean frame of the person centred at 1.143 m (the paper's reference distance).
    """
    entries = {}
    for name, cutout in cast.cutouts.items():
        frame, truths = renderer.render([Person(cutout, 0.0, PAPER_REFERENCE_DISTANCE_M)])
        dets = detector.detect(cv2.imdecode(np.frombuffer(encode_jpeg(frame), np.uint8), 1))
        entry = {"file": f"{name}.png", "height_m": cutout.height_m}
        if dets:
            box_w = dets[0].box_tlwh[2]
            entry["width_m"] = round(box_w * PAPER_REFERENCE_DISTANCE_M / CAMERA.focal_length_px, 4)
            entry["reference_box_width_px"] = box_w
            entry["reference_score"] = round(dets[0].score, 3)
        else:
            entry["width_m"] = None
            print(f"  WARNING: YOLO misses {name} at {PAPER_REFERENCE_DISTANCE_M} m")
        entry["silhouette_width_m"] = round(
            truths[0].box_full_tlwh[2] * PAPER_REFERENCE_DISTANCE_M / CAMERA.focal_length_px, 4
        )
        entries[name] = entry
        print(
            f"  {name}: width_m={entry['width_m']} (YOLO), silhouette "
            f"{entry['silhouette_width_m']} m, height {cutout.height_m} m"
        )
    return {
        "camera": {
            "focal_length_px": CAMERA.focal_length_px,
            "width_px": CAMERA.width_px,
            "height_px": CAMERA.height_px,
            "height_m": CAMERA.height_m,
        },
        "reference_distance_m": PAPER_REFERENCE_DISTANCE_M,
        "target": TARGET,
        "people": entries,
    }


def write_calibration_frames(renderer: SceneRenderer, cast: Cast) -> None:
    CALIBRATION_DIR.mkdir(exist_ok=True)
    for old in CALIBRATION_DIR.glob("*.jpg"):
        old.unlink()
    for k, lateral in enumerate(CALIBRATION_LATERALS_M):
        frame, _ = renderer.render(
            [cast.person(TARGET, lateral, PAPER_REFERENCE_DISTANCE_M, 1, True)], frame_seed=900 + k
        )
        out = CALIBRATION_DIR / f"{TARGET}_1143mm_{k}.jpg"
        out.write_bytes(encode_jpeg(frame))
    print(f"  {len(CALIBRATION_LATERALS_M)} reference frames in {CALIBRATION_DIR}")
    ground_dir = CALIBRATION_DIR / "ground"
    ground_dir.mkdir(exist_ok=True)
    mm = round(GROUND_REFERENCE_DISTANCE_M * 1000)
    for k, lateral in enumerate(GROUND_LATERALS_M):
        person = cast.person(GROUND_REFERENCE, lateral, GROUND_REFERENCE_DISTANCE_M, 1, True)
        frame, _ = renderer.render([person], frame_seed=950 + k)
        (ground_dir / f"{GROUND_REFERENCE}_{mm}mm_{k}.jpg").write_bytes(encode_jpeg(frame))
    print(f"  {len(GROUND_LATERALS_M)} feet-row reference frames in {ground_dir}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bags", nargs="*", help=f"default: all of {', '.join(BAGS)}")
    parser.add_argument(
        "--frames-only", action="store_true", help="people.yaml and the reference frames, no bag"
    )
    args = parser.parse_args()
    unknown = sorted(set(args.bags) - set(BAGS))
    if unknown:
        parser.error(f"unknown bag {unknown[0]!r}; known: {', '.join(BAGS)}")
    renderer = load_renderer()
    cast = Cast(
        {
            name: Cutout.load(PEOPLE_DIR / f"{name}.png", h, name=name)
            for name, h in HEIGHTS_M.items()
        }
    )
    print("people.yaml (YOLO width at the reference distance):")
    people = calibrate_people(renderer, cast, make_detector())
    header = (
        "# Written by bags/make_bags.py. width_m = YOLO box width (px) at the reference\n"
        "# distance * reference_distance_m / focal_length_px: the person's real width\n"
        "# for the paper's Eq. 4/5. height_m is assumed (see SOURCES.md).\n"
    )
    (PEOPLE_DIR / "people.yaml").write_text(header + yaml.safe_dump(people, sort_keys=False))
    cast = Cast(
        {
            name: Cutout.load(
                PEOPLE_DIR / f"{name}.png", h, people["people"][name]["width_m"] or 0.0, name
            )
            for name, h in HEIGHTS_M.items()
        }
    )
    print("calibration frames:")
    write_calibration_frames(renderer, cast)
    for k, (name, build) in enumerate(BAGS.items()):
        if args.frames_only or (args.bags and name not in args.bags):
            continue
        frames = build(cast, np.random.default_rng((SEED, k)))
        out = HERE / f"{name}.bag"
        bag_renderer = load_renderer(name) if name in BACKGROUNDS else renderer
        write_bag(out, frames, bag_renderer, frame_seed_base=10_000 * (k + 1))
        print(
            f"{name}.bag: {len(frames)} frames, {len(frames) / FPS:.1f} s, "
            f"{out.stat().st_size / 1e6:.2f} MB"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

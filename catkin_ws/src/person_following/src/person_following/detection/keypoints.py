"""Body keypoints in one person's box: MediaPipe's pose landmark network, run by LiteRT.

    lm = PoseLandmarker(threads=2)
    kp = lm.keypoints(frame_bgr, box_tlwh)      # BodyKeypoints
    kp.shoulder_width_px, kp.shoulder_score

The network is ``pose_landmark_full.tflite`` of the PyPI wheel mediapipe==0.10.21
(Apache-2.0; installed --no-deps only to carry the file: mediapipe's own runtime needs
protobuf < 5, ours is pinned at 7), sha256-checked (prepare.pose_landmark_path), and
run by ai-edge-litert's tflite interpreter. MediaPipe's pose *detector* is not used:
the person box of our own detector is the landmark network's region of interest.
What MediaPipe's graph does around the network is done here:
  * region of interest: MediaPipe's is a square around the whole body, centred between
    the hips; here it is made from the box (roi_square), upright (no rotation: a
    followed person stands), zero outside the frame. One pass: MediaPipe's second
    ROI (from the landmarks) gave no better shoulders on the close-range photos and
    doubles the cost;
  * input: that square resized to 256 x 256, RGB, float in [0, 1];
  * output: 39 landmarks x (x, y, z, visibility, presence), x and y in input pixels;
    visibility and presence are logits (a sigmoid here); the pose flag is a probability
    already (it gave 0.03-1.0 on the photos; a logit would go below 0);
  * the same pass also gives a 256 x 256 person mask of the crop (logits: made
    probabilities once), from which
    silhouette_rows_px measures the person's width row by row (band_width_px: its
    percentile), and mask_feet_row_px the row of their feet, checked against the foot landmarks
    (feet_row_px; BodyKeypoints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .base import DetectorError, check_frame
from .prepare import pose_landmark_path

INPUT_PX = 256  # the network's input side
NUM_LANDMARKS = 39  # 33 body landmarks + 6 auxiliary (ROI) points
VALUES_PER_LANDMARK = 5  # x, y, z, visibility, presence
# Adult proportions (shoulders ~1/4 of the height, an upper-body box a little wider
# than the shoulders): only to centre the first crop, never to range.
BODY_HEIGHT_PER_WIDTH = 3.3
BODY_ROI_PER_HEIGHT = 1.45  # MediaPipe: 2 x 1.25 x (hips to above the head, ~0.58 x the height)
CUT_MARGIN_PX = 4  # a box edge this near the frame's bottom is cut by it
# The silhouette's width: of the mask's rows inside the box (columns up to
# SILHOUETTE_SIDE_MARGIN of the box's width beyond either side) from the shoulders to the
# knees (body_rows_px), each row's run of person pixels through the trunk's column (gaps up
# to SILHOUETTE_GAP_PER_WIDTH of the box's width bridged: arms hanging beside the body
# count), the SILHOUETTE_PERCENTILE-th widest. Not the widest: a stray blob or one
# outstretched arm's few rows do not set it; and not what stands behind the head or beside
# the body (the pose network took a roof's edge behind a man's head for an arm out:
# walk_in_man at 2-3 m read 1.5x his width by first to last person pixel of every row,
# 1.03x by this). Shoulders to knees is the same body near and far, until the frame's bottom
# cuts it (the knees, nearer than ~1.7 m for a 1.4 m lens; PROFILE_BINS below). distance_sweep:
# 0.041 m worst mean.
SILHOUETTE_PERCENTILE = 70.0
SILHOUETTE_GAP_PER_WIDTH = 0.1
# The shoulders and hips bound the rows only where each is this confident and the shoulders
# are in the box's upper half, above the hips (elsewhere the box's top and bottom).
BODY_ROW_SCORE = 0.5
# The knees: this many torso lengths (shoulders to hips) below the hips.
KNEES_PER_TORSO = 1.0
SILHOUETTE_SIDE_MARGIN = 0.3
# The silhouette's profile (silhouette_profile_px): the shoulders-to-knees band in this many
# bins. The frame's bottom cuts the band's lower bins nearer than ~1.7 m, and without their
# narrow rows the percentile above grows (the man of walk_in_man: ~2 %); a profile lets the
# rows still in view be set against the same rows seen whole (posewidth.BandShape).
PROFILE_BINS = 10
# The feet row: the mask's lowest person row within this share of the box's height of the
# box's bottom (either way). A detector's box bottom is 0-28 px off the feet at 3-6 m on
# the bags; the mask's was within 1 px at 2.8-6 m (walk, walk_in_man, walk_in_wide).
FEET_SEARCH_PER_HEIGHT = 0.15

# MediaPipe's BlazePose topology: the landmarks the width needs, by index. "left" is
# the person's left (the right of the image when they face the camera).
LANDMARKS = {
    "nose": 0,
    "left_ear": 7,
    "right_ear": 8,
    "left_shoulder": 11,
    "right_shoulder": 12,
    "left_elbow": 13,
    "right_elbow": 14,
    "left_wrist": 15,
    "right_wrist": 16,
    "left_hip": 23,
    "right_hip": 24,
    "left_heel": 29,
    "right_heel": 30,
    "left_foot_index": 31,
    "right_foot_index": 32,
}
FOOT_LANDMARKS = ("left_heel", "right_heel", "left_foot_index", "right_foot_index")
# The feet row where the mask ends short of the feet: a dark shoe on a dark floor, a coat's
# hem. The lowest foot landmark (heels, toes) this confident and this far below the mask's
# end (this share of the box's height, at least the px) is the row instead. On walk and
# walk_in_man at 2.8-6 m the lowest foot landmark was 10 px above to 4 px below the feet
# (median -0.5 px), the mask's 0.6 px below; with the shoes painted the floor's colour, the
# mask ended 8-18 px short, the landmark -10 to +4 px.
FOOT_SCORE = 0.3
FOOT_BELOW_MASK_PER_HEIGHT = 0.015
FOOT_BELOW_MASK_PX = 3.0


@dataclass(frozen=True)
class Keypoint:
    """One landmark in frame pixels; score = visibility x presence, in [0, 1]."""

    x_px: float
    y_px: float
    score: float


@dataclass(frozen=True)
class BodyKeypoints:
    """The landmarks of LANDMARKS for one person, and the network's pose score in [0, 1]."""

    points: dict[str, Keypoint]
    pose_score: float
    silhouette_width_px: float = math.nan  # see SILHOUETTE_PERCENTILE; nan: no mask rows
    feet_row_px: float = math.nan  # feet_row_px; inf: cut by the frame; nan: none
    # silhouette_profile_px: PROFILE_BINS widths; () where the band's rows are not known
    silhouette_profile_px: tuple[float, ...] = ()

    def _pair_width_px(self, left: str, right: str) -> float:
        a, b = self.points[left], self.points[right]
        # The 2-D distance, not |dx|: a person leaning sideways keeps it (the box does not).
        return math.hypot(a.x_px - b.x_px, a.y_px - b.y_px)

    @property
    def shoulder_width_px(self) -> float:
        """Distance between the two shoulder landmarks (px)."""
        return self._pair_width_px("left_shoulder", "right_shoulder")

    @property
    def shoulder_score(self) -> float:
        """The weaker shoulder's score times the pose score: how far the width is believed."""
        left, right = self.points["left_shoulder"], self.points["right_shoulder"]
        return min(left.score, right.score) * self.pose_score

    @property
    def torso_length_px(self) -> float:
        """Shoulders' midpoint to hips' midpoint (px): arms do not change it, nor a turn."""
        p = self.points
        sx = (p["left_shoulder"].x_px + p["right_shoulder"].x_px) / 2.0
        sy = (p["left_shoulder"].y_px + p["right_shoulder"].y_px) / 2.0
        hx = (p["left_hip"].x_px + p["right_hip"].x_px) / 2.0
        hy = (p["left_hip"].y_px + p["right_hip"].y_px) / 2.0
        return math.hypot(sx - hx, sy - hy)

    @property
    def hip_score(self) -> float:
        left, right = self.points["left_hip"], self.points["right_hip"]
        return min(left.score, right.score) * self.pose_score


def roi_square(
    box_tlwh: tuple[float, float, float, float], frame_height_px: int
) -> tuple[float, float, float]:
    """(centre x, centre y, side) in px of the first crop around a person box.

    MediaPipe's crop is a square around the whole body, centred between the hips, of
    side ~BODY_ROI_PER_HEIGHT x the body's height. A box standing on the frame's bottom
    edge shows an upper body only: its body is taken as BODY_HEIGHT_PER_WIDTH x the box
    width tall (at least the box's height), from the box's top, so the crop reaches
    below the frame (zeros there), as MediaPipe's does for a webcam at arm's length.
    """
    x, y, w, h = box_tlwh
    body_h = h
    if y + h >= frame_height_px - CUT_MARGIN_PX:
        body_h = max(h, BODY_HEIGHT_PER_WIDTH * w)
    return x + w / 2.0, y + body_h / 2.0, BODY_ROI_PER_HEIGHT * max(body_h, w)


def silhouette_rows_px(
    mask: np.ndarray,
    to_frame: np.ndarray,
    box_tlwh: tuple[float, float, float, float],
    from_row_px: float | None = None,
    to_row_px: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(rows, widths) in frame px of the person's silhouette from the crop's mask (person
    probability per input px; ``to_frame`` maps input px to frame px): the mask warped
    (bilinear: an edge falls between mask pixels) onto the frame's pixels of the box,
    widened by SILHOUETTE_SIDE_MARGIN either side, between rows ``from_row_px`` and
    ``to_row_px`` (body_rows_px; None: the box's top, its bottom); per row, the run of
    person pixels through the trunk's column (the one most rows are person in), gaps of up
    to SILHOUETTE_GAP_PER_WIDTH of the box's width bridged, its ends sub-pixel. Rows
    without one are left out (both empty if none has one)."""
    _, y, w, h = box_tlwh
    top = int(y) if from_row_px is None else int(max(y, min(from_row_px, y + h - 1)))
    bottom = y + h if to_row_px is None else max(top + 1.0, min(to_row_px, y + h))
    region = _box_region(mask, to_frame, box_tlwh, top, max(1, int(math.ceil(bottom)) - top))
    inside = (region > 0.5).astype(np.uint8)
    column_rows = np.convolve(inside.sum(axis=0, dtype=np.float64), np.ones(5), mode="same")
    none = np.zeros(0), np.zeros(0)
    if column_rows.max() <= 0:
        return none
    trunk = int(np.argmax(column_rows))
    # A closing by a row of gap + 1 px fills every gap of up to gap px between person pixels.
    gap = max(1, int(round(SILHOUETTE_GAP_PER_WIDTH * w)))
    bridged = cv2.morphologyEx(inside, cv2.MORPH_CLOSE, np.ones((1, gap + 1), np.uint8)) > 0
    through = bridged[:, trunk]
    if not through.any():
        return none
    runs, prob = bridged[through], np.pad(region[through], ((0, 0), (1, 1)))  # 0 beyond
    first = trunk + 1 - _to_first_gap(runs[:, trunk::-1])
    last = trunk - 1 + _to_first_gap(runs[:, trunk:])
    # Each end's pixel, and the sub-pixel rest out to where the probability crosses 0.5
    # (a hard mask: half a pixel): at 3.3 m a person is 56 px wide, 1 px 1.8 % of the range.
    i = np.arange(len(runs))
    rest_l = _crossing(prob[i, first + 1], prob[i, first])
    rest_r = _crossing(prob[i, last + 1], prob[i, last + 2])
    rows = np.arange(top, top + inside.shape[0], dtype=np.float64)[through]
    return rows, (last - first + rest_l + rest_r).astype(np.float64)


def band_width_px(widths_px: np.ndarray) -> float:
    """The person's width (frame px): the SILHOUETTE_PERCENTILE-th of silhouette_rows_px's
    widths; nan if no row has one."""
    return float(np.percentile(widths_px, SILHOUETTE_PERCENTILE)) if len(widths_px) else math.nan


def silhouette_profile_px(
    rows_px: np.ndarray,
    widths_px: np.ndarray,
    from_row_px: float,
    to_row_px: float,
    last_row_px: float,
) -> tuple[float, ...]:
    """The silhouette's width down the body: the band from ``from_row_px`` (the shoulders)
    to ``to_row_px`` (the knees) in PROFILE_BINS equal bins, each the median of its rows'
    widths (silhouette_rows_px); nan for a bin that reaches below ``last_row_px`` (the
    frame's or the box's bottom cut it) or holds fewer than 2 rows."""
    span = (to_row_px - from_row_px) / PROFILE_BINS
    if not (math.isfinite(span) and span > 0):
        return (math.nan,) * PROFILE_BINS
    which = np.floor((rows_px - from_row_px) / span)
    out = []
    for b in range(PROFILE_BINS):
        sel = widths_px[which == b]
        whole = from_row_px + (b + 1) * span <= last_row_px
        out.append(float(np.median(sel)) if whole and len(sel) >= 2 else math.nan)
    return tuple(out)


def _to_first_gap(runs: np.ndarray) -> np.ndarray:
    """Per row, the index of the first False (the row's length if none)."""
    gaps = ~runs
    return np.where(gaps.any(axis=1), gaps.argmax(axis=1), runs.shape[1])


def body_rows_px(
    points: dict[str, Keypoint], box_tlwh: tuple[float, float, float, float]
) -> tuple[float | None, float | None]:
    """The rows (frame px) the silhouette is measured between: the higher shoulder's and
    KNEES_PER_TORSO torso lengths below the hips'; None for one not known (a landmark under
    BODY_ROW_SCORE, shoulders not in the box's upper half or not above the hips)."""
    _, y, _, h = box_tlwh
    shoulders = (points["left_shoulder"], points["right_shoulder"])
    hips = (points["left_hip"], points["right_hip"])
    if min(p.score for p in shoulders) < BODY_ROW_SCORE:
        return None, None
    top = min(p.y_px for p in shoulders)
    if not y <= top <= y + h / 2.0:
        return None, None
    hip_row = sum(p.y_px for p in hips) / 2.0
    if min(p.score for p in hips) < BODY_ROW_SCORE or not hip_row > top:  # nan: not known
        return top, None
    return top, hip_row + KNEES_PER_TORSO * (hip_row - top)


def _box_region(
    mask: np.ndarray,
    to_frame: np.ndarray,
    box_tlwh: tuple[float, float, float, float],
    top: int,
    rows: int,
) -> np.ndarray:
    """The crop's mask warped (bilinear: an edge falls between mask pixels) onto frame rows
    ``top`` .. ``top + rows - 1`` over the box's columns widened by SILHOUETTE_SIDE_MARGIN
    either side; 0 outside the crop."""
    x, _, w, _ = box_tlwh
    left = int(x - SILHOUETTE_SIDE_MARGIN * w)
    size = (max(1, int(math.ceil(w * (1.0 + 2 * SILHOUETTE_SIDE_MARGIN)))), rows)
    # Pixel (i, j) of the region is the frame's pixel (left + i, top + j).
    to_region = to_frame - np.array([[0.0, 0.0, left], [0.0, 0.0, top]])
    return cv2.warpAffine(
        mask, to_region, size, flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT, borderValue=0.0,
    )  # fmt: skip


def _crossing(inner: np.ndarray | float, outer: np.ndarray | float) -> np.ndarray:
    """How far (px, 0-1) from the centre of a pixel of probability ``inner`` (> 0.5)
    towards its neighbour of ``outer`` the probability, linear between them, crosses 0.5."""
    return np.clip((inner - 0.5) / np.maximum(inner - outer, 1e-6), 0.0, 1.0)


def mask_feet_row_px(
    mask: np.ndarray,
    to_frame: np.ndarray,
    box_tlwh: tuple[float, float, float, float],
    frame_height_px: int,
) -> float:
    """The row (frame px, the bottom edge of the lowest person pixel, sub-pixel) where the
    crop's mask (person probabilities; ``to_frame`` maps input px to frame px) ends below the box's
    middle, searched within FEET_SEARCH_PER_HEIGHT x the box's height of its bottom over the
    box's columns widened by SILHOUETTE_SIDE_MARGIN. inf where the person goes on below the
    frame (the image cuts the legs, whatever the box's bottom says); nan where the mask shows
    no feet row (nobody near the box's bottom, or a body going on below the search)."""
    _, y, _, h = box_tlwh
    reach = FEET_SEARCH_PER_HEIGHT * h
    top = int(y + h / 2.0)
    bottom = min(float(frame_height_px), y + h + reach)
    rows = int(math.floor(bottom)) - top
    if rows < 2:
        return math.nan
    prob = _box_region(mask, to_frame, box_tlwh, top, rows).max(axis=1)
    hit = np.nonzero(prob > 0.5)[0]
    if len(hit) == 0:
        return math.nan
    last = int(hit[-1])
    if last >= rows - 1:
        # The person goes on below what may be searched: the frame's bottom, or the box's.
        return math.inf if bottom >= frame_height_px else math.nan
    # + 0.5 px from a pixel's centre to its bottom edge (a box's y + h).
    row = top + last + 0.5 + float(_crossing(prob[last], prob[last + 1]))
    if row < y + h - reach:
        return math.nan  # the mask ends far above the box's bottom: not the feet
    if row > frame_height_px - CUT_MARGIN_PX:
        return math.inf  # the mask fades into the frame's bottom edge: cut there
    return float(row)


def feet_row_px(
    mask_row_px: float,
    points: dict[str, Keypoint],
    box_tlwh: tuple[float, float, float, float],
    frame_height_px: int,
) -> float:
    """The feet row: the mask's (mask_feet_row_px), or the lowest foot landmark of
    FOOT_SCORE or more where that is FOOT_BELOW_MASK_PER_HEIGHT of the box's height (at least
    FOOT_BELOW_MASK_PX) or more below it (the mask ended short of the feet: the lower row
    ranges nearer). A landmark below the mask's search
    (FEET_SEARCH_PER_HEIGHT past the box's bottom) or in the frame's bottom CUT_MARGIN_PX
    is not taken; an inf or nan mask row is kept as it is."""
    if not math.isfinite(mask_row_px):
        return mask_row_px
    _, y, _, h = box_tlwh
    lowest = min(y + h * (1.0 + FEET_SEARCH_PER_HEIGHT), frame_height_px - CUT_MARGIN_PX)
    rows = [
        points[n].y_px
        for n in FOOT_LANDMARKS
        if n in points and points[n].score >= FOOT_SCORE and points[n].y_px <= lowest
    ]
    gap_px = max(FOOT_BELOW_MASK_PX, FOOT_BELOW_MASK_PER_HEIGHT * h)
    if rows and max(rows) >= mask_row_px + gap_px:
        return float(max(rows))
    return mask_row_px


def _sigmoid(v: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(v, -60.0, 60.0)))


class PoseLandmarker:
    """MediaPipe's full pose landmark network on one person box of a BGR frame."""

    def __init__(self, threads: int = 0, model_path: Path | None = None) -> None:
        try:
            from ai_edge_litert.interpreter import Interpreter
        except ImportError:
            raise DetectorError(
                "ai-edge-litert is missing; run `make setup` (scripts/setup.sh)"
            ) from None
        self.model_path = model_path or pose_landmark_path()
        try:
            self._interp = Interpreter(
                model_path=str(self.model_path), num_threads=threads if threads > 0 else None
            )
            self._interp.allocate_tensors()
        except (ValueError, RuntimeError) as exc:
            raise DetectorError(f"cannot load pose model {self.model_path}: {exc}") from None
        inp = self._interp.get_input_details()[0]
        if tuple(inp["shape"]) != (1, INPUT_PX, INPUT_PX, 3):
            raise DetectorError(f"pose model input is {inp['shape']}, expected 1x256x256x3")
        self._input = inp["index"]
        by_size = {int(np.prod(o["shape"])): o["index"] for o in self._interp.get_output_details()}
        try:
            self._landmarks = by_size[NUM_LANDMARKS * VALUES_PER_LANDMARK]
            self._flag = by_size[1]
            self._mask = by_size[INPUT_PX * INPUT_PX]
        except KeyError:
            raise DetectorError(f"pose model {self.model_path.name}: unexpected outputs") from None

    @property
    def backend(self) -> str:
        return f"litert:{self.model_path.name}@{INPUT_PX}"

    def crop(
        self, frame_bgr: np.ndarray, roi: tuple[float, float, float]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(256 x 256 x 3 float32 RGB input in [0, 1], 2x3 affine input px -> frame px)
        for the square ``roi`` (centre x, centre y, side; px)."""
        cx, cy, side = roi
        scale = INPUT_PX / side
        x0, y0 = cx - side / 2, cy - side / 2
        to_input = np.array([[scale, 0.0, -x0 * scale], [0.0, scale, -y0 * scale]])
        patch = cv2.warpAffine(
            frame_bgr, to_input, (INPUT_PX, INPUT_PX), flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0),
        )  # fmt: skip
        rgb = cv2.cvtColor(patch, cv2.COLOR_BGR2RGB).astype(np.float32) * (1.0 / 255.0)
        to_frame = np.array([[1 / scale, 0.0, x0], [0.0, 1 / scale, y0]])
        return rgb, to_frame

    def _run(
        self, frame_bgr: np.ndarray, roi: tuple[float, float, float]
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
        """(39 x 2 landmarks in frame px, 39 scores, pose score, 256 x 256 person mask
        probabilities (float32, from the network's logits once for every user), 2x3 affine
        input px -> frame px) for one square crop."""
        rgb, to_frame = self.crop(frame_bgr, roi)
        try:
            self._interp.set_tensor(self._input, rgb[None])
            self._interp.invoke()
            raw = self._interp.get_tensor(self._landmarks).reshape(NUM_LANDMARKS, -1)
            flag = float(self._interp.get_tensor(self._flag).ravel()[0])
            mask = self._interp.get_tensor(self._mask).reshape(INPUT_PX, INPUT_PX)  # a copy
        except (ValueError, RuntimeError) as exc:
            raise DetectorError(f"pose model failed: {exc}") from None
        if not math.isfinite(flag):
            raise DetectorError("pose model gave a non-finite pose score")
        xy = raw[:, :2] @ to_frame[:, :2].T + to_frame[:, 2]
        scores = _sigmoid(raw[:, 3]) * _sigmoid(raw[:, 4])
        prob = _sigmoid(mask).astype(np.float32)
        return xy, scores, min(max(flag, 0.0), 1.0), prob, to_frame

    def keypoints(
        self,
        frame_bgr: np.ndarray,
        box_tlwh: tuple[float, float, float, float],
    ) -> BodyKeypoints:
        """The LANDMARKS of the person in ``box_tlwh`` (x, y, w, h px) of ``frame_bgr``."""
        check_frame(frame_bgr)
        if not (len(box_tlwh) == 4 and all(math.isfinite(v) for v in box_tlwh)):
            raise DetectorError(f"box_tlwh must be 4 finite numbers, got {box_tlwh!r}")
        if box_tlwh[2] < 2 or box_tlwh[3] < 2:
            raise DetectorError(f"box too small for keypoints: {box_tlwh!r}")
        roi = roi_square(box_tlwh, frame_bgr.shape[0])
        xy, score, flag, mask, to_frame = self._run(frame_bgr, roi)
        points = {
            name: Keypoint(float(xy[i, 0]), float(xy[i, 1]), float(score[i]))
            for name, i in LANDMARKS.items()
        }
        top, knees = body_rows_px(points, box_tlwh)
        rows, widths = silhouette_rows_px(mask, to_frame, box_tlwh, top, knees)
        profile: tuple[float, ...] = ()
        if top is not None and knees is not None:
            last_row = min(box_tlwh[1] + box_tlwh[3], frame_bgr.shape[0] - CUT_MARGIN_PX)
            profile = silhouette_profile_px(rows, widths, top, knees, last_row)
        return BodyKeypoints(
            points,
            flag,
            band_width_px(widths),
            feet_row_px(
                mask_feet_row_px(mask, to_frame, box_tlwh, frame_bgr.shape[0]),
                points,
                box_tlwh,
                frame_bgr.shape[0],
            ),
            profile,
        )

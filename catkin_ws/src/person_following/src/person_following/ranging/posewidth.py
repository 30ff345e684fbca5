"""A width for Eq. 5 that arms and held objects do not widen, from the box and the shoulders.

    state = PoseWidthState()
    width_px = pose_width_px(box_tlwh, keypoints_or_None, state, image_width_px)
    # or, running the network itself every third frame (the node's cost):
    target = TargetWidth(PoseLandmarker(threads=1), every_n_frames=3)
    width_px = target.width_px(frame_bgr, box_tlwh)
    # or her silhouette's width from the same network's person mask (SilhouetteWidth):
    target = SilhouetteWidth(PoseLandmarker(threads=1), calibration.silhouette_per_box)

Why not the shoulders alone: on real photos MediaPipe's shoulder landmarks measure a
twisted, leaning or hunched torso narrower than it is (the footballer kicking, the
coach leaning, a phone held before the face), and a narrow width reads too FAR, which
drives the robot into the person. So the box stays the width unless the keypoints show
what widens it, and even then the keypoints may narrow it only so far:

  1. no keypoints, or shoulders not confident: the box width, as without keypoints
     (or, for a few frames without keypoints, the last keypoint frame's correction);
  2. a clean pose (no confident elbow or wrist outside the shoulders, hands not raised):
     the box width; unless the box is cut by the image's side or box / shoulders is
     outside ``learn_ratio_range``, box / shoulders and box / torso length are learned
     (medians of the last ``window`` clean views: this person in these clothes);
  3. arms out, hands up or in front (not clean), and the confident arm keypoints
     spanning at least ``min_arm_span`` of the box (else the box: the network failed,
     at 0.9 m it put both shoulders within 20 px): the shoulders times their learned
     ratio or, when the hips are confident, the torso length times its own, whichever
     is wider (a turn narrows the shoulders, a bow shortens the torso; before
     ``min_views`` clean views, high priors), plus ``near_margin``; never less than
     ``min_keep`` x the box (``min_keep_learned`` once both ratios are learned) nor
     more than the box. Where the keypoints measure narrow, the reading errs near, and
     it is at most 1 / min_keep farther than the box says.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass

import numpy as np
from robot_common import checks

from person_following.boxes import EDGE_MARGIN_PX, cut_by_side
from person_following.detection.base import DetectorError
from person_following.detection.keypoints import BodyKeypoints, PoseLandmarker

# The limbs whose position tells a clean pose from one that widens the box.
ARMS = (
    ("left_elbow", "left_wrist"),
    ("right_elbow", "right_wrist"),
)


class PoseWidthError(ValueError):
    """A bad PoseWidthConfig value; the message names it."""


@dataclass(frozen=True)
class PoseWidthConfig:
    """min_score: shoulder score (BodyKeypoints.shoulder_score) needed to use keypoints.
    limb_score: an elbow or wrist counts only at this score or more.
    arm_out: a limb this far (x the shoulder width) outside the shoulders is "out".
    prior_ratio, prior_torso_ratio: box / shoulders and box / torso length assumed before
        clean views are learned; on the high side on purpose (near-neutral people on the
        close-range photos and distance_sweep gave box / shoulders 1.4-2.5, most
        1.6-2.2, and box / torso 1.0-1.4): a high ratio reads nearer.
    window, min_views: clean views kept (median; bounded) and needed before it is used.
    near_margin: added to the shoulders' width in a non-clean pose (errs near).
    min_keep: the keypoints never narrow the box below this fraction of it...
    min_keep_learned: ...or this one, when both ratios are learned and the hips are seen
        (two measures of this person, each learned in clean views, agree).
    edge_margin_px: a box this near the image's left or right side is cut by it.
    hold_frames: frames without keypoints (None: the node runs the network only every
        few frames, for its cost) that reuse the last keypoint correction...
    hold_tolerance: ...while the box width stays within this fraction of that frame's.
    learn_ratio_range: box / shoulders of a clean view outside this is not learned (the
        network failing, as at 0.9 m on distance_sweep: 13-22).
    min_arm_span: the keypoints narrow the box only when the confident shoulders, elbows
        and wrists span at least this fraction of it (the arms explain the width).
    """

    min_score: float = 0.7
    limb_score: float = 0.5
    arm_out: float = 0.25
    prior_ratio: float = 2.0
    prior_torso_ratio: float = 1.4
    window: int = 30
    min_views: int = 3
    near_margin: float = 0.15
    min_keep: float = 0.7
    min_keep_learned: float = 0.5
    edge_margin_px: float = EDGE_MARGIN_PX
    hold_frames: int = 2
    hold_tolerance: float = 0.1
    learn_ratio_range: tuple[float, float] = (1.2, 3.0)
    min_arm_span: float = 0.5

    def __post_init__(self) -> None:
        for name in ("min_score", "limb_score", "min_keep", "min_keep_learned", "min_arm_span"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise PoseWidthError(f"{name} must be in (0, 1], got {value!r}")
        for name in ("arm_out", "near_margin", "edge_margin_px", "hold_tolerance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise PoseWidthError(f"{name} must be >= 0, got {value!r}")
        for name in ("prior_ratio", "prior_torso_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise PoseWidthError(f"{name} must be > 0, got {value!r}")
        lo, hi = self.learn_ratio_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
            raise PoseWidthError(f"learn_ratio_range must be 0 < lo < hi, got {(lo, hi)!r}")
        if not 1 <= self.min_views <= self.window <= 1000:
            raise PoseWidthError("need 1 <= min_views <= window <= 1000")
        if not (isinstance(self.hold_frames, int) and 0 <= self.hold_frames <= 100):
            raise PoseWidthError(
                f"hold_frames must be an int in [0, 100], got {self.hold_frames!r}"
            )


class LearnedRatio:
    """Box width / one body measure in clean views: the median of the last ``window``,
    ``prior`` until ``min_views`` of them are seen."""

    def __init__(self, prior: float, window: int, min_views: int) -> None:
        self.prior = prior
        self.min_views = min_views
        self._views: deque[float] = deque(maxlen=window)

    def clear(self) -> None:
        self._views.clear()

    @property
    def learned(self) -> bool:
        return len(self._views) >= self.min_views

    @property
    def value(self) -> float:
        return statistics.median(self._views) if self.learned else self.prior

    def learn(self, ratio: float) -> None:
        self._views.append(ratio)


class PoseWidthState:
    """One target's learned ratios (box / shoulders, box / torso); reset() on a new target."""

    def __init__(self, cfg: PoseWidthConfig | None = None) -> None:
        self.cfg = cfg or PoseWidthConfig()
        self.shoulders = LearnedRatio(self.cfg.prior_ratio, self.cfg.window, self.cfg.min_views)
        self.torso = LearnedRatio(self.cfg.prior_torso_ratio, self.cfg.window, self.cfg.min_views)
        self.reset()

    def reset(self) -> None:
        self.shoulders.clear()
        self.torso.clear()
        self.last_reason = ""
        # The last keypoint frame's (box width px, width / box), and frames held since.
        self._held: tuple[float, float] | None = None
        self._held_frames = 0

    def hold(self, box_w: float, width: float) -> None:
        self._held = (box_w, width / box_w)
        self._held_frames = 0

    def held_factor(self, box_w: float) -> float | None:
        """width / box of the last keypoint frame, if it still applies to this box."""
        if self._held is None or self._held_frames >= self.cfg.hold_frames:
            return None
        held_w, factor = self._held
        if abs(box_w - held_w) > self.cfg.hold_tolerance * held_w:
            return None  # the box moved: a new pose or a new range, not the held one
        self._held_frames += 1
        return factor


def clean_pose(keypoints: BodyKeypoints, cfg: PoseWidthConfig) -> bool:
    """True when no confident elbow or wrist is outside the shoulders or raised above its
    elbow (arms hanging: the box is the body's width)."""
    left, right = keypoints.points["left_shoulder"], keypoints.points["right_shoulder"]
    lo, hi = sorted((left.x_px, right.x_px))
    margin = cfg.arm_out * keypoints.shoulder_width_px
    for elbow_name, wrist_name in ARMS:
        elbow, wrist = keypoints.points[elbow_name], keypoints.points[wrist_name]
        for joint in (elbow, wrist):
            if joint.score >= cfg.limb_score and not lo - margin <= joint.x_px <= hi + margin:
                return False
        if min(elbow.score, wrist.score) >= cfg.limb_score and wrist.y_px < elbow.y_px:
            return False  # forearm raised: a phone, a cup, a ball in front of the chest
    return True


def limb_span_px(keypoints: BodyKeypoints, cfg: PoseWidthConfig) -> float:
    """Horizontal extent (px) of the confident shoulders, elbows and wrists."""
    names = ("left_shoulder", "right_shoulder", *(n for arm in ARMS for n in arm))
    xs = [keypoints.points[n].x_px for n in names if keypoints.points[n].score >= cfg.limb_score]
    return max(xs) - min(xs) if len(xs) >= 2 else 0.0


def pose_width_px(
    box_tlwh: tuple[float, float, float, float],
    keypoints: BodyKeypoints | None,
    state: PoseWidthState,
    image_width_px: int,
) -> float:
    """The width (px) Eq. 5 should use for the target whose box is ``box_tlwh`` (x, y, w, h
    px) in an image ``image_width_px`` wide, given its keypoints (None: not measured this
    frame: the last keypoint frame's correction for up to ``hold_frames`` while the box
    keeps its width, else the box). Learns into ``state``; ``state.last_reason`` says
    which rule gave the width."""
    x, _, box_w, _ = box_tlwh
    box_w = max(float(box_w), 1.0)  # as Eq. 5 takes it: a box under 1 px is 1 px wide
    if keypoints is None:
        factor = state.held_factor(box_w)
        state.last_reason = "box: no keypoints" if factor is None else "held keypoint width"
        return box_w if factor is None else box_w * factor
    width = _width_px(x, box_w, keypoints, state, image_width_px)
    state.hold(box_w, width)
    return width


def _width_px(
    x: float, box_w: float, keypoints: BodyKeypoints, state: PoseWidthState, image_width_px: int
) -> float:
    cfg = state.cfg
    if keypoints.shoulder_score < cfg.min_score:
        state.last_reason = "box: no confident shoulders"
        return box_w
    shoulders_px = keypoints.shoulder_width_px
    if not (math.isfinite(shoulders_px) and shoulders_px >= 1.0):
        state.last_reason = "box: shoulders degenerate"
        return box_w
    torso_px = keypoints.torso_length_px
    use_torso = keypoints.hip_score >= cfg.min_score and torso_px >= 1.0
    cut = cut_by_side((x, 0, box_w, 0), image_width_px, cfg.edge_margin_px)
    ratio_now = box_w / shoulders_px
    if clean_pose(keypoints, cfg):
        # A ratio far from any neutral person's is the network failing (at 0.9 m it put
        # both shoulders 12-20 px apart in a 265 px box, each at score 0.9+), not a build.
        if not cut and cfg.learn_ratio_range[0] <= ratio_now <= cfg.learn_ratio_range[1]:
            state.shoulders.learn(box_w / shoulders_px)
            if use_torso:
                state.torso.learn(box_w / torso_px)
        state.last_reason = "box: clean pose"
        return box_w
    if limb_span_px(keypoints, cfg) < cfg.min_arm_span * box_w:
        # The arms do not reach across the box: what the keypoints miss is not arms but
        # their own failure (or a held object far from the hands): keep the box.
        state.last_reason = "box: the keypoints do not explain its width"
        return box_w
    # The wider of the two: a turn narrows the shoulders, a bow shortens the torso.
    predicted = state.shoulders.value * shoulders_px
    if use_torso:
        predicted = max(predicted, state.torso.value * torso_px)
    predicted *= 1.0 + cfg.near_margin
    # Two measures of this person's own, learned clean, may narrow the box further.
    both_learned = use_torso and state.shoulders.learned and state.torso.learned
    keep = cfg.min_keep_learned if both_learned else cfg.min_keep
    width = min(box_w, max(predicted, keep * box_w))
    state.last_reason = (
        "box: keypoints do not narrow it"
        if width == box_w
        else f"keypoints: arms widen the box ({'learned' if state.shoulders.learned else 'prior'})"
    )
    return width


class TargetWidth:
    """posewidth for the node: the keypoints of the target's box every ``every_n_frames``
    frames (their cost), ``pose_width_px`` on each frame; reset() on a new target.

    A keypoint failure (DetectorError: an unusable box or frame) is not a ranging
    failure: that frame is one without keypoints, and ``state.last_reason`` says why.
    """

    cue = "keypoints"  # the Person.range_cue of a distance from this width

    def __init__(
        self,
        landmarker: PoseLandmarker,
        every_n_frames: int = 3,
        cfg: PoseWidthConfig | None = None,
    ) -> None:
        checks.integer("every_n_frames", every_n_frames, 1, 100, PoseWidthError)
        self.landmarker = landmarker
        self.every_n_frames = every_n_frames
        self.state = PoseWidthState(cfg)
        self._frame = 0
        self.feet_row_px: float | None = None  # see SilhouetteWidth.feet_row_px
        self.held = False  # see SilhouetteWidth.held: this width follows the box each frame
        self.measured_px = math.nan  # see SilhouetteWidth.measured_px: not told apart here

    def reset(self) -> None:
        self.state.reset()
        self._frame = 0
        self.feet_row_px = None

    def width_px(self, frame_bgr: np.ndarray, box_tlwh: tuple[float, float, float, float]) -> float:
        """The width (px) Eq. 5 should use for the target's box in this frame."""
        keypoints, failure = None, ""
        self.feet_row_px = None
        if self._frame % self.every_n_frames == 0:
            self.feet_row_px = math.nan
            try:
                keypoints = self.landmarker.keypoints(frame_bgr, box_tlwh)
                self.feet_row_px = keypoints.feet_row_px
            except DetectorError as exc:
                failure = f" (keypoints failed: {exc})"
        self._frame += 1
        width = pose_width_px(box_tlwh, keypoints, self.state, frame_bgr.shape[1])
        self.state.last_reason += failure
        return width


class BandShape:
    """Her silhouette's profile (keypoints.silhouette_profile_px), each bin as a share of
    the band's width (keypoints.SILHOUETTE_PERCENTILE), learned from the frames whose band
    is all in view: per bin, the median of the last ``window``, once ``min_views`` are in.

    Then ``width_px`` gives every frame's band width from the bins in view: each bin's width
    over its share is a scale; the median of the scales within ``agree`` of their median.
    - A frame whose knees the frame's bottom cuts is measured by the same rows as when they
      were in view, not by the widest of what is left (the man of walk_in_man at 1.5-2 m:
      the percentile of the rows in view read him 2-3 % near).
    - A few odd bins are outvoted: a roof the network took into his shoulders' (+40-100 %),
      a ball before his chest, his legs seen as one or apart (-55 %). A clean frame's bins
      scatter by up to ~8 %.
    Before, and where no profile is given, the band's percentile as measured. clear() on a
    new target."""

    def __init__(self, window: int = 30, min_views: int = 5, agree: float = 0.15) -> None:
        self.min_views = min_views
        self.agree = agree
        self._views: deque[np.ndarray] = deque(maxlen=window)

    def clear(self) -> None:
        self._views.clear()

    @property
    def learned(self) -> bool:
        return len(self._views) >= self.min_views

    def width_px(self, band_px: float, profile_px: tuple[float, ...]) -> float:
        """The band's width (px) of a frame whose band percentile is ``band_px`` and whose
        profile is ``profile_px`` (nan bins: not in view; (): not known); learns the shares
        from a whole profile. nan if neither gives one."""
        profile = np.asarray(profile_px, dtype=np.float64)
        seen = np.isfinite(profile) & (profile > 0)
        if profile.size and seen.all() and math.isfinite(band_px) and band_px > 0:
            self._views.append(profile / band_px)
        if not (self.learned and profile.size and seen.any()):
            return band_px
        shares = np.median(np.stack(self._views), axis=0)
        scales = profile[seen] / shares[seen]
        first = np.median(scales)
        agree = scales[np.abs(scales / first - 1.0) <= self.agree]
        return float(np.median(agree if agree.size else scales))


class SilhouetteWidth:
    """The target's silhouette width for Eq. 5: the pose network's person mask in her box
    (keypoints.silhouette_width_px; once her band's shape is learned, BandShape's) every
    ``every_n_frames`` frames, divided by the calibration's ``silhouette_per_box`` so that
    it is in the box widths Eq. 5 was calibrated on. On the frames between, the last
    silhouette carried on at its change a frame from the mask frame before (held, a
    walker's lagged her: walk_in_wide read 4-7 % too far at 2.2 m; scaled by the box, the
    box's own jitter, which the silhouette leaves out, would come back). It ranges by the
    body, not by the box's padding: on distance_sweep, 0.04 m worst mean error where the box
    gives 0.09 m (`make compare`).

    It errs near where it can: never less than ``min_keep`` x the box (a turned or
    hunched body's narrow silhouette reads at most 1 / min_keep farther than the box). Not
    more than 0.6: a box takes in what stands beside the body (on walk_in_man SSDLite's box
    is 1.6x the man's outline at 2-3 m: at 0.7 the box, not his body, ranged him, 15 % near).
    Where the network fails or finds no silhouette, the box width; ``last_reason`` says
    why. reset() on a new target.

    ``feet_row_px`` after each width_px: the mask's feet row in that frame
    (keypoints.mask_feet_row_px; inf: cut by the frame; nan: none found; None: the network
    did not run).
    ``held``: that width is from earlier frames' silhouettes (extrapolated: not one to learn
    her width from).
    ``measured_px``: that width before the floor of the box (nan: the box's width). Where
    the floor raised it, the width is a bound, not a measure (learned.Ranger.width_range):
    on walk_in_man SSDLite's box took in a roof at 3-3.7 m, its floor read him 9-10 % near
    and, disagreeing with his feet row, was taken as the nearer cue.
    """

    cue = "silhouette"  # the Person.range_cue of a distance from this width

    def __init__(
        self,
        landmarker: PoseLandmarker,
        silhouette_per_box: float,
        every_n_frames: int = 1,
        min_keep: float = 0.6,
    ) -> None:
        checks.integer("every_n_frames", every_n_frames, 1, 100, PoseWidthError)
        checks.number(
            "silhouette_per_box", silhouette_per_box, 0.0, math.inf, PoseWidthError, low_open=True
        )
        checks.number("min_keep", min_keep, 0.0, 1.0, PoseWidthError, low_open=True)
        self.landmarker = landmarker
        self.silhouette_per_box = silhouette_per_box
        self.every_n_frames = every_n_frames
        self.min_keep = min_keep
        self.shape = BandShape()
        self.reset()

    def reset(self) -> None:
        self.shape.clear()
        # The last two mask frames' silhouettes (box px); none since a frame without one.
        self._recent: deque[float] = deque(maxlen=2)
        self._frame = 0
        self.last_reason = ""
        self.feet_row_px: float | None = None
        self.held = False
        self.measured_px = math.nan

    def width_px(self, frame_bgr: np.ndarray, box_tlwh: tuple[float, float, float, float]) -> float:
        """The width (px) Eq. 5 should use for the target's box in this frame."""
        box_w = float(box_tlwh[2])
        self.feet_row_px = None
        self.measured_px = math.nan
        if self._frame % self.every_n_frames == 0:
            self.feet_row_px = math.nan
            try:
                keypoints = self.landmarker.keypoints(frame_bgr, box_tlwh)
                silhouette = self.shape.width_px(
                    keypoints.silhouette_width_px, keypoints.silhouette_profile_px
                )
                self.feet_row_px = keypoints.feet_row_px
                reason = "box: no silhouette in the box"
            except DetectorError as exc:
                silhouette, reason = math.nan, f"box: keypoints failed: {exc}"
            if math.isfinite(silhouette) and silhouette > 0:
                self._recent.append(silhouette / self.silhouette_per_box)
                reason = "silhouette"
            else:
                self._recent.clear()
            self.last_reason = reason
        since = self._frame % self.every_n_frames
        self.held = since != 0 and bool(self._recent)
        self._frame += 1
        if not self._recent:
            return box_w
        width = self._recent[-1]
        if since and len(self._recent) == 2:
            # Her width's change a frame, from the last two mask frames: a walker's held
            # silhouette lags her (walk_in_wide: 4-7 % too far at 2.2 m, walking in).
            width += since * (self._recent[1] - self._recent[0]) / self.every_n_frames
        self.measured_px = width
        return max(width, self.min_keep * box_w)


def width_source(target_width: TargetWidth | SilhouetteWidth | None) -> str:
    """What Eq. 5's width comes from, for the node's start-up line."""
    if isinstance(target_width, SilhouetteWidth):
        return f"her silhouette, silhouette_per_box {target_width.silhouette_per_box:.4f}"
    if isinstance(target_width, TargetWidth):
        return "her box and keypoints"
    return "the box"

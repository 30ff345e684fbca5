"""Each person's own width, learned where their ground-plane range is trusted, and the
range of a box from the two cues (the feet row and a width) fused so that it errs near.

Eq. 5 assumes everyone is as wide as the person the camera was calibrated on; anyone
wider reads nearer, anyone narrower farther (the unsafe side). While a track's feet are in
view its ground-plane range (ground.py) is independent of its width, so each such frame
gives its width: box px x range / f. The median of the last ``window`` of them, with an
outlier gate once ``min_views`` are in (a box that swallowed a raised arm, a feet row the
detector drew short), is that track's width from then on, also when the feet leave the view.
Widths from a sharp feet row (the target's mask, ground.FeetRows) are kept apart from those
from a box's bottom, and once ``min_views`` of them are in, they alone give the width.

A feet row is not trusted where it reads the person farther than she can have walked since
her last range (max_walk_mps, and a few sigmas of the row): a mask ending at a coat's hem
or a dark shoe, feet coming into view. Such a row is refused (nothing is learned from it)
and the nearer of the two cues ranges her, until its ranges have moved as a walker's on
their own for ``trust_after_s`` (a wide person ranged near by the calibrated width, whose
feet then come into view, is not kept near for ever).

Fusion: inverse-variance mean of the ground range and the width range. Where the two
disagree by more than ``agree_sigmas`` of their combined sigma, one of them is wrong and
which is not known: the nearer one is taken (a follower that stops short is safe). A width
raised above the body's measured one (the silhouette's floor of the box) is a bound, not a
measure: the raise adds to its sigma, so a feet row that agrees with the body is not
outvoted by the box.
"""

from __future__ import annotations

import math
import statistics
from collections import OrderedDict, deque
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

from person_following.boxes import EDGE_MARGIN_PX, cut_by_side, side_hidden
from person_following.ranging.distance import Calibration, CalibrationError, distance_m
from person_following.ranging.ground import (
    CUT,
    FeetRow,
    feet_row_px,
)

GROUND = "ground"
LEARNED_WIDTH = "learned_width"
CALIBRATION_WIDTH = "calibration_width"
# The target only: her width jumped while her head row stayed put (a pose: arms out, a
# phone held up), and she is ranged where she stood (control.follow's pose_guard_m).
POSE_HELD = "pose_held"
RANGE_CUES = (GROUND, LEARNED_WIDTH, CALIBRATION_WIDTH, POSE_HELD)


@dataclass(frozen=True)
class RangingConfig:
    """window, min_views: widths kept per track (median; bounded) and needed before use.
    outlier_gate: once learned, a width this far (relative) from the median is not learned.
    max_tracks: tracks whose widths are kept (the least recently seen is forgotten).
    feet_row_sigma_px: one-sigma error of a box's bottom row as the feet row.
    sharp_row_sigma_px: a given feet row (ground.FeetRow) this sharp or sharper learns
        widths apart from the box's bottom's (WidthLearner's ``sharp``).
    max_row_off_box: a given feet row farther than this share of the box's height from the
        box's bottom is not this box's feet (the box's bottom is used).
    learned_width_sigma, calibration_width_sigma: relative one-sigma error of a width range
        by the track's own learned width / by the calibrated person's (someone else's:
        adults differ by +-25 % in width).
    unlearned_scale: with a ground plane, the target, where nothing of her own ranges her (no
        feet row, no learned width), is ranged by the calibrated person's width times this:
        the near end of how adults differ (calibration_width_sigma), so that a stranger
        narrower than the calibrated person does not read farther than she is
        (walk_far_narrow, 0.85x as wide, read 22-26 % far by it before her feet came into
        view). Where her feet range her the calibrated width is fused as it is. Without a
        ground plane (the paper's Eq. 5, the calibrated person followed) it is not applied.
    agree_sigmas: the two cues disagreeing by more than this many sigmas: the nearer one.
    max_ground_m: farther ground ranges are not used (a px of box there is decimetres).
    edge_margin_px: a box this near the image's left, right or top side is cut there, and a
        nearer person's box covering its side by more hides it (boxes.side_hidden): its width
        is not the person's, so nothing is learned from it.
    max_walk_mps: a feet row reading the person farther than her last range plus this speed
        (a walk away and the robot backing off) times the time since, and jump_sigmas of
        the row, is refused; ...
    max_gap_s: ... where her last range is no older than this;
    trust_after_s: refused rows whose own ranges moved as a walker's for this long are
        trusted again.
    """

    window: int = 30
    min_views: int = 5
    outlier_gate: float = 0.15
    max_tracks: int = 32
    feet_row_sigma_px: float = 6.0
    sharp_row_sigma_px: float = 3.0
    max_row_off_box: float = 0.15
    learned_width_sigma: float = 0.05
    calibration_width_sigma: float = 0.25
    unlearned_scale: float = 0.8
    agree_sigmas: float = 2.0
    max_ground_m: float = 8.0
    edge_margin_px: float = EDGE_MARGIN_PX
    max_walk_mps: float = 2.0
    jump_sigmas: float = 3.0
    max_gap_s: float = 1.0
    trust_after_s: float = 1.0

    def __post_init__(self) -> None:
        if not 1 <= self.min_views <= self.window <= 1000:
            raise CalibrationError("ranging: need 1 <= min_views <= window <= 1000")
        if not 0 < self.unlearned_scale <= 1:
            raise CalibrationError(
                f"ranging: unlearned_scale must be in (0, 1], got {self.unlearned_scale!r}"
            )
        if not 1 <= self.max_tracks <= 10000:
            raise CalibrationError(
                f"ranging: max_tracks must be in [1, 10000], got {self.max_tracks}"
            )
        for name in (
            "outlier_gate",
            "feet_row_sigma_px",
            "sharp_row_sigma_px",
            "max_row_off_box",
            "learned_width_sigma",
            "calibration_width_sigma",
            "agree_sigmas",
            "max_ground_m",
            "max_walk_mps",
            "jump_sigmas",
            "max_gap_s",
            "trust_after_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise CalibrationError(f"ranging: {name} must be > 0, got {value!r}")


class WidthLearner:
    """Widths (m) per key (a track id, or a track id and what measured the width): the
    median of the last ``window``, None until ``min_views``; bounded in keys and views.
    Views from a sharp feet row (``sharp``) are kept apart and, once ``min_views`` are in,
    give the width alone: a box's bottom biases its widths by up to ~10 %."""

    def __init__(self, cfg: RangingConfig | None = None) -> None:
        self.cfg = cfg or RangingConfig()
        # key -> (views from a box's bottom, views from a sharp feet row)
        self._views: OrderedDict[Hashable, tuple[deque[float], deque[float]]] = OrderedDict()

    def learn(self, key: Hashable, width_m: float, sharp: bool = False) -> bool:
        """Add one view; False (not learned) for a bad value or one the outlier gate
        (against the median of the views of its kind) refuses."""
        if not (math.isfinite(width_m) and width_m > 0):
            return False
        kinds = self._views.get(key)
        if kinds is None:
            kinds = self._views[key] = (
                deque(maxlen=self.cfg.window),
                deque(maxlen=self.cfg.window),
            )
            while len(self._views) > self.cfg.max_tracks:
                self._views.popitem(last=False)
        self._views.move_to_end(key)
        views = kinds[1 if sharp else 0]
        if len(views) >= self.cfg.min_views:
            median = statistics.median(views)
            if abs(width_m - median) > self.cfg.outlier_gate * median:
                return False
        views.append(width_m)
        return True

    def width_m(self, key: Hashable) -> float | None:
        """The learned width (m), or None before ``min_views`` views of either kind."""
        kinds = self._views.get(key)
        if kinds is None:
            return None
        for views in (kinds[1], kinds[0]):
            if len(views) >= self.cfg.min_views:
                return statistics.median(views)
        return None

    def first_views(self, key: Hashable) -> tuple[float, int] | None:
        """Before ``min_views``: the median of the sharp views there are, and how many (None
        without one): a person locked late (at 3.5 m) has her feet in view for a few frames
        only."""
        kinds = self._views.get(key)
        if kinds is None or not kinds[1]:
            return None
        return statistics.median(kinds[1]), len(kinds[1])

    def forget(self, key: Hashable) -> None:
        self._views.pop(key, None)

    def __len__(self) -> int:
        return len(self._views)


def _kind_key(key: Hashable, kind: str) -> Hashable:
    """The WidthLearner key of ``key``'s widths measured by ``kind`` ("": the box's)."""
    return (key, kind) if kind else key


@dataclass(frozen=True)
class Range:
    """A range (m), its one-sigma error (m), and which cue gave it (RANGE_CUES)."""

    distance_m: float
    sigma_m: float
    cue: str


def fuse(a: Range, b: Range, agree_sigmas: float) -> Range:
    """Inverse-variance mean of two ranges, or the nearer one where they disagree; the cue
    is the one that weighs more."""
    combined = math.hypot(a.sigma_m, b.sigma_m)
    if abs(a.distance_m - b.distance_m) > agree_sigmas * combined:
        return min(a, b, key=lambda r: r.distance_m)  # one is wrong: err near
    wa, wb = 1.0 / max(a.sigma_m, 1e-9) ** 2, 1.0 / max(b.sigma_m, 1e-9) ** 2
    d = (wa * a.distance_m + wb * b.distance_m) / (wa + wb)
    return Range(d, 1.0 / math.sqrt(wa + wb), a.cue if wa >= wb else b.cue)


@dataclass
class _Walk:
    """One track's last range and last trusted feet row's range (stamp s, m), and the feet
    rows refused since (the first's stamp, the last's stamp and range)."""

    stamp_s: float
    distance_m: float
    sigma_m: float = 0.0
    ground_s: float = math.nan
    ground_m: float = math.nan
    refused_since_s: float = math.nan
    refused_s: float = math.nan
    refused_m: float = math.nan


class WalkGate:
    """Whether a track's feet row is to be trusted against where she was: not farther than
    a walk away from her last trusted feet row's range, or, without a recent one, from her
    last range (RangingConfig's max_walk_mps ... trust_after_s)."""

    def __init__(self, cfg: RangingConfig) -> None:
        self.cfg = cfg
        self._walks: OrderedDict[Hashable, _Walk] = OrderedDict()

    def _near(self, dt_s: float, step_m: float, sigma_m: float) -> bool:
        """A step (m, away positive) in ``dt_s`` a walk makes (NaN/negative dt: no)."""
        cfg = self.cfg
        return 0 <= dt_s <= cfg.max_gap_s and (
            step_m <= cfg.max_walk_mps * dt_s + cfg.jump_sigmas * sigma_m
        )

    def trusted(self, key: Hashable, ground: Range, stamp_s: float) -> bool:
        """False where ``ground`` reads ``key`` farther than a walk from where she was
        (remembered by ranged); True without a recent range (or a stamp)."""
        walk = self._walks.get(key)
        if walk is None or not math.isfinite(stamp_s):
            return True
        if 0 <= stamp_s - walk.ground_s <= self.cfg.max_gap_s:
            ref_s, ref_m, sigma_m = walk.ground_s, walk.ground_m, ground.sigma_m
        elif 0 <= stamp_s - walk.stamp_s <= self.cfg.max_gap_s:
            # Her last range by a width: as sure as that width (the calibrated person's is
            # someone else's, +-25 %: a stranger locked at 3.5 m read 28 % near by it).
            ref_s, ref_m = walk.stamp_s, walk.distance_m
            sigma_m = math.hypot(ground.sigma_m, walk.sigma_m)
        else:
            return True  # time went back, or where she was is too old to bound this row
        if self._near(stamp_s - ref_s, ground.distance_m - ref_m, sigma_m):
            walk.refused_since_s = math.nan
            walk.ground_s, walk.ground_m = stamp_s, ground.distance_m
            return True
        # Refused: unless the refused rows have moved as a walker's for trust_after_s.
        walked = math.isfinite(walk.refused_since_s) and self._near(
            stamp_s - walk.refused_s, abs(ground.distance_m - walk.refused_m), ground.sigma_m
        )
        if not walked:
            walk.refused_since_s = stamp_s
        walk.refused_s, walk.refused_m = stamp_s, ground.distance_m
        if stamp_s - walk.refused_since_s < self.cfg.trust_after_s:
            return False
        walk.refused_since_s = math.nan
        walk.ground_s, walk.ground_m = stamp_s, ground.distance_m
        return True

    def ranged(
        self,
        key: Hashable,
        distance_m: float,
        stamp_s: float,
        ground_m: float,
        sigma_m: float = 0.0,
    ) -> None:
        """Remember ``key``'s range (``sigma_m``: its one sigma) at ``stamp_s``, and her
        trusted feet row's (``ground_m``; NaN: none this frame); the least recently ranged of
        more than max_tracks is forgotten."""
        if not math.isfinite(stamp_s):
            return
        walk = self._walks.get(key)
        if walk is None:
            walk = self._walks[key] = _Walk(stamp_s, distance_m)
            while len(self._walks) > self.cfg.max_tracks:
                self._walks.popitem(last=False)
        walk.stamp_s, walk.distance_m = stamp_s, distance_m
        walk.sigma_m = sigma_m if math.isfinite(sigma_m) and sigma_m > 0 else 0.0
        if math.isfinite(ground_m):
            walk.ground_s, walk.ground_m = stamp_s, ground_m
        self._walks.move_to_end(key)


class Ranger:
    """Ranges boxes by the ground plane (when the calibration has its GroundCamera) and
    by each track's learned width (the calibration's before it is learned)."""

    def __init__(self, calibration: Calibration, cfg: RangingConfig | None = None) -> None:
        self.calibration = calibration
        self.cfg = cfg or RangingConfig()
        self.widths = WidthLearner(self.cfg)
        self.walks = WalkGate(self.cfg)

    def width_range(
        self,
        key: Hashable,
        width_px: float,
        measured_px: float = math.nan,
        kind: str = "",
        box_px: float = math.nan,
    ) -> Range:
        """Eq. 5 with ``key``'s learned width, or the calibration's (cue says which).
        ``measured_px``: the body's width as measured, where ``width_px`` was raised above it
        (a floor of the box, the aspect's): the raise is a bound, not a measure, and adds to
        the sigma.
        ``kind``: what measured ``width_px`` where not the box ("silhouette"): its widths are
        learned apart (a box is 1.2-1.6x a silhouette, by person and clothes). Before one is
        learned, the box's learned width ranges the box (``box_px``): a man locked at 3.5 m
        had his box's width learned from 5.5 m on, and his silhouette by it read 25 % far."""
        cal = self.calibration
        learned = self.widths.width_m(_kind_key(key, kind)) if key is not None else None
        learned_rel = self.cfg.learned_width_sigma
        if learned is None and kind and key is not None:
            # Fewer views than min_views of what measures her now: as sure as they are few
            # (a stranger locked at 3.5 m; her box's width, learned beside, may not be hers:
            # SSDLite's box of that man grew 1.45x in one frame at 3.3 m, his body did not).
            first = self.widths.first_views(_kind_key(key, kind))
            if first is not None:
                learned, views = first
                learned_rel *= math.sqrt(self.cfg.min_views / views)
        if learned is None and kind and key is not None and math.isfinite(box_px):
            by_box = self.widths.width_m(key)
            if by_box is not None:
                # Her box's width is not her body's (a box is 1.2-1.6x a silhouette, by
                # person and clothes, and SSDLite's grew 1.45x on one man at 3.3 m): the
                # nearer of it and her silhouette by the calibrated person's width.
                d = distance_m(max(box_px, 1.0), cal.focal_length_px, by_box)
                d_cal = distance_m(max(width_px, 1.0), cal.focal_length_px, cal.person_width_m)
                if d_cal < d:
                    return Range(d_cal, d_cal * self.cfg.calibration_width_sigma, CALIBRATION_WIDTH)
                return Range(d, d * self.cfg.learned_width_sigma, LEARNED_WIDTH)
        width_m = learned if learned is not None else cal.person_width_m
        d = distance_m(max(width_px, 1.0), cal.focal_length_px, width_m)
        # A width from few views is unsure both ways: range her nearer by what the few views
        # add to a learned width's sigma, so that the unsure side is the near one.
        d *= 1.0 - (learned_rel - self.cfg.learned_width_sigma)
        if learned is None:
            rel, cue = self.cfg.calibration_width_sigma, CALIBRATION_WIDTH
        else:
            rel, cue = learned_rel, LEARNED_WIDTH
        if math.isfinite(measured_px) and 0 < measured_px < width_px:
            rel = math.hypot(rel, width_px / measured_px - 1.0)
        return Range(d, d * rel, cue)

    def feet_row(
        self,
        box_tlwh: Sequence[float],
        image_height_px: int,
        others_tlwh: Sequence[Sequence[float]] = (),
        given: FeetRow | None = None,
    ) -> FeetRow | None:
        """The row the feet range by, or None (feet not in view or hidden): the box decides
        whether its feet are in view, unless ``given`` (the mask's, ground.FeetRows) is CUT
        (her legs go on below the frame); ``given``, where near the box's bottom, is the row,
        else the box's bottom."""
        row = feet_row_px(box_tlwh, image_height_px, others_tlwh)
        if row is None or given is CUT:
            return None
        if (
            given is not None
            and math.isfinite(given.row_px)
            and abs(given.row_px - row) <= self.cfg.max_row_off_box * float(box_tlwh[3])
        ):
            return given
        return FeetRow(row, self.cfg.feet_row_sigma_px)

    def ground_range(self, row: FeetRow | None) -> Range | None:
        """The range of feet on ``row`` (feet_row's), or None (no row, no camera height, feet
        too near the horizon or beyond max_ground_m)."""
        camera = self.calibration.ground
        if row is None or camera is None:
            return None
        d = camera.distance_m(row.row_px)
        if not (math.isfinite(d) and 0 < d <= self.cfg.max_ground_m):
            return None
        return Range(d, camera.sigma_m(d, row.sigma_px), GROUND)

    def range(
        self,
        key: Hashable,
        box_tlwh: Sequence[float],
        image_size_px: tuple[int, int],
        width_px: float | None = None,
        others_tlwh: Sequence[Sequence[float]] = (),
        feet_row: FeetRow | None = None,
        learn: bool = True,
        measured_px: float = math.nan,
        stamp_s: float = math.nan,
        kind: str = "",
        followed: bool = False,
    ) -> Range:
        """The range of the person ``key`` (a track) whose box is ``box_tlwh`` in an image of
        ``image_size_px`` (width, height), ranged by ``width_px`` (default: the box's);
        ``others_tlwh``: the other people's boxes (a nearer one may hide the feet);
        ``feet_row``: a sharper feet row than the box's bottom (see feet_row);
        ``measured_px``: the body's width where ``width_px`` was raised above it (width_range).
        ``stamp_s``: the frame's stamp (s), for the walk gate (WalkGate; NaN: no gate).
        ``kind``: what measured ``width_px`` where not the box (width_range); the box's
        width is learned beside it.
        ``followed``: the target, the one the robot closes in on: where nothing of her own
        ranges her, the calibrated width at its near end (RangingConfig.unlearned_scale).
        The others keep Eq. 5 as is: the safety check makes its own near-side guess for them,
        and backs away only from what is there.
        Learns the width where the feet give a trusted range (unless not ``learn``: a width
        held from an earlier frame); never raises for a hidden foot."""
        r, trusted_m = self._range(
            key, box_tlwh, image_size_px, width_px, others_tlwh, feet_row, learn, measured_px,
            stamp_s, kind, followed,
        )  # fmt: skip
        if key is not None:
            self.walks.ranged(key, r.distance_m, stamp_s, trusted_m, r.sigma_m)
        return r

    def _range(
        self,
        key: Hashable,
        box_tlwh: Sequence[float],
        image_size_px: tuple[int, int],
        width_px: float | None,
        others_tlwh: Sequence[Sequence[float]],
        feet_row: FeetRow | None,
        learn: bool,
        measured_px: float,
        stamp_s: float,
        kind: str,
        followed: bool,
    ) -> tuple[Range, float]:
        """range's, and the trusted feet row's range (NaN: none)."""
        box_px = float(box_tlwh[2])
        width_px = box_px if width_px is None else float(width_px)
        by_width = self.width_range(key, width_px, measured_px, kind, box_px)
        row = self.feet_row(box_tlwh, image_size_px[1], others_tlwh, feet_row)
        ground = self.ground_range(row)
        if ground is None:
            if (
                followed
                and self.calibration.ground is not None
                and by_width.cue == CALIBRATION_WIDTH
                and (key is None or self.widths.width_m(key) is None)
            ):
                # Nothing of her own ranges her: the near end of how adults differ. (With her
                # box's width learned, the nearer of it and the calibrated width is a bound.)
                k = self.cfg.unlearned_scale
                by_width = Range(by_width.distance_m * k, by_width.sigma_m * k, CALIBRATION_WIDTH)
            return by_width, math.nan
        if key is not None and not self.walks.trusted(key, ground, stamp_s):
            nearer = min(ground, by_width, key=lambda r: r.distance_m)
            return nearer, math.nan  # not trusted: the nearer
        margin = self.cfg.edge_margin_px
        # A side cut by the image, or hidden by a nearer person, is no edge of the person: her
        # width learned from it would be too narrow, and read her too far when her feet go.
        whole = (
            box_tlwh[1] > margin
            and not cut_by_side(box_tlwh, image_size_px[0], margin)
            and not side_hidden(box_tlwh, others_tlwh, margin)
        )
        if key is not None and whole and learn:
            sharp = row.sigma_px <= self.cfg.sharp_row_sigma_px
            scale = ground.distance_m / self.calibration.focal_length_px
            self.widths.learn(_kind_key(key, kind), width_px * scale, sharp=sharp)
            if kind:
                self.widths.learn(key, box_px * scale, sharp=sharp)
        return fuse(ground, by_width, self.cfg.agree_sigmas), ground.distance_m

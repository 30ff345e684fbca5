"""The followed person's distance, filtered over time and robust to arms.

Eq. 5 reads distance from the box width, and the paper notes the estimate degrades
"as the hand is raised wider": an arm held out widens the box, the person seems
nearer, and the robot backs away. A body's height does not change when an arm
moves, so while the whole body is in view (box not cut at the top or bottom) the
width is checked against what the height predicts, with the person's own
width/height ratio learned from views where the two agreed. A width that jumps
without the height is replaced by the height's prediction. When the box is cut
vertically (too near, feet out of view) the height says nothing and the width is used.

A box cut by the image's left or right side is narrower than the person, so Eq. 5 puts
her too far: the unsafe side, a follower drives into her. Her head row does not move when
she steps half out of view: on a level camera, the rows between her head and the horizon
(the image's middle row) times her distance is a constant of her and of the lens height,
learned (median) from views not cut at any side. A side-cut box then reads the nearer of
Eq. 5 and that head-row distance; before any such view it reads Eq. 5.
The result is then low-pass filtered with a time constant, over frame stamps. A low-pass
lags a walking person by her rate of range change x the time constant (0.3 s at 1 m/s:
0.3 m, 10 % at 3 m, most of walk.bag's error at 2-3.5 m), so that lag is added back: the
slope of the raw distances over ``speed_window_s`` (at most ``max_lag_rate_mps``) x the
time constant, but never past the newest raw distance (a walk's slope outlives the walk).

The target's own speed along the camera axis (what a follower must match) comes from the
same samples: the robot's forward travel, integrated from its speed, is added to each
distance, which turns them into the target's position along the axis; a least-squares
line through the last ``speed_window_s`` of those positions gives her speed. A camera on
the axle midpoint measures depth (Eq. 5 is depth, not range), and the robot's forward
motion changes depth one to one, whatever the bearing.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from person_following.boxes import BOTTOM_CUT_PX, EDGE_MARGIN_PX, cut_by_side, side_hidden
from person_following.ranging.distance import Calibration
from person_following.ranging.ground import head_row_distance_m
from person_following.ranging.learned import (
    CALIBRATION_WIDTH,
    GROUND,
    LEARNED_WIDTH,
    POSE_HELD,
    Range,
)
from person_following.tracking.tracker import TrackingError

# At a low frame rate (a busy machine) the window may hold too few samples for a slope;
# samples up to this many windows old then complete the minimum, older ones never do.
SPEED_HOLD_WINDOWS = 3.0


@dataclass(frozen=True)
class DistanceFilterConfig:
    """time_constant_s: low-pass time constant (0 = no smoothing).
    width_tolerance: relative width deviation from the height's prediction still believed.
    aspect_window: views of the width/height ratio kept (median; bounded).
    min_aspect_views: views needed before the height may overrule the width.
    edge_margin_px: a box edge this near an edge of the image is cut ...
    bottom_margin_px: ... and, for the whole-body check, a bottom edge this near the bottom.
    min_head_rise_px: a head fewer rows than this above the horizon gives no head-row distance
        (the head row's lever is the person's height above the lens: small for a tall lens).
    speed_window_s: the target's speed is the slope over this much of the newest samples.
    min_speed_samples: samples (spanning half the window) needed before a speed is given;
        older ones than the window are kept to make up this number (up to 3 windows old).
    max_speed_samples: samples kept at most (bounds the history at any frame rate).
    max_lag_rate_mps: the low-pass lag is added back for range rates up to this (a walk).
    pose_tolerance: the width reading her nearer than her recent head rows predict by more
        than this (relative) is a pose change (arms out, a phone or a ball held up) if her
        head row moved by less than head_still (relative) ...
    max_pose_hold_s: ... and then, for up to this long, she is held where she stood
        (pose_guard_m).
    min_pose_rise_px: the head row guards against a pose only this many rows or more above
        the horizon (a box top jitters by 2-4 px: 5 % of 60 px).
    camera_height_m, person_height_m: before her head row is learned, a box a nearer
        person's hides a side of is ranged no farther than her head row says for a person
        this tall, seen by a lens this high (the safety check's; 0 = no such bound). A
        taller person reads nearer.
    """

    time_constant_s: float = 0.3
    width_tolerance: float = 0.15
    aspect_window: int = 30
    min_aspect_views: int = 3
    edge_margin_px: float = EDGE_MARGIN_PX
    bottom_margin_px: float = BOTTOM_CUT_PX
    min_head_rise_px: float = 12.0
    speed_window_s: float = 0.8
    min_speed_samples: int = 3
    max_speed_samples: int = 64
    max_lag_rate_mps: float = 1.5
    pose_tolerance: float = 0.06
    head_still: float = 0.04
    max_pose_hold_s: float = 3.0
    min_pose_rise_px: float = 60.0
    camera_height_m: float = 0.0
    person_height_m: float = 1.55

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_constant_s) and self.time_constant_s >= 0):
            raise TrackingError(f"time_constant_s must be >= 0, got {self.time_constant_s}")
        if not 0.0 < self.width_tolerance < 1.0:
            raise TrackingError(f"width_tolerance must be in (0, 1), got {self.width_tolerance}")
        if self.aspect_window < 1 or not 1 <= self.min_aspect_views <= self.aspect_window:
            raise TrackingError("need 1 <= min_aspect_views <= aspect_window")
        if not (math.isfinite(self.speed_window_s) and 0.05 <= self.speed_window_s <= 5.0):
            raise TrackingError(f"speed_window_s must be in [0.05, 5], got {self.speed_window_s}")
        if not 2 <= self.min_speed_samples <= self.max_speed_samples <= 1000:
            raise TrackingError("need 2 <= min_speed_samples <= max_speed_samples <= 1000")
        if not (math.isfinite(self.max_lag_rate_mps) and self.max_lag_rate_mps >= 0):
            raise TrackingError(f"max_lag_rate_mps must be >= 0, got {self.max_lag_rate_mps}")
        for name in ("pose_tolerance", "head_still"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise TrackingError(f"{name} must be in (0, 1), got {getattr(self, name)}")
        if not (math.isfinite(self.max_pose_hold_s) and self.max_pose_hold_s >= 0):
            raise TrackingError(f"max_pose_hold_s must be >= 0, got {self.max_pose_hold_s}")
        if not (math.isfinite(self.min_pose_rise_px) and self.min_pose_rise_px > 0):
            raise TrackingError(f"min_pose_rise_px must be > 0, got {self.min_pose_rise_px}")
        for name in ("camera_height_m", "person_height_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise TrackingError(f"{name} must be >= 0, got {getattr(self, name)}")


class SpeedEstimator:
    """The target's speed along the camera axis (m/s, away positive) from her distance
    samples and the robot's forward speed; reset() when the target changes.

    Each sample is (stamp, distance + the robot's travel so far): her position along the
    axis. The speed is the least-squares slope of the samples of the last ``window_s``
    (or the newest ``min_samples``, if no older than SPEED_HOLD_WINDOWS windows), NaN until
    ``min_samples`` of them span half the window. A longer gap, or a stamp going back,
    starts over: an old slope says nothing about now.
    """

    def __init__(self, window_s: float, min_samples: int, max_samples: int) -> None:
        self.window_s = window_s
        self.min_samples = min_samples
        self._samples: deque[tuple[float, float]] = deque(maxlen=max_samples)
        self.reset()

    def reset(self) -> None:
        self._samples.clear()
        self._travel_m = 0.0
        self.speed_mps = math.nan

    def rescale(self, factor: float) -> None:
        """Scale the samples' distances by ``factor`` (they were ranged by a width off by
        it); the travel part is kept. The speed is the new samples' slope."""
        travel = self._travel_m
        self._samples = deque(
            ((t, (x - travel) * factor + travel) for t, x in self._samples),
            maxlen=self._samples.maxlen,
        )
        self.speed_mps = self._slope()

    def update(self, stamp_s: float, distance_m: float, robot_speed_mps: float) -> float:
        """Add the distance (m) seen at ``stamp_s`` (s) while the robot drives forward at
        ``robot_speed_mps`` (m/s, since the previous sample); returns the speed (m/s)."""
        if not (math.isfinite(stamp_s) and math.isfinite(distance_m)):
            return self.speed_mps
        if self._samples:
            dt = stamp_s - self._samples[-1][0]
            if dt == 0.0:
                return self.speed_mps  # the same frame twice
            if not 0.0 < dt <= SPEED_HOLD_WINDOWS * self.window_s:
                self.reset()
            elif math.isfinite(robot_speed_mps):
                self._travel_m += robot_speed_mps * dt
        self._samples.append((stamp_s, distance_m + self._travel_m))
        while (
            len(self._samples) > self.min_samples and self._samples[0][0] < stamp_s - self.window_s
        ):
            self._samples.popleft()
        while self._samples[0][0] < stamp_s - SPEED_HOLD_WINDOWS * self.window_s:
            self._samples.popleft()
        self.speed_mps = self._slope()
        return self.speed_mps

    def _slope(self) -> float:
        n = len(self._samples)
        if n < self.min_samples or self._samples[-1][0] - self._samples[0][0] < self.window_s / 2:
            return math.nan
        t_mean = sum(t for t, _ in self._samples) / n
        x_mean = sum(x for _, x in self._samples) / n
        stt = sum((t - t_mean) ** 2 for t, _ in self._samples)
        stx = sum((t - t_mean) * (x - x_mean) for t, x in self._samples)
        return stx / stt if stt > 0 else math.nan


class RobotTravel:
    """The robot's forward travel from its measured speeds, so that the speed it drove
    between two frames is known at the frames' own stamps, not at whatever time a speed
    message happened to come last. Each speed holds from its stamp until the next one.
    At most ``max_samples`` are kept.
    """

    def __init__(self, max_samples: int = 64, max_extrapolation_s: float = 0.5) -> None:
        # (stamp s, speed m/s, travel m at stamp)
        self._samples: deque[tuple[float, float, float]] = deque(maxlen=max_samples)
        self.max_extrapolation_s = max_extrapolation_s

    def add(self, stamp_s: float, speed_mps: float) -> None:
        """A measured forward speed (m/s) at ``stamp_s`` (s); out-of-order ones are dropped."""
        if not (math.isfinite(stamp_s) and math.isfinite(speed_mps)):
            return
        if not self._samples:
            self._samples.append((stamp_s, speed_mps, 0.0))
            return
        t, v, travel = self._samples[-1]
        if stamp_s > t:
            self._samples.append((stamp_s, speed_mps, travel + v * (stamp_s - t)))

    def travel_at(self, t_s: float) -> float | None:
        """Travel (m, from an arbitrary origin) at ``t_s``; None outside what is known
        (before the oldest sample, or more than max_extrapolation_s after the newest)."""
        if not self._samples or t_s < self._samples[0][0]:
            return None
        if t_s - self._samples[-1][0] > self.max_extrapolation_s:
            return None
        i = bisect.bisect_right(self._samples, t_s, key=lambda s: s[0]) - 1
        t, v, travel = self._samples[i]
        return travel + v * (t_s - t)

    def mean_speed_mps(self, t0_s: float, t1_s: float) -> float | None:
        """The mean forward speed (m/s) over [t0_s, t1_s]; None if not known."""
        a, b = self.travel_at(t0_s), self.travel_at(t1_s)
        if a is None or b is None or not t1_s > t0_s:
            return None
        return (b - a) / (t1_s - t0_s)


POSE_AGREED_FRAMES = 7  # the agreeing frames (~0.5 s) pose_guard_m keeps: their median


class DistanceFilter:
    """One target's distance and speed; reset() when the target changes."""

    def __init__(self, calibration: Calibration, cfg: DistanceFilterConfig | None = None) -> None:
        self.calibration = calibration
        self.cfg = cfg or DistanceFilterConfig()
        self.speed = SpeedEstimator(
            self.cfg.speed_window_s, self.cfg.min_speed_samples, self.cfg.max_speed_samples
        )
        # The raw distance's own rate (no robot travel): what the low-pass lags behind.
        self.rate = SpeedEstimator(
            self.cfg.speed_window_s, self.cfg.min_speed_samples, self.cfg.max_speed_samples
        )
        self.reset()

    @property
    def speed_mps(self) -> float:
        """The target's speed along the camera axis (m/s, away positive; NaN = not known)."""
        return self.speed.speed_mps

    def reset(self) -> None:
        self.speed.reset()
        self.rate.reset()
        self._lowpass_m = math.nan
        self._aspects: deque[float] = deque(maxlen=self.cfg.aspect_window)
        self._head_rows: deque[float] = deque(maxlen=self.cfg.aspect_window)  # rise px x m
        self.distance_m = math.nan
        self.width_used_px = math.nan
        self.cue = CALIBRATION_WIDTH  # which cue ranged the last frame (learned.RANGE_CUES)
        # The last calibration-width range over Eq. 5's (the ranger's unlearned_scale).
        self._unlearned_ratio = 1.0
        self._stamp_s = math.nan
        # The recent frames whose width and head row agreed: (stamp s, distance m, rise px).
        self._agreed: deque[tuple[float, float, float]] = deque(maxlen=POSE_AGREED_FRAMES)
        self._pose_since_s = math.nan
        self.pose_held = False  # the last frame held her where she stood (a pose change)

    def rescale(self, factor: float) -> None:
        """Scale the distance history by ``factor``: what ranged it was off by that much."""
        if not (math.isfinite(factor) and factor > 0):
            return
        self.speed.rescale(factor)
        self.rate.rescale(factor)
        self._lowpass_m *= factor
        self._agreed = deque(
            ((t, d * factor, rise) for t, d, rise in self._agreed), maxlen=self._agreed.maxlen
        )

    def effective_width_px(
        self,
        box_tlwh: tuple[float, float, float, float],
        image_height_px: int,
        legs_cut: bool = False,
    ) -> float:
        """The width Eq. 5 should use for ``box_tlwh`` (px), learning the aspect as it goes.
        ``legs_cut``: her mask shows her legs going on below the frame (ground.CUT), whatever
        the box's bottom says."""
        _, y, w, h = box_tlwh
        # A box of legs cut by the image's bottom may stop a few rows short of it (SSDLite's
        # of a woman at 2.6 m ended 28 px above it: her height would read her 13 % too far).
        whole_body = (
            not legs_cut
            and y >= self.cfg.edge_margin_px
            and y + h <= image_height_px - self.cfg.bottom_margin_px
            and h > 0
        )
        if not whole_body:
            return float(w)
        if len(self._aspects) >= self.cfg.min_aspect_views:
            expected = float(np.median(self._aspects)) * h
            if abs(w - expected) > self.cfg.width_tolerance * expected:
                return expected  # the width moved and the height did not: arms, not range
        self._aspects.append(w / h)
        return float(w)

    def side_cut_bound_m(
        self,
        box_tlwh: tuple[float, float, float, float],
        width_distance_m: float,
        image_size_px: tuple[int, int],
        others_tlwh: list | None = None,
    ) -> float:
        """``width_distance_m`` (Eq. 5 on the box), or nearer when the box is cut at the
        image's left or right side, or a nearer person's box hides one of its sides
        (boxes.side_hidden; ``others_tlwh``: the other people's boxes), and her learned head
        row says so; learns the head row from boxes not cut at a side.
        image_size_px: (width, height); width 0 = never cut."""
        y = box_tlwh[1]
        image_width_px, image_height_px = image_size_px
        margin = self.cfg.edge_margin_px
        rise_px = image_height_px / 2.0 - y
        if y <= margin or rise_px < self.cfg.min_head_rise_px:
            return width_distance_m  # head cut, or too near the horizon to range by
        hidden = side_hidden(box_tlwh, others_tlwh or [], margin)
        cut_side = hidden or (image_width_px > 0 and cut_by_side(box_tlwh, image_width_px, margin))
        if not cut_side:
            self._head_rows.append(width_distance_m * rise_px)
            return width_distance_m
        if len(self._head_rows) >= self.cfg.min_aspect_views:
            return min(width_distance_m, float(np.median(self._head_rows)) / rise_px)
        if not hidden or self.cfg.camera_height_m <= 0:
            return width_distance_m
        # Behind someone from the start (bags/partly_hidden.bag: a woman behind a nearer one,
        # her box 64 % of her width, read 55 % too far): a person this tall, to err near.
        head_m = head_row_distance_m(
            rise_px,
            self.calibration.focal_length_px,
            self.cfg.person_height_m,
            self.cfg.camera_height_m,
        )
        return min(width_distance_m, head_m)

    def pose_guard_m(
        self,
        box_tlwh: tuple[float, float, float, float],
        width_distance_m: float,
        image_size_px: tuple[int, int],
        stamp_s: float,
        trusted: bool = False,
    ) -> float:
        """``width_distance_m``, or the distance she was at where her width changed and her
        head did not: arms out, a phone or a ball held up widen her box or silhouette, and
        Eq. 5 would read her nearer by it (15 % median, 29 % at worst for the ball in
        hold_up.bag), although her head row stays put.

        The frames whose width and head row agreed are kept (the last POSE_AGREED_FRAMES,
        ~0.5 s). Where the width's distance is nearer than the one their head rows predict
        (d x rise is a constant of her height on a level camera: median(d x rise) / rise)
        by more than pose_tolerance, her head row is within head_still of theirs and their
        distances within twice pose_tolerance of each other, and the raw distance's rate
        over the speed window no more than that either (she stood, not walked), she is
        taken to stand where she stood: their median distance, half the tolerance nearer at
        most, for at most max_pose_hold_s. A head that moved (she walks, bends, sits,
        crouches) lets the width range her; so does a head cut by the image's top or fewer
        than min_pose_rise_px rows above the horizon (the head row's lever is her height
        above the lens), and a box cut by the image's side (side_cut_bound_m's). A width
        that reads her farther is taken as it is: the box's top is too unsteady to tell a
        turn from a step back (distance_sweep's 0.2 m steps at 1.7 m moved it by 3 %, not
        12 %). image_size_px: (width, height).

        ``trusted``: a distance not from a width (her feet row), only recorded as agreed.
        The head row is the box's top: the pose network's mask gave no steadier one (its top
        took in what stood behind her head, 20-30 px above it in 5 % of the frames)."""
        cfg = self.cfg
        self.pose_held = False
        image_width_px, image_height_px = image_size_px
        rise_px = image_height_px / 2.0 - box_tlwh[1]
        side = image_width_px > 0 and cut_by_side(box_tlwh, image_width_px, cfg.edge_margin_px)
        if box_tlwh[1] <= cfg.edge_margin_px or rise_px < cfg.min_pose_rise_px or side:
            self._agreed.clear()
            return width_distance_m
        agreed = self._agreed
        if agreed and stamp_s < agreed[-1][0]:
            agreed.clear()  # time went back
        while agreed and stamp_s - agreed[0][0] > cfg.max_pose_hold_s:
            agreed.popleft()
        if agreed and not trusted:
            head_m = float(np.median([d * r for _, d, r in agreed])) / rise_px
            off = width_distance_m / head_m - 1.0
            rise_ref = float(np.median([r for _, _, r in agreed]))
            ds = [d for _, d, _ in agreed]
            # Not walking then: their spread, and the raw distance's rate over the speed
            # window (hold_up at 2.1 m: readings a few frames near flattened his walk-in at
            # 1.2 m/s to 11 %; held there, he read 10 % far). A rate not known yet: the spread.
            moved_m = abs(self.rate.speed_mps) * cfg.speed_window_s
            stood = max(ds) / min(ds) - 1.0 < 2 * cfg.pose_tolerance and not (
                moved_m > 2 * cfg.pose_tolerance * min(ds)
            )
            still = abs(rise_px / rise_ref - 1.0) < cfg.head_still
            if off < -cfg.pose_tolerance and still and stood:
                if not math.isfinite(self._pose_since_s):
                    self._pose_since_s = stamp_s
                if stamp_s - self._pose_since_s <= cfg.max_pose_hold_s:
                    self.pose_held = True
                    # Nearer than she stood by half the tolerance at most.
                    stood_m = float(np.median(ds))
                    return max(width_distance_m, stood_m * (1.0 - cfg.pose_tolerance / 2))
        self._pose_since_s = math.nan
        agreed.append((stamp_s, width_distance_m, rise_px))
        return width_distance_m

    def update(
        self,
        box_tlwh: tuple[float, float, float, float],
        image_height_px: int,
        stamp_s: float,
        robot_speed_mps: float = 0.0,
        image_width_px: int = 0,
        pose_width_px: float | None = None,
        range_fn: Callable[[float], Range] | None = None,
        legs_cut: bool = False,
        others_tlwh: list | None = None,
    ) -> float:
        """Filtered distance (m) of the target whose box is ``box_tlwh`` (px) at ``stamp_s`` (s).

        robot_speed_mps: the robot's forward speed (m/s) since the previous frame, for the
        target's speed (``speed_mps``); 0 = standing, as without it.
        image_width_px: for telling a box cut at the left or right (0 = never cut).
        pose_width_px: the width her keypoints give (posewidth.TargetWidth) in place of the
            box's, for Eq. 5 only; the box's edges still tell whether it is cut.
        range_fn: the range of the width used (px) by the ground plane and her learned width
            (learned.Ranger.range); None = Eq. 5 with the calibration's width.
        legs_cut: her mask shows her legs cut by the frame (effective_width_px).
        others_tlwh: the other people's boxes: a nearer one may hide a side of hers
            (side_cut_bound_m).
        """
        x, y, w, h = box_tlwh
        if pose_width_px is not None and math.isfinite(pose_width_px) and pose_width_px > 0:
            w = pose_width_px
        width = max(self.effective_width_px((x, y, w, h), image_height_px, legs_cut), 1.0)
        self.width_used_px = width
        earlier_cue = self.cue
        if range_fn is None:
            by_width_m, self.cue = self.calibration.distance_m(width), CALIBRATION_WIDTH
        else:
            ranged = range_fn(width)
            by_width_m, self.cue = ranged.distance_m, ranged.cue
        eq5_m = self.calibration.distance_m(width)
        if self.cue == CALIBRATION_WIDTH and eq5_m > 0:
            self._unlearned_ratio = by_width_m / eq5_m
        elif earlier_cue == CALIBRATION_WIDTH and self.cue in (GROUND, LEARNED_WIDTH):
            # Her first range by her own feet or width after the calibrated person's width:
            # the distances before were off by the ratio of the two widths, not where she
            # was (the low-pass carried walk_far_narrow's 20 % into her first ground frames).
            self.rescale(by_width_m / (eq5_m * self._unlearned_ratio))
        by_width_m = self.pose_guard_m(
            box_tlwh, by_width_m, (image_width_px, image_height_px), stamp_s, self.cue == GROUND
        )
        if self.pose_held:
            self.cue = POSE_HELD
        raw = self.side_cut_bound_m(
            box_tlwh, by_width_m, (image_width_px, image_height_px), others_tlwh
        )
        # The unfiltered distance: the regression is its own filter, and a low-pass in
        # front of it would only add lag.
        self.speed.update(stamp_s, raw, robot_speed_mps)
        rate = self.rate.update(stamp_s, raw, 0.0)
        dt = stamp_s - self._stamp_s if math.isfinite(self._stamp_s) else math.nan
        self._stamp_s = stamp_s
        tau = self.cfg.time_constant_s
        if not math.isfinite(self._lowpass_m) or not math.isfinite(dt) or dt < 0 or tau == 0:
            self._lowpass_m = raw
        else:
            self._lowpass_m += (1.0 - math.exp(-dt / tau)) * (raw - self._lowpass_m)
        lag_m = 0.0
        if math.isfinite(rate) and tau > 0:
            limit = self.cfg.max_lag_rate_mps
            lag_m = min(max(rate, -limit), limit) * tau
        # The lag added back carries the low-pass up to the newest raw distance, never past
        # it: past it, the slope of a walk that just ended overshoots (walk_in_man stopping
        # at 1.5 m read 7 % near where his raw distances read 3.4 %).
        low, high = sorted((raw, self._lowpass_m))
        self.distance_m = min(max(self._lowpass_m + lag_m, low), high)
        return self.distance_m

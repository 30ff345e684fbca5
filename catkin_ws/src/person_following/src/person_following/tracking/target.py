"""Which track is the person to follow: a state machine over the tracker's output.

    idle ──(a track in the middle, in range, for lock_time_s; or ~select)──> locked
    locked ──(target not seen, or seen but not looking like the target)──> occluded
    occluded ──(unseen for occluded_timeout_s)──> searching
    searching ──(search_time_s)──> lost
    occluded | searching | lost ──(re-acquired)──> locked
    locked | occluded ──(a look-alike in view, and motion and size cannot tell)──> ambiguous
    ambiguous ──(one track continues her motion and size)──> locked
    any ──(~release)──> idle;  any ──(~select id)──> locked on that track
    start ──(her looks remembered from a run just before: recall())──> lost

The target's looks (appearance.py) are learned online, slowly, as up to max_views views
(a robot that follows sees her back most of the time, not the front it locked on), and
only from clean views: a confident match, not overlapped by another box, not cut by the image edge.
They are what keeps the lock honest: the tracker may hand the target's id to
someone else in a crossing, so a track whose looks disagree is refused even if it
carries the target's id, and after an occlusion another track is taken only if it
looks clearly like the target and clearly more so than anyone else in view.

The look-alike rule. Colour histograms cannot tell two people in one uniform apart.
While two tracks in view both look like the target (similarity >= lookalike_similarity)
and for lookalike_memory_s after, appearance only says "one of these two"; who she is comes from
motion and geometry: her box must continue where her own recent boxes lead (centre
moving at her measured image speed, within a gate that grows while she is unseen) and
keep her size (box height, or width when the box is cut at the top or bottom; a person
nearer or farther than her has another size). Her own track is followed only while it
does so; another track is taken only if it is the single one that does; appearance alone
never hands her over. When nobody, or more than one, fits, the robot stops and waits in
state "ambiguous" (no search turn while a look-alike is in view).

Times come from the caller (frame stamps, seconds), so a replayed bag behaves as live.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from person_following.boxes import EDGE_MARGIN_PX
from person_following.tracking import appearance as app
from person_following.tracking.memory import TargetMemory
from person_following.tracking.tracker import Track, TrackingError

IDLE, LOCKED, OCCLUDED, SEARCHING, LOST = "idle", "locked", "occluded", "searching", "lost"
AMBIGUOUS = "ambiguous"  # a look-alike in view and motion and size cannot tell: wait
STATES = (IDLE, LOCKED, OCCLUDED, AMBIGUOUS, SEARCHING, LOST)
GEOMETRY_VIEWS = 30  # the target's recent boxes kept for the look-alike rule
# An operator's ~select of a track that is tracked but not describable this frame (hidden,
# or cut by the image edge) waits this long for a view of it, then is dropped.
SELECT_WAIT_S = 1.0


@dataclass(frozen=True)
class TargetConfig:
    """Timings (s) and appearance thresholds (similarity 0..1, see appearance.py).

    The thresholds were set on rendered scenes of the three cast members: the same
    person scores 0.9-1.0 against their own model, the red-jacket look-alike about 0.3,
    the grey man about 0.1; an honest partly hidden view of the target about 0.6-0.8.
    """

    lock_time_s: float = 1.0  # in the middle region and in range this long -> locked
    occluded_timeout_s: float = 1.0  # unseen this long -> searching
    search_time_s: float = 3.0  # searching this long -> lost
    accept_similarity: float = 0.55  # the target's own track must look at least this alike
    reacquire_similarity: float = 0.75  # another track must look this alike to be taken
    reacquire_margin: float = 0.15  # ... and this much more than the next best candidate
    reacquire_frames: int = 2  # ... on this many consecutive frames
    mismatch_frames: int = 2  # the target's track looks wrong this often -> let go of it
    update_similarity: float = 0.8  # learn only from views at least this alike
    update_rate: float = 0.05  # EMA weight of one view (about 20 views to turn the model)
    clean_max_covered: float = 0.05  # learn only if no other box covers more of it
    edge_margin_px: float = EDGE_MARGIN_PX  # a box this near the image side is cut: do not learn
    lookalike_similarity: float = 0.7  # another track this alike: appearance cannot separate
    lookalike_memory_s: float = 2.0  # the look-alike rule holds this long after one was seen
    size_tolerance: float = 0.25  # her size may change by this ratio (1.25x) at most ...
    position_gate: float = 0.75  # ... and her centre move this many of her box widths from
    position_gate_per_s: float = 1.5  # where her motion leads, plus this many per second unseen
    max_position_gate: float = 3.0  # (at most this many)
    velocity_window_s: float = 0.6  # her image speed: slope of her box centres over this
    new_view_frames: int = 5  # a clean view unlike her others this often running: a new view
    max_views: int = 3  # views of her kept (front, back, ...): bounded

    def __post_init__(self) -> None:
        for name in (
            "lock_time_s",
            "occluded_timeout_s",
            "search_time_s",
            "lookalike_memory_s",
            "size_tolerance",
            "position_gate",
            "position_gate_per_s",
            "max_position_gate",
            "velocity_window_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise TrackingError(f"{name} must be >= 0, got {value}")
        for name in (
            "accept_similarity",
            "reacquire_similarity",
            "reacquire_margin",
            "update_similarity",
            "update_rate",
            "clean_max_covered",
            "lookalike_similarity",
        ):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise TrackingError(f"{name} must be in [0, 1], got {value}")
        if self.reacquire_similarity < self.accept_similarity:
            raise TrackingError("reacquire_similarity must be >= accept_similarity")
        if self.new_view_frames < 1 or self.max_views < 1:
            raise TrackingError("new_view_frames and max_views must be >= 1")
        if self.reacquire_frames < 1 or self.mismatch_frames < 1:
            raise TrackingError("reacquire_frames and mismatch_frames must be >= 1")


@dataclass(frozen=True)
class TargetStatus:
    """The outcome for one frame.

    track: the target's track if it is seen (and looks right) in this frame, else None.
    target_id: the id of the track last followed (-1 if none); kept while occluded.
    similarity: the latest view's appearance similarity to the model (0 if not seen).
    last_center_x_px: where the target was last seen (box centre), NaN if never.
    since_s: seconds since the target was last seen (0 when seen).
    """

    state: str
    target_id: int
    track: Track | None
    similarity: float
    last_center_x_px: float
    since_s: float


class TargetSelector:
    """update() once per frame after the tracker; select()/release() between frames."""

    def __init__(self, cfg: TargetConfig | None = None) -> None:
        self.cfg = cfg or TargetConfig()
        self.model: np.ndarray | None = None  # the target's looks, (parts, bins)
        self.other_views: list[np.ndarray] = []  # her other sides (from behind), bounded
        self.release()

    # --- operator requests -------------------------------------------------------
    def release(self) -> None:
        """Forget the target and its looks; auto-lock starts over."""
        self.state = IDLE
        self.target_id = -1  # the track last followed, as published; kept while unseen
        self._track_id = -1  # the track trusted to be the target; -1 after a refusal
        self.model = None
        self.other_views = []
        self._new_view_frames = 0
        self.last_seen_s = math.nan
        self.last_center_x_px = math.nan
        self._pending_select: int | None = None
        self._select_since_s = math.nan
        self._eligible_since: dict[int, float] = {}
        self._reacquire_hits: dict[int, int] = {}
        self._mismatches = 0
        # (stamp s, centre x px, width px, height px, cut at top or bottom) of her views.
        self._views: deque[tuple[float, float, float, float, bool]] = deque(maxlen=GEOMETRY_VIEWS)
        self._lookalike_seen_s = -math.inf
        self.image_height_px = 0

    def memory(self) -> TargetMemory | None:
        """Her looks, to carry across a restart (memory.py); None without a target."""
        if self.state == IDLE or self.model is None:
            return None
        return TargetMemory(self.model.copy(), tuple(v.copy() for v in self.other_views))

    def recall(self, memory: TargetMemory) -> None:
        """Start "lost" with ``memory``'s looks: she is re-acquired by appearance only, and
        nobody is auto-locked meanwhile (a restarted node must not take someone else)."""
        self.release()
        self.model = memory.model.copy()
        self.other_views = [v.copy() for v in memory.other_views][: self.cfg.max_views - 1]
        self.state = LOST

    def select(self, track_id: int) -> None:
        """Follow ``track_id`` from the next update() on (ignored if it is not in view)."""
        self._pending_select = int(track_id)
        self._select_since_s = math.nan

    # --- per frame ---------------------------------------------------------------
    def update(
        self,
        tracks: list[Track],
        eligible: dict[int, float],
        now_s: float,
        image_width_px: int,
        relabel: Callable[[Track, int], None] | None = None,
        image_height_px: int = 0,
    ) -> TargetStatus:
        """Advance the state machine by one frame.

        tracks: the tracker's tracks after this frame's update.
        eligible: track id -> |box centre - image centre| (px) for visible confirmed tracks
            standing where auto-lock may pick them (middle region, within range).
        now_s: this frame's time, seconds (any epoch, non-decreasing).
        relabel: called as relabel(track, old_id) when the target is re-acquired on a
            new track, so the person keeps the id they were followed by (Tracker.relabel).
        image_height_px: for telling a box cut at the top or bottom (0 = never cut).
        """
        self.image_height_px = image_height_px
        visible = {t.track_id: t for t in tracks if t.visible}
        # 1. Operator requests win over everything.
        if self._pending_select is not None:
            wanted = self._pending_select
            if math.isnan(self._select_since_s):
                self._select_since_s = now_s
            track = visible.get(wanted)
            if track is not None and track.features is not None:
                self._pending_select = None
                self._lock(track, now_s, fresh_model=True)
                return self._status(track, 1.0, now_s)
            tracked = any(t.track_id == wanted for t in tracks)
            if not tracked or now_s - self._select_since_s > SELECT_WAIT_S:
                self._pending_select = None  # gone, or never seen clearly: ignored
        # 2. No target: time the candidates for auto-lock.
        if self.state == IDLE:
            return self._auto_lock(visible, eligible, now_s)
        # 3. The target's own track, if seen and still looking like the target.
        careful = self._careful(visible, now_s)
        own = visible.get(self._track_id)
        if own is not None:
            sim = self._sim(own.features)
            if careful and sim >= self.cfg.accept_similarity:
                fits = self._fitting(visible, now_s)
                if fits != [own]:
                    # Her id on a box that does not continue her, or two boxes that both
                    # could: appearance cannot decide, so nobody is followed.
                    return self._wait(own, fits, now_s)
            if sim >= self.cfg.accept_similarity:
                self._mismatches = 0
                self._lock(own, now_s)
                # Another in view who looks like her: a new look on her track may be a swap.
                about = careful or self._lookalike_in_view(visible)
                self._learn(own, sim, image_width_px, about)
                return self._status(own, sim, now_s)
            # Someone else wears the target's id (a swap in a crossing), or the view is
            # mostly an occluder: either way do not follow it, and after a few such frames
            # stop trusting the id at all.
            self._mismatches += 1
            if self._mismatches >= self.cfg.mismatch_frames:
                self._track_id = -1
        # 4. Not seen: look for the target among the other tracks.
        found = self._reacquire_by_motion(visible, now_s) if careful else self._reacquire(visible)
        if found is not None:
            track, sim = found
            if relabel is not None and self.target_id >= 0 and track.track_id != self.target_id:
                relabel(track, self.target_id)
            self._lock(track, now_s)
            self._learn(track, sim, image_width_px, careful=True)
            return self._status(track, sim, now_s)
        # 5. Still unseen: occluded -> searching -> lost as time passes.
        since = self._since(now_s)
        if careful and self._lookalike_in_view(visible):
            self.state = AMBIGUOUS  # stop and wait: a search turn would only guess
        elif since <= self.cfg.occluded_timeout_s:
            self.state = OCCLUDED
        elif since <= self.cfg.occluded_timeout_s + self.cfg.search_time_s:
            self.state = SEARCHING
        else:
            self.state = LOST
        return self._status(None, 0.0, now_s)

    # --- steps -------------------------------------------------------------------
    def _auto_lock(
        self, visible: dict[int, Track], eligible: dict[int, float], now_s: float
    ) -> TargetStatus:
        # Bounded: only ids eligible in this frame are remembered.
        self._eligible_since = {
            tid: self._eligible_since.get(tid, now_s)
            for tid in eligible
            if tid in visible and visible[tid].features is not None
        }
        ready = [
            tid
            for tid, since in self._eligible_since.items()
            if now_s - since >= self.cfg.lock_time_s
        ]
        if not ready:
            return self._status(None, 0.0, now_s)
        best = min(ready, key=lambda tid: eligible[tid])  # the most central one
        self._lock(visible[best], now_s, fresh_model=True)
        return self._status(visible[best], 1.0, now_s)

    def _reacquire(self, visible: dict[int, Track]) -> tuple[Track, float] | None:
        scored = sorted(
            (
                (self._sim(t.features), t)
                for t in visible.values()
                if t.confirmed and t.features is not None
            ),
            key=lambda st: -st[0],
        )
        best_sim, best = scored[0] if scored else (0.0, None)
        runner_up = scored[1][0] if len(scored) > 1 else 0.0
        ok = (
            best is not None
            and best_sim >= self.cfg.reacquire_similarity
            and best_sim - runner_up >= self.cfg.reacquire_margin
        )
        # Bounded: only the current best candidate's streak is remembered.
        hits = self._reacquire_hits.get(best.track_id, 0) + 1 if ok else 0
        self._reacquire_hits = {best.track_id: hits} if ok else {}
        if ok and hits >= self.cfg.reacquire_frames:
            self._reacquire_hits = {}
            return best, best_sim
        return None

    # --- the look-alike rule ------------------------------------------------------------
    def _looks_alike(self, track: Track) -> bool:
        return (
            track.confirmed
            and track.features is not None
            and self._sim(track.features) >= self.cfg.lookalike_similarity
        )

    def _lookalike_in_view(self, visible: dict[int, Track]) -> bool:
        return any(self._looks_alike(t) for tid, t in visible.items() if tid != self._track_id)

    def _careful(self, visible: dict[int, Track], now_s: float) -> bool:
        """Whether the look-alike rule holds in this frame (a look-alike in view or lately)."""
        if self.model is None:
            return False
        # Two in view at once that both look like her (she herself may be one of them):
        # one alone is her coming back, or someone only she can be told from.
        if sum(self._looks_alike(t) for t in visible.values()) >= 2:
            self._lookalike_seen_s = now_s
        return now_s - self._lookalike_seen_s <= self.cfg.lookalike_memory_s

    def _cut(self, box_tlwh: tuple[float, float, float, float]) -> bool:
        _, y, _, h = box_tlwh
        margin = self.cfg.edge_margin_px
        return self.image_height_px > 0 and (y <= margin or y + h >= self.image_height_px - margin)

    def predicted(self, now_s: float) -> tuple[float, float, float, bool] | None:
        """Where her motion leads at ``now_s``: (centre x px, width px, height px, cut);
        None before any view. Width and height are medians of her last five views; the
        centre moves on at the slope of her centres over velocity_window_s."""
        if not self._views:
            return None
        recent = list(self._views)[-5:]
        width = float(np.median([v[2] for v in recent]))
        height = float(np.median([v[3] for v in recent]))
        t_last, x_last, *_ = self._views[-1]
        window = [v for v in self._views if v[0] >= t_last - self.cfg.velocity_window_s]
        speed = 0.0
        if len(window) >= 3 and window[-1][0] - window[0][0] > 0:
            ts = np.array([v[0] for v in window])
            xs = np.array([v[1] for v in window])
            speed = float(np.polyfit(ts - ts[0], xs, 1)[0])
        # A hidden person's motion is guesswork past a second: it is not carried further.
        ahead_s = min(max(0.0, now_s - t_last), 1.0)
        return x_last + speed * ahead_s, width, height, self._views[-1][4]

    def continues_her(self, track: Track, now_s: float) -> bool:
        """Whether ``track``'s box is where her motion leads and of her size."""
        pred = self.predicted(now_s)
        if pred is None or track.detection is None:
            return False
        x_pred, w_pred, h_pred, cut_pred = pred
        x, _, w, h = track.detection.box_tlwh
        unseen_s = max(0.0, now_s - self._views[-1][0])
        gate = min(
            self.cfg.position_gate + self.cfg.position_gate_per_s * unseen_s,
            self.cfg.max_position_gate,
        )
        if abs(x + w / 2.0 - x_pred) > gate * w_pred:
            return False
        # A box cut at the top or bottom has no height to compare: then the width.
        if cut_pred or self._cut(track.detection.box_tlwh):
            ratio = w / max(w_pred, 1.0)
        else:
            ratio = h / max(h_pred, 1.0)
        limit = 1.0 + self.cfg.size_tolerance
        return 1.0 / limit <= ratio <= limit

    def _fitting(self, visible: dict[int, Track], now_s: float) -> list[Track]:
        """The tracks that look like her and continue her motion and size."""
        return [
            t
            for t in visible.values()
            if t.features is not None
            and self._sim(t.features) >= self.cfg.accept_similarity
            and self.continues_her(t, now_s)
        ]

    def _wait(self, own: Track, fits: list[Track], now_s: float) -> TargetStatus:
        """Her id is on a box that may not be her: follow nobody, keep her id."""
        if own not in fits:
            self._mismatches += 1
            if self._mismatches >= self.cfg.mismatch_frames:
                self._track_id = -1  # the id went to someone else: stop trusting it
        self.state = AMBIGUOUS
        return self._status(None, 0.0, now_s)

    def _reacquire_by_motion(
        self, visible: dict[int, Track], now_s: float
    ) -> tuple[Track, float] | None:
        """Re-acquisition while a look-alike is about: the one track (looking like her,
        >= reacquire_similarity, without the margin two twins never have) that continues
        her motion and size, on reacquire_frames frames running."""
        fits = [
            t
            for t in self._fitting(visible, now_s)
            if t.confirmed and self._sim(t.features) >= self.cfg.reacquire_similarity
        ]
        best = fits[0] if len(fits) == 1 else None
        hits = self._reacquire_hits.get(best.track_id, 0) + 1 if best is not None else 0
        self._reacquire_hits = {best.track_id: hits} if best is not None else {}
        if best is not None and hits >= self.cfg.reacquire_frames:
            self._reacquire_hits = {}
            return best, self._sim(best.features)
        return None

    def _lock(self, track: Track, now_s: float, fresh_model: bool = False) -> None:
        if fresh_model or self.model is None:
            looks = track.descriptor if track.descriptor is not None else track.features
            self.model = None if looks is None else looks.copy()
            self.other_views = []
            self._new_view_frames = 0
            self._eligible_since = {}
        if fresh_model:
            self._views.clear()  # another person: her boxes are not ours
        self.state = LOCKED
        self.target_id = self._track_id = track.track_id
        self.last_seen_s = now_s
        x, _, w, h = track.detection.box_tlwh
        self._views.append(
            (now_s, x + w / 2.0, float(w), float(h), self._cut(track.detection.box_tlwh))
        )
        self._mismatches = 0
        self._reacquire_hits = {}
        x, _, w, _ = track.detection.box_tlwh
        self.last_center_x_px = x + w / 2.0

    def _sim(self, features: np.ndarray | None) -> float:
        """Similarity of ``features`` to her looks: the best of the views learned."""
        best = app.similarity(self.model, features)
        for view in self.other_views:
            best = max(best, app.similarity(view, features))
        return best

    def _learn(self, track: Track, sim: float, image_width_px: int, careful: bool = False) -> None:
        """Learn from a clean view of her: blend it into the view it matches best; a view
        that matches none well (her back, once she turns away), seen new_view_frames
        running on her own track while no look-alike is about, becomes a view of its own."""
        cfg = self.cfg
        det = track.detection
        x, _, w, _ = det.box_tlwh
        clean = (
            track.covered <= cfg.clean_max_covered
            and x >= cfg.edge_margin_px
            and x + w <= image_width_px - cfg.edge_margin_px
            and track.features is not None
        )
        if not clean:
            self._new_view_frames = 0
            return
        views = [self.model, *self.other_views]
        sims = [app.similarity(v, track.features) for v in views]
        best = int(np.argmax(sims))
        if sims[best] >= cfg.update_similarity:
            self._new_view_frames = 0
            blended = app.blend(views[best], track.features, cfg.update_rate)
            if best == 0:
                self.model = blended
            else:
                self.other_views[best - 1] = blended
            return
        self._new_view_frames = self._new_view_frames + 1 if not careful else 0
        if self._new_view_frames >= cfg.new_view_frames and len(views) < cfg.max_views:
            self.other_views.append(track.features.copy())
            self._new_view_frames = 0

    def _since(self, now_s: float) -> float:
        # A stamp going backwards (a bag restarted) must not make the target look fresh.
        return max(0.0, now_s - self.last_seen_s) if math.isfinite(self.last_seen_s) else math.inf

    def _status(self, track: Track | None, sim: float, now_s: float) -> TargetStatus:
        return TargetStatus(
            state=self.state,
            target_id=self.target_id,
            track=track,
            similarity=sim,
            last_center_x_px=self.last_center_x_px,
            since_s=0.0 if track is not None else self._since(now_s),
        )

"""Multi-person tracker: a persistent id for every person across frames.

ByteTrack's idea, written for this robot: high-score detections are matched first
(IoU fused with appearance), then low-score detections may only continue a track
that was being followed, because a person half hidden behind another scores low
and would otherwise lose their id at the worst moment. Tracks unseen for a while
are kept, predicted by the Kalman filter, then forgotten (bounded).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from person_following.boxes import covered_fraction, tlwh_to_xyah, xyah_to_tlwh
from person_following.detection import Detection
from person_following.tracking import appearance as app
from person_following.tracking.kalman import KalmanConfig, KalmanFilter
from person_following.tracking.matching import (
    INFEASIBLE,
    fuse_appearance,
    iou_cost,
    linear_assignment,
)

TENTATIVE, TRACKED, LOST = "tentative", "tracked", "lost"


class TrackingError(ValueError):
    """A tracking, target or distance-filter parameter is out of range."""


@dataclass(frozen=True)
class TrackerConfig:
    """Thresholds of the association, the scores that split detections, and the limits.

    Costs are 0 (same) .. 1 (unrelated); a pair costing more than its max is never matched.
    """

    high_score: float = 0.4  # >= this: a sure detection, may start a track
    low_score: float = 0.2  # [low, high): may only continue a track that is being followed
    new_track_score: float = 0.5  # a new track needs a little more than "high"
    first_max_cost: float = 0.7  # high detections vs tracked and lost tracks (fused cost)
    second_max_cost: float = 0.5  # low detections vs tracked tracks (1 - IoU): IoU >= 0.5
    tentative_max_cost: float = 0.7  # a track seen once vs the rest of the high detections
    appearance_weight: float = 0.5  # weight of the appearance cost in the first match
    appearance_gate: float = 0.3  # looks less alike than this never match, whatever the overlap
    confirm_hits: int = 2  # detections before a new track is trusted
    lost_max_frames: int = 30  # frames a track is kept unseen (3 s at 10 fps)
    max_tracks: int = 32  # bound on tracks kept (oldest lost ones go first)
    appearance_rate: float = 0.2  # EMA weight of a new unoccluded look in a track's descriptor
    unoccluded_max_covered: float = 0.1  # box overlapped less than this is "unoccluded"
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    appearance: app.AppearanceConfig = field(default_factory=app.AppearanceConfig)

    def __post_init__(self) -> None:
        for name in (
            "high_score",
            "low_score",
            "new_track_score",
            "appearance_weight",
            "appearance_gate",
        ):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise TrackingError(f"{name} must be in [0, 1], got {value}")
        if self.low_score > self.high_score:
            raise TrackingError(
                f"low_score ({self.low_score}) must be <= high_score ({self.high_score})"
            )
        if self.confirm_hits < 1 or self.lost_max_frames < 0 or self.max_tracks < 1:
            raise TrackingError("confirm_hits, max_tracks must be >= 1 and lost_max_frames >= 0")


@dataclass
class Track:
    """One person over time.

    mean, covariance: the Kalman state (see kalman.py), box in xyah.
    detection: the detection matched in the latest frame, None if unmatched.
    features: that detection's appearance descriptor (None if unmatched or undescribable).
    descriptor: the track's smoothed appearance, from unoccluded looks only.
    covered: fraction of the latest detection's box covered by another box (0..1).
    """

    track_id: int
    mean: np.ndarray
    covariance: np.ndarray
    state: str = TENTATIVE
    hits: int = 1
    age_frames: int = 1
    frames_since_update: int = 0
    detection: Detection | None = None
    features: np.ndarray | None = None
    descriptor: np.ndarray | None = None
    covered: float = 0.0

    @property
    def box_tlwh(self) -> np.ndarray:
        """The filter's box, tlwh px (float)."""
        return xyah_to_tlwh(self.mean[:4])

    @property
    def visible(self) -> bool:
        """Matched to a detection in the latest frame."""
        return self.frames_since_update == 0 and self.detection is not None

    @property
    def confirmed(self) -> bool:
        return self.state != TENTATIVE


class Tracker:
    """update() once per frame with that frame's detections; ids are never reused."""

    def __init__(self, cfg: TrackerConfig | None = None) -> None:
        self.cfg = cfg or TrackerConfig()
        self.kf = KalmanFilter(self.cfg.kalman)
        self.tracks: list[Track] = []
        self._next_id = 1

    def reset(self) -> None:
        self.tracks = []

    def _appearance_cost(self, tracks: list[Track], features: list) -> np.ndarray:
        """(tracks, detections) 1 - similarity; INFEASIBLE below the gate. A track or a
        detection without a descriptor is neutral (cost 0.5): no evidence either way."""
        sim = app.similarity_matrix([t.descriptor for t in tracks], features)
        known = (
            np.array([t.descriptor is not None for t in tracks], bool)[:, None]
            & np.array([f is not None for f in features], bool)[None, :]
        )
        cost = np.where(known, 1.0 - sim, 0.5)
        # Two people crossing overlap well; their colours tell them apart.
        return np.where(known & (sim < self.cfg.appearance_gate), INFEASIBLE, cost)

    def relabel(self, track: Track, track_id: int) -> None:
        """Give ``track`` the id ``track_id``; a track holding that id gets ``track``'s id.

        Used when the target is re-acquired on a new track: the person keeps their id.
        """
        other = self.get(track_id)
        if other is not None and other is not track:
            other.track_id = track.track_id
        track.track_id = track_id

    def _apply(
        self, track: Track, det: Detection, features: np.ndarray | None, covered: float
    ) -> None:
        track.mean, track.covariance = self.kf.update(
            track.mean, track.covariance, tlwh_to_xyah(det.box_tlwh)
        )
        track.detection = det
        track.features = features
        track.covered = covered
        track.hits += 1
        track.frames_since_update = 0
        if track.state == TENTATIVE and track.hits >= self.cfg.confirm_hits:
            track.state = TRACKED
        elif track.state == LOST:
            track.state = TRACKED
        # Only a clean look may shape the descriptor: an occluder's colours would drift it.
        if features is not None and covered < self.cfg.unoccluded_max_covered:
            track.descriptor = app.blend(track.descriptor, features, self.cfg.appearance_rate)

    def update(self, detections: list[Detection], frame_bgr: np.ndarray) -> list[Track]:
        """Advance every track by one frame and match ``detections`` (any score) to them.

        frame_bgr: HxWx3 uint8, the frame the detections came from (for appearance).
        Returns the tracks (tentative, tracked and lost); ``visible`` ones matched now.
        """
        cfg = self.cfg
        # 1. Keep detections worth tracking; describe them once.
        dets = [d for d in detections if d.score >= cfg.low_score]
        boxes = np.array([d.box_tlwh for d in dets], dtype=float).reshape(-1, 4)
        covered = covered_fraction(boxes)
        features = [app.describe(frame_bgr, d.box_tlwh, cfg.appearance) for d in dets]
        high = [i for i, d in enumerate(dets) if d.score >= cfg.high_score]
        low = [i for i, d in enumerate(dets) if d.score < cfg.high_score]

        # 2. Predict every track one frame ahead. A track not seen keeps moving but stops
        #    growing or shrinking: a hidden person's size rate is pure guesswork.
        for t in self.tracks:
            if t.state == LOST:
                t.mean = t.mean.copy()
                t.mean[6:] = 0.0
            t.mean, t.covariance = self.kf.predict(t.mean, t.covariance)
            t.age_frames += 1
            t.frames_since_update += 1
            t.detection = None
            t.features = None

        # 3. First association: high detections vs tracked and lost tracks, IoU + looks.
        pool = [t for t in self.tracks if t.state in (TRACKED, LOST)]
        cost = fuse_appearance(
            iou_cost(np.array([t.box_tlwh for t in pool]).reshape(-1, 4), boxes[high]),
            self._appearance_cost(pool, [features[i] for i in high]),
            cfg.appearance_weight,
        )
        matches, rest_tracks, rest_high = linear_assignment(cost, cfg.first_max_cost)
        for ti, di in matches:
            i = high[di]
            self._apply(pool[ti], dets[i], features[i], float(covered[i]))
        rest_high = [high[j] for j in rest_high]

        # 4. Second association: low detections may continue only a track followed until
        #    the last frame (not a lost one), by overlap alone: their looks are mixed.
        second = [pool[i] for i in rest_tracks if pool[i].state == TRACKED]
        cost = iou_cost(np.array([t.box_tlwh for t in second]).reshape(-1, 4), boxes[low])
        matches, rest_second, _ = linear_assignment(cost, cfg.second_max_cost)
        for ti, di in matches:
            i = low[di]
            self._apply(second[ti], dets[i], features[i], float(covered[i]))
        for ti in rest_second:
            second[ti].state = LOST

        # 5. Tracks seen once get one chance at the remaining high detections.
        tentative = [t for t in self.tracks if t.state == TENTATIVE and t.frames_since_update]
        cost = iou_cost(np.array([t.box_tlwh for t in tentative]).reshape(-1, 4), boxes[rest_high])
        matches, rest_tentative, rest_new = linear_assignment(cost, cfg.tentative_max_cost)
        for ti, di in matches:
            i = rest_high[di]
            self._apply(tentative[ti], dets[i], features[i], float(covered[i]))
        dropped = {id(tentative[ti]) for ti in rest_tentative}

        # 6. New tracks from sure detections nobody claimed.
        for di in rest_new:
            i = rest_high[di]
            if dets[i].score < cfg.new_track_score:
                continue
            mean, cov = self.kf.initiate(tlwh_to_xyah(dets[i].box_tlwh))
            track = Track(self._next_id, mean, cov, detection=dets[i], features=features[i])
            track.covered = float(covered[i])
            if features[i] is not None:
                track.descriptor = features[i].copy()
            if cfg.confirm_hits <= 1:
                track.state = TRACKED
            self._next_id += 1
            self.tracks.append(track)

        # 7. Forget tracks unseen too long, and keep the count bounded.
        self.tracks = [
            t
            for t in self.tracks
            if id(t) not in dropped and t.frames_since_update <= cfg.lost_max_frames
        ]
        if len(self.tracks) > cfg.max_tracks:
            self.tracks.sort(key=lambda t: t.frames_since_update)
            self.tracks = self.tracks[: cfg.max_tracks]
        return self.tracks

    def get(self, track_id: int) -> Track | None:
        return next((t for t in self.tracks if t.track_id == track_id), None)

"""The per-frame work of people_and_distance, without ROS.

frame (BGR) -> detect people -> track them (ids across frames) -> decide which
track is the target -> its filtered distance -> controller command. The node,
the CLIs, the evaluation and the benchmark all run this one class, so what is
measured and tested is what drives the robot.

Without a TrackingConfig (the `estimate` CLI: single images, no history) the
person followed is the paper's choice, the widest box.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from person_following.control.command import MIDDLE, STOP, Command
from person_following.control.follow import DistanceFilter, DistanceFilterConfig
from person_following.control.motion import PeopleMotion
from person_following.control.regions import RegionController
from person_following.control.safety import (
    Obstacle,
    SafetyConfig,
    box_at_side,
    obstacle_distance_m,
    safe_command,
    too_near,
)
from person_following.control.search import SearchConfig, search_command
from person_following.ranging.distance import Calibration, lateral_offset_m
from person_following.ranging.ground import CUT, FeetRow, FeetRows
from person_following.ranging.learned import CALIBRATION_WIDTH, Range, Ranger
from person_following.ranging.posewidth import SilhouetteWidth, TargetWidth
from person_following.tracking.memory import TargetMemory
from person_following.tracking.target import (
    IDLE,
    LOCKED,
    SEARCHING,
    TargetConfig,
    TargetSelector,
    TargetStatus,
)
from person_following.tracking.tracker import Track, Tracker, TrackerConfig

from .detection import Detection, Detector

RANGE_CUE_BOX = "box"
"""Person.range_cue of a distance from the detector's box width (everyone but the target,
and the target without a silhouette or keypoint width)."""


@dataclass(frozen=True)
class Person:
    """A detected person with the paper's measurements."""

    detection: Detection
    distance_m: float
    lateral_m: float  # left of the optical axis positive
    region: str
    track_id: int = -1
    # Which cue ranged it: ground (its feet row), learned_width (its own width, learned
    # from the feet row) or calibration_width (the calibrated person's, Eq. 5).
    range_cue: str = CALIBRATION_WIDTH

    def as_json(self, command: Command | None = None) -> dict:
        out = {
            "box": list(self.detection.box_tlwh),
            "score": round(self.detection.score, 3),
            "distance_m": round(self.distance_m, 3),
            "region": self.region,
            "range_cue": self.range_cue,
        }
        if self.track_id >= 0:
            out["track_id"] = self.track_id
        if command is not None:
            out["command"] = command.label
        return out


@dataclass
class FrameResult:
    """What one frame produced. ``target`` is the person followed in this frame, if seen.

    state: "following" while the target is seen and commanded toward; otherwise the
        target state (idle / occluded / searching / lost), or "no_person" when idle with
        nobody in view.
    target_id: the track id of the target (-1 if none; kept while it is unseen).
    target_state: idle | locked | occluded | searching | lost ("" without tracking).
    stage_ms: milliseconds per stage: detect, track, control.
    """

    people: list[Person]
    target: Person | None
    command: Command
    state: str
    stage_ms: dict[str, float] = field(default_factory=dict)
    target_id: int = -1
    target_state: str = ""


@dataclass(frozen=True)
class TrackingConfig:
    """Everything between the detector and the controller."""

    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    distance: DistanceFilterConfig = field(default_factory=DistanceFilterConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    lock_min_distance_m: float = 0.5  # auto-lock only on someone in this range ...
    lock_max_distance_m: float = 4.0  # ... standing in the middle region


class Pipeline:
    """Detect, track, choose, measure, command: one call per frame."""

    def __init__(
        self,
        detector: Detector,
        calibration: Calibration,
        controller,  # noqa: ANN001 - RegionController or ProportionalController
        tracking: TrackingConfig | None = None,
        regions: RegionController | None = None,
        safety: SafetyConfig | None = None,
        target_width: TargetWidth | SilhouetteWidth | None = None,
    ) -> None:
        """target_width: the target's width from her keypoints or her silhouette (posewidth;
        None = the box's)."""
        self.detector = detector
        self.target_width = target_width
        self.calibration = calibration
        self.ranger = Ranger(calibration)
        self.target_feet = FeetRows()  # the target's mask feet rows, carried between
        self.controller = controller
        # The paper's regions decide "middle" for auto-lock and annotation, whatever drives.
        self.regions = regions or (
            controller if isinstance(controller, RegionController) else RegionController()
        )
        self.tracking = tracking
        # Everyone in view is an obstacle, whichever controller drives (control.py).
        self.safety = safety or SafetyConfig()
        self.motion = PeopleMotion(self.safety)
        self._last_angular_rps = 0.0
        self._height_px = 0
        if tracking is not None:
            self.tracker = Tracker(tracking.tracker)
            self.selector = TargetSelector(tracking.target)
            self.distance = DistanceFilter(calibration, tracking.distance)
        self._last_stamp_s = math.nan
        self._filtered_id = -1
        self._last_linear_mps = 0.0

    # --- operator requests (call between frames, from the thread calling process) ---
    def select(self, track_id: int) -> None:
        """Follow track ``track_id`` from the next frame on, if it is in view then."""
        if self.tracking is not None:
            self.selector.select(track_id)

    def release(self) -> None:
        """Drop the target; the robot stops and auto-lock starts over."""
        if self.tracking is not None:
            self.selector.release()
            self.distance.reset()
            self._filtered_id = -1

    def memory(self) -> TargetMemory | None:
        """The target's looks, to carry across a restart (None without one)."""
        return self.selector.memory() if self.tracking is not None else None

    def recall(self, memory: TargetMemory) -> None:
        """Go on with the target a run before this one followed: "lost" until she is seen."""
        if self.tracking is not None:
            self.selector.recall(memory)

    # --- per frame -------------------------------------------------------------
    def measure(
        self,
        detection: Detection,
        image_width_px: int,
        image_height_px: int | None = None,
        others: Sequence[Detection] = (),
    ) -> Person:
        """Distance, lateral offset and region of one detection, no history: Eq. 5 with the
        calibration's width, fused with its feet row's range where the calibration has the
        camera's height and the feet are in view (not under one of ``others``' boxes)."""
        height = image_height_px or self.calibration.image_height_px
        r = self.ranger.range(
            None,
            detection.box_tlwh,
            (image_width_px, height),
            others_tlwh=[o.box_tlwh for o in others if o is not detection],
        )
        return self._person(detection, r.distance_m, image_width_px, range_cue=r.cue)

    def _person(
        self,
        detection: Detection,
        distance_m: float,
        image_width_px: int,
        track_id: int = -1,
        range_cue: str = CALIBRATION_WIDTH,
    ) -> Person:
        return Person(
            detection=detection,
            distance_m=distance_m,
            lateral_m=lateral_offset_m(
                detection.center_x, image_width_px, self.calibration.focal_length_px, distance_m
            ),
            region=self.regions.region(detection.center_x),
            track_id=track_id,
            range_cue=range_cue,
        )

    def choose(self, people: list[Person]) -> Person | None:
        """The paper's person to follow (no tracking): the nearest, i.e. the widest box."""
        return max(people, key=lambda p: p.detection.box_tlwh[2], default=None)

    def process(
        self,
        frame_bgr: np.ndarray,
        stamp_s: float | None = None,
        *,
        robot_speed_mps: float | None = None,
    ) -> FrameResult:
        """Run the whole per-frame chain; raises DetectorError on an unusable frame.

        stamp_s: the frame's time in seconds (camera stamp); None = now (monotonic clock).
        Timings, locks and acceleration limits run on these stamps, so a bag replayed
        offline behaves as it did live.
        robot_speed_mps: the robot's measured forward speed (m/s), for the target's speed;
        None (or not finite) = the last commanded one.
        """
        if stamp_s is None:
            stamp_s = time.monotonic()
        if robot_speed_mps is None or not math.isfinite(robot_speed_mps):
            robot_speed_mps = self._last_linear_mps
        t0 = time.perf_counter()
        detections = self.detector.detect(frame_bgr)
        t1 = time.perf_counter()
        if self.tracking is None:
            return self._process_untracked(
                detections, frame_bgr.shape, t0, t1, stamp_s, robot_speed_mps
            )
        tracks = self.tracker.update(detections, frame_bgr)
        self._height_px = frame_bgr.shape[0]
        status = self._choose_target(tracks, frame_bgr.shape[1], stamp_s)
        t2 = time.perf_counter()
        people, target = self._people(tracks, status, frame_bgr, stamp_s, robot_speed_mps)
        # Anyone detected is an obstacle, also a box no track took (a person too near to
        # be seen whole scores low, and a low score never starts a track).
        tracked = {p.detection.box_tlwh for p in people}
        untracked = [
            self.measure(d, frame_bgr.shape[1], frame_bgr.shape[0], detections)
            for d in detections
            if d.score >= self.tracking.tracker.low_score and d.box_tlwh not in tracked
        ]
        command = self._safe(
            self._command(target, status, stamp_s),
            people + untracked,
            target,
            stamp_s,
            robot_speed_mps,
            frame_bgr.shape,
            # Give way while the robot has a target, also while she is hidden or looked
            # for: the one who hides her may stand inside personal space (occlusion).
            following=status.state != IDLE,
        )
        t3 = time.perf_counter()
        if target is not None:
            state = "following"
        elif status.state == IDLE and not people:
            state = "no_person"
        else:
            state = status.state
        return FrameResult(
            people,
            target,
            command,
            state,
            {"detect": (t1 - t0) * 1e3, "track": (t2 - t1) * 1e3, "control": (t3 - t2) * 1e3},
            target_id=status.target_id,
            target_state=status.state,
        )

    def _process_untracked(
        self,
        detections: list[Detection],
        frame_bgr_shape: tuple,
        t0: float,
        t1: float,
        stamp_s: float,
        robot_speed_mps: float,
    ) -> FrameResult:
        people = [
            self.measure(d, frame_bgr_shape[1], frame_bgr_shape[0], detections) for d in detections
        ]
        target = self.choose(people)
        if target is None:
            command, state = STOP, "no_person"
        else:
            command = self.controller.command(target.detection.center_x, target.distance_m)
            state = "following"
        command = self._safe(
            command,
            people,
            target,
            stamp_s,
            robot_speed_mps,
            frame_bgr_shape,
            following=target is not None,
        )
        t2 = time.perf_counter()
        # The followed person first, as `estimate` prints them.
        people.sort(key=lambda p: p is not target)
        return FrameResult(
            people,
            target,
            command,
            state,
            {"detect": (t1 - t0) * 1e3, "track": 0.0, "control": (t2 - t1) * 1e3},
        )

    def _choose_target(self, tracks: list[Track], width_px: int, stamp_s: float) -> TargetStatus:
        eligible = {}
        low, high = self.tracking.lock_min_distance_m, self.tracking.lock_max_distance_m
        for t in tracks:
            if not (t.visible and t.confirmed):
                continue
            center = t.detection.center_x
            if self.regions.region(center) == MIDDLE and low <= self._raw_m(t.detection) <= high:
                eligible[t.track_id] = abs(center - width_px / 2.0)
        return self.selector.update(
            tracks, eligible, stamp_s, width_px, self.tracker.relabel, self._height_px
        )

    def _people(
        self,
        tracks: list[Track],
        status: TargetStatus,
        frame_bgr: np.ndarray,
        stamp_s: float,
        robot_speed_mps: float,
    ) -> tuple[list[Person], Person | None]:
        height_px, width_px = frame_bgr.shape[0], frame_bgr.shape[1]
        target = None
        people = []
        if status.target_id != self._filtered_id:
            self.distance.reset()  # another person: their distance history is not ours
            self.target_feet.reset()
            if self.target_width is not None:
                self.target_width.reset()
            self._filtered_id = status.target_id
        visible = [t for t in tracks if t.visible]
        boxes = [t.detection.box_tlwh for t in visible]
        for t in visible:
            box = t.detection.box_tlwh
            others = [b for b in boxes if b is not box]
            if status.track is t:
                pose_w, feet, fresh, measured, kind = None, None, True, math.nan, ""
                if self.target_width is not None:
                    pose_w = self.target_width.width_px(frame_bgr, box)
                    camera, rows_per_s = self.calibration.ground, math.nan
                    if camera is not None:  # her feet row moves at her range's rate
                        rows_per_s = camera.row_rate_px_s(
                            self.distance.distance_m, self.distance.rate.speed_mps
                        )
                    feet = self.target_feet.update(
                        stamp_s, self.target_width.feet_row_px, rows_per_s
                    )
                    fresh = not self.target_width.held
                    measured = self.target_width.measured_px
                    if isinstance(self.target_width, SilhouetteWidth) and math.isfinite(measured):
                        kind = SilhouetteWidth.cue  # learned apart from her box's widths

                # Her silhouette's width is in the box widths Eq. 5 was calibrated on
                # (silhouette_per_box), so it shares the width learned from her box before
                # she was locked.
                def range_fn(
                    width: float,
                    key: int = t.track_id,
                    box: tuple[float, float, float, float] = box,
                    others: list = others,
                    feet: FeetRow | None = feet,
                    fresh: bool = fresh,
                    measured: float = measured,
                    kind: str = kind,
                ) -> Range:
                    size = (width_px, height_px)
                    return self.ranger.range(
                        key, box, size, width, others, feet, fresh, measured, stamp_s, kind,
                        followed=True,
                    )  # fmt: skip

                d = self.distance.update(
                    box,
                    height_px,
                    stamp_s,
                    robot_speed_mps,
                    width_px,
                    pose_w,
                    range_fn,
                    legs_cut=feet is CUT,
                    others_tlwh=others,
                )
                target = self._person(t.detection, d, width_px, t.track_id, self.distance.cue)
                people.append(target)
            else:
                r = self.ranger.range(
                    t.track_id, box, (width_px, height_px), None, others, stamp_s=stamp_s
                )
                people.append(self._person(t.detection, r.distance_m, width_px, t.track_id, r.cue))
        people.sort(key=lambda p: p is not target)  # the followed person first
        return people, target

    def _safe(
        self,
        command: Command,
        people: list[Person],
        target: Person | None,
        stamp_s: float,
        robot_speed_mps: float,
        shape: tuple,
        following: bool = False,
    ) -> Command:
        """``command`` cut so that it drives at nobody in view (control.safe_command). The
        target is ranged by her own filter; the others by their feet row or their own learned
        width, and, until either is known, by Eq. 5 as narrower people. ``following``: the
        robot has a target (seen, hidden or looked for), so it backs away from someone else
        surely seen inside personal space, ranged without the check's near-side guesses
        (their own cue or Eq. 5 as is: backing blind is no safe side)."""
        size = (shape[1], shape[0])
        f = self.calibration.focal_length_px
        near = []
        others = []
        # Backing away moves the robot where the camera cannot see: only for a sure
        # detection (a low-score box, which may only continue a track, can be noise: a
        # black frame gave one 0.36 m ahead).
        sure = self.tracking.tracker.high_score if self.tracking is not None else 0.0
        at_side = set()
        for p in people:
            own = p is target or p.range_cue != CALIBRATION_WIDTH
            eq5_m = p.distance_m if own else p.distance_m * self.safety.others_width_ratio
            d = obstacle_distance_m(p.detection.box_tlwh, eq5_m, size, f, self.safety)
            # The lateral offset scales with the distance (offset px x d / f).
            lateral = p.lateral_m * d / p.distance_m if p.distance_m > 0 else p.lateral_m
            near.append((p.track_id, d, lateral))
            if following and p is not target and p.distance_m > 0 and p.detection.score >= sure:
                others.append(Obstacle(p.distance_m, p.lateral_m))
            if box_at_side(p.detection.box_tlwh, size[0], self.safety):
                at_side.add(p.track_id)
        obstacles = self.motion.update(
            stamp_s, near, robot_speed_mps, self._last_angular_rps, at_side
        )
        give_way = too_near(others, self.safety)  # others: only while following
        sent = safe_command(command, obstacles, self.safety, robot_speed_mps, give_way)
        if sent is not command:
            self.controller.applied(sent)
        self._last_linear_mps = sent.linear_mps
        self._last_angular_rps = sent.angular_rps
        return sent

    def _raw_m(self, detection: Detection) -> float:
        """Eq. 5 on the box width alone (no filtering), m."""
        return self.calibration.distance_m(max(detection.box_tlwh[2], 1))

    def _command(self, target: Person | None, status: TargetStatus, stamp_s: float) -> Command:
        dt = stamp_s - self._last_stamp_s if math.isfinite(self._last_stamp_s) else None
        self._last_stamp_s = stamp_s
        if target is not None and status.state == LOCKED:
            return self.controller.command(
                target.detection.center_x, target.distance_m, dt, self.distance.speed_mps
            )
        if status.state == SEARCHING:
            searching_for = status.since_s - self.tracking.target.occluded_timeout_s
            side = self.regions.region(status.last_center_x_px)
            want = search_command(side, searching_for, self.tracking.search)
            limited = self.controller.limit(want, dt)
            return Command(limited.linear_mps, limited.angular_rps, want.label)
        # Nobody to follow, or the target unseen or in doubt: stop now, unramped.
        self.controller.reset()
        return STOP

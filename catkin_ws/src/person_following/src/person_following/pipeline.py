"""The per-frame work of people_and_distance, without ROS.

frame (BGR) -> detect people -> distance and region of each -> pick the person
to follow -> controller command. The node, the CLIs and the benchmark all run
this one class, so what is measured and tested is what drives the robot.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .control import STOP, Command, RegionController
from .detector import Detection, PersonDetector
from .distance import Calibration, lateral_offset_m


@dataclass(frozen=True)
class Person:
    """A detected person with the paper's measurements."""

    detection: Detection
    distance_m: float
    lateral_m: float  # left of the optical axis positive
    region: str
    track_id: int = -1

    def as_json(self, command: Command | None = None) -> dict:
        out = {
            "box": list(self.detection.box_tlwh),
            "score": round(self.detection.score, 3),
            "distance_m": round(self.distance_m, 3),
            "region": self.region,
        }
        if command is not None:
            out["command"] = command.label
        return out


@dataclass
class FrameResult:
    """What one frame produced. ``target`` is the person followed, if any."""

    people: list[Person]
    target: Person | None
    command: Command
    state: str  # following | no_person | ...
    stage_ms: dict[str, float] = field(default_factory=dict)


class Pipeline:
    """Detect, measure, choose, command: one call per frame."""

    def __init__(
        self, detector: PersonDetector, calibration: Calibration, controller: RegionController
    ) -> None:
        self.detector = detector
        self.calibration = calibration
        self.controller = controller

    def measure(self, detection: Detection, image_width_px: int) -> Person:
        """Distance (Eq. 5), lateral offset and region of one detection."""
        _, _, w, _ = detection.box_tlwh
        dist = self.calibration.distance_m(max(w, 1))
        return Person(
            detection=detection,
            distance_m=dist,
            lateral_m=lateral_offset_m(
                detection.center_x, image_width_px, self.calibration.focal_length_px, dist
            ),
            region=self.controller.region(detection.center_x),
        )

    def choose(self, people: list[Person]) -> Person | None:
        """The person to follow: the nearest, i.e. the widest box."""
        return max(people, key=lambda p: p.detection.box_tlwh[2], default=None)

    def process(self, frame_bgr: np.ndarray) -> FrameResult:
        """Run the whole per-frame chain; raises DetectorError on an unusable frame."""
        t0 = time.perf_counter()
        detections = self.detector.detect(frame_bgr)
        t1 = time.perf_counter()
        people = [self.measure(d, frame_bgr.shape[1]) for d in detections]
        target = self.choose(people)
        if target is None:
            command, state = STOP, "no_person"
        else:
            command = self.controller.command(target.detection.center_x, target.distance_m)
            state = "following"
        t2 = time.perf_counter()
        # The followed person first, as `estimate` prints them.
        people.sort(key=lambda p: p is not target)
        return FrameResult(
            people, target, command, state, {"detect": (t1 - t0) * 1e3, "control": (t2 - t1) * 1e3}
        )

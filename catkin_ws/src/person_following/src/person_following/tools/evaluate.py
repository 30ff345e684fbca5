"""How well the robot follows the right person through a bag, against its ground truth.

    python -m person_following.tools.evaluate bags/crossing_front.bag bags/occlusion.bag ...
    python -m person_following.tools.evaluate --select bags/distractor_middle.bag

Runs the node's own Pipeline (params and calibration from config/, as the node
starts with no arguments) on every frame of each bag, with the frame stamps as the
clock, and matches the followed box to the ground-truth boxes by IoU. ROS-free
(rosbags). ``--select`` plays the operator: on the first frame the target has a
confirmed track, that track is selected, as ``~select`` would; otherwise the
target is whoever auto-lock picks.

Per bag: frames; the frame of the first lock; frames the target is visible (>= half);
frames following the target / someone else / a box matching nobody; target-visible
frames not followed after the first lock; identity switches (the track id carried by
the target's box changes; and the followed id changes); frames whose turn points away
from the target; frames commanding motion while not following the target (search
turns excluded).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from person_following import params
from person_following.boxes import iou_matrix
from person_following.detection import Detector, DetectorError, make_detector
from person_following.io.bagio import read_frames
from person_following.io.frames import FrameError
from person_following.pipeline import FrameResult, Pipeline

FOLLOW_MATCH_IOU = 0.3  # the followed box is this person if it overlaps their box this much
TRACK_MATCH_IOU = 0.5  # a track carries the target's identity if its box overlaps this much
MIN_VISIBLE = 0.5  # the target counts as in view when at least this much of it shows
STEER_MIN_OFFSET_PX = 40.0  # nearer the image centre than this, any turn direction is fine


class EvaluationError(RuntimeError):
    """A bag or calibration cannot be evaluated."""


@dataclass
class BagScore:
    """Counts over one bag (frames unless said otherwise)."""

    bag: str
    frames: int = 0
    first_lock: int = -1  # frame index, -1 = never
    target_visible: int = 0
    on_target: int = 0
    wrong_person: int = 0
    unknown_box: int = 0
    missed: int = 0
    target_id_switches: int = 0
    follow_id_changes: int = 0
    steer_wrong: int = 0
    moving_without_target: int = 0

    COLUMNS = (
        ("bag", "bag"),
        ("frames", "frames"),
        ("first_lock", "lock@"),
        ("target_visible", "tgt vis"),
        ("on_target", "on tgt"),
        ("wrong_person", "WRONG"),
        ("unknown_box", "no-gt box"),
        ("missed", "missed"),
        ("target_id_switches", "trk id sw"),
        ("follow_id_changes", "follow id sw"),
        ("steer_wrong", "steer wrong"),
        ("moving_without_target", "moving w/o tgt"),
    )


def best_match(box_tlwh: tuple, truth: list[dict], min_iou: float) -> dict | None:
    """The ground-truth person (a /ground_truth "people" entry) whose box_tlwh best
    overlaps ``box_tlwh`` (px), if the IoU is at least ``min_iou``."""
    boxes = [p for p in truth if p.get("box_tlwh")]
    if not boxes:
        return None
    ious = iou_matrix(np.array([box_tlwh]), np.array([p["box_tlwh"] for p in boxes]))[0]
    best = int(np.argmax(ious))
    return boxes[best] if ious[best] >= min_iou else None


def score_frame(score: BagScore, index: int, result: FrameResult, truth: dict, state: dict) -> None:
    """Add one frame's result to ``score``; ``state`` carries ids between frames."""
    people = truth.get("people", [])
    gt_target = next((p for p in people if p.get("target")), None)
    visible = bool(
        gt_target and gt_target.get("box_tlwh") and gt_target.get("visible", 0) >= MIN_VISIBLE
    )
    score.frames += 1
    score.target_visible += visible
    if result.target_state == "locked" and score.first_lock < 0:
        score.first_lock = index
    # Which track carries the target's box (its identity, for switches).
    if visible:
        carrier = None
        for person in result.people:
            if person.track_id < 0:
                continue
            match = best_match(person.detection.box_tlwh, [gt_target], TRACK_MATCH_IOU)
            if match is not None:
                carrier = person.track_id
                break
        if carrier is not None:
            if state.get("carrier") not in (None, carrier):
                score.target_id_switches += 1
            state["carrier"] = carrier
    followed = result.target
    on_target = False
    if followed is not None:
        match = best_match(followed.detection.box_tlwh, people, FOLLOW_MATCH_IOU)
        if match is None:
            score.unknown_box += 1
        elif match.get("target"):
            score.on_target += 1
            on_target = True
        else:
            score.wrong_person += 1
        if state.get("followed") not in (None, followed.track_id):
            score.follow_id_changes += 1
        state["followed"] = followed.track_id
    elif visible and score.first_lock >= 0:
        score.missed += 1
    cmd = result.command
    if on_target and cmd.angular_rps != 0.0:
        x, _, w, _ = gt_target["box_tlwh"]
        offset_px = state["image_width_px"] / 2.0 - (x + w / 2.0)  # left positive
        if abs(offset_px) > STEER_MIN_OFFSET_PX and math.copysign(1, cmd.angular_rps) != (
            math.copysign(1, offset_px)
        ):
            score.steer_wrong += 1
    if not on_target and not cmd.is_stop and not cmd.label.startswith("search"):
        score.moving_without_target += 1


def evaluate_bag(
    bag: Path, detector: Detector, overrides: dict | None = None, select: bool = False
) -> BagScore:
    """Score the node's Pipeline on every frame of ``bag`` (see the module docstring)."""
    p = params.resolve(overrides or {})
    params.validate(p)
    calibration = params.calibration(p)
    pipe: Pipeline = params.pipeline(p, detector, calibration)
    score = BagScore(bag.stem)
    state: dict = {"image_width_px": calibration.image_width_px}
    selected = False
    try:
        for index, frame in enumerate(read_frames(bag)):
            result = pipe.process(frame.frame_bgr, frame.stamp_ns * 1e-9)
            truth = frame.truth or {"people": []}
            score_frame(score, index, result, truth, state)
            if select and not selected:
                gt = next((q for q in truth["people"] if q.get("target")), None)
                for person in result.people:
                    track = pipe.tracker.get(person.track_id)
                    if (
                        gt
                        and gt.get("box_tlwh")
                        and track is not None
                        and track.confirmed
                        and best_match(person.detection.box_tlwh, [gt], TRACK_MATCH_IOU)
                    ):
                        pipe.select(person.track_id)
                        selected = True
                        break
    except (FrameError, DetectorError) as exc:
        raise EvaluationError(f"{bag}: {exc}") from None
    return score


def format_table(scores: list[BagScore]) -> str:
    """A plain-text table, one row per bag."""
    heads = [h for _, h in BagScore.COLUMNS]
    rows = [[str(getattr(s, f)) for f, _ in BagScore.COLUMNS] for s in scores]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(heads)]
    line = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths, strict=True))  # noqa: E731
    return "\n".join([line(heads), line(["-" * w for w in widths]), *map(line, rows)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="evaluate", description=__doc__.splitlines()[0])
    ap.add_argument("bags", nargs="+", type=Path)
    ap.add_argument("--select", action="store_true", help="select the target as an operator would")
    ap.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE", help="override a ~param"
    )
    args = ap.parse_args(argv)
    try:
        overrides = dict(kv.split("=", 1) for kv in args.param)
        detector = make_detector(params.detector_config(params.resolve(overrides)))
        scores = []
        for bag in args.bags:
            scores.append(evaluate_bag(bag, detector, overrides, args.select))
            print(f"{bag}: done", file=sys.stderr, flush=True)
    except (EvaluationError, params.ParamError, DetectorError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    mode = "operator select" if args.select else "auto-lock"
    print(f"target following ({mode}; frames unless noted)")
    print(format_table(scores))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

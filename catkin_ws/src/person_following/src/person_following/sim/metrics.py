"""How well the robot kept its target, from the true poses: ROS-free, live or offline.

Inputs are two plain streams: what the world was (TruthFrame, one per rendered camera
frame: the robot's and every person's true pose, each person's true box in the image and
the visible fraction of their silhouette) and what the node did (NodeFrame, one per frame
it processed: its target state and the box of the person it followed). The simulator
collects both live; ``load_bag`` rebuilds them from a ``rosbag record`` of the standard
topics, so anyone can recompute the numbers (``python -m person_following.sim.metrics
run.bag``).

Definitions (times are frame stamps, seconds; sums are time-weighted over frames):
- in_view_fraction: share of the run in which the target's body centre projects inside
  the image, in front of the camera (occlusion not counted: that is the lock's business).
- distance_rmse_m: RMS of (robot-to-target range - follow_distance_m) while the target
  walks (her true speed > WALKING_MPS). Range is centre to centre on the floor.
- min_distance_target_m / min_distance_any_m: the closest the robot came to the target /
  to anyone (also someone walking into it from outside the camera's view).
- min_distance_driving_at_m: the closest it came to anyone in its path (ahead, centre
  within PATH_HALF_WIDTH_M of its axis) while it drove forward: what the safety stop
  (never drive at anyone nearer than personal space) is about.
- reacquire_s: for every occlusion (the target < HIDDEN_VISIBLE visible for at least
  MIN_HIDDEN_S, then >= SHOWN_VISIBLE again), the time from her showing again to the first
  processed frame in which the node follows her; None if it never did.
- safety_slow_frames / safety_stop_frames / safety_back_frames: processed frames in which
  the node slowed / stopped because someone was in its path, or backed away from someone
  inside personal space (its ~target_state "safety").
- wrong_person_frames: processed frames in which the node follows a box that best matches
  (IoU) someone other than the target; unmatched_frames: it follows a box that matches
  nobody (IoU < MATCH_IOU with every true box).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from person_following.sim.scene import Camera

from ..boxes import iou_tlwh
from .world import Pose2D, in_view, relative

WALKING_MPS = 0.05
HIDDEN_VISIBLE = 0.2
SHOWN_VISIBLE = 0.5
MIN_HIDDEN_S = 0.3
MATCH_IOU = 0.3
# The robot's path as the follower's safety check sees it by default (robot_width_m 0.3 +
# 2 x path_margin_m 0.25): someone whose centre is this near the robot's axis is in it.
PATH_HALF_WIDTH_M = 0.4
DRIVING_MPS = 0.05  # the robot drives forward when its centre moves faster than this
FOLLOWING = "locked"  # the node's target_state while it follows a seen target


class MetricsError(ValueError):
    """The recorded data cannot give the metrics (empty, no target, unreadable bag)."""


@dataclass(frozen=True)
class PersonSample:
    """One person in one frame: world position and their true image box (tlwh px, or None
    when wholly outside the image or not drawn) and visible fraction 0..1."""

    id: int
    name: str
    target: bool
    x_m: float
    y_m: float
    box_tlwh: tuple[float, float, float, float] | None = None
    visible: float = 0.0


@dataclass(frozen=True)
class TruthFrame:
    """The world at one rendered frame's stamp ``t_s``."""

    t_s: float
    robot: Pose2D
    people: tuple[PersonSample, ...]

    @property
    def target(self) -> PersonSample | None:
        return next((p for p in self.people if p.target), None)


@dataclass(frozen=True)
class NodeFrame:
    """What the node made of the frame stamped ``t_s``: its target state, the track id,
    and the box (tlwh px) of the person it followed (None when not following)."""

    t_s: float
    state: str
    target_id: int = -1
    box_tlwh: tuple[float, float, float, float] | None = None
    safety: str = ""  # "" | slow | stop: the node cut its command for someone in the path


@dataclass
class Metrics:
    scenario: str = ""
    controller: str = ""
    duration_s: float = 0.0
    frames: int = 0
    node_frames: int = 0
    in_view_fraction: float = 0.0
    distance_rmse_m: float | None = None
    distance_mean_m: float | None = None
    min_distance_target_m: float = math.inf
    min_distance_any_m: float = math.inf
    min_distance_driving_at_m: float = math.inf
    min_distance_driving_at_others_m: float = math.inf  # the same, people other than her
    driving_at_others_t_s: float | None = None  # when (s into the run) that was
    final_distance_m: float = math.nan
    occlusions: int = 0
    reacquire_s: list[float | None] = field(default_factory=list)
    wrong_person_frames: int = 0
    unmatched_frames: int = 0
    following_fraction: float = 0.0
    follow_distance_m: float = 0.0
    safety_slow_frames: int = 0
    safety_stop_frames: int = 0
    safety_back_frames: int = 0

    @property
    def reacquire_max_s(self) -> float | None:
        done = [r for r in self.reacquire_s if r is not None]
        return max(done) if done else None

    def to_dict(self) -> dict:
        out = asdict(self)
        out["reacquire_max_s"] = self.reacquire_max_s
        out["never_reacquired"] = sum(r is None for r in self.reacquire_s)
        for k, v in out.items():
            if isinstance(v, float):
                out[k] = round(v, 4) if math.isfinite(v) else None
        out["reacquire_s"] = [None if r is None else round(r, 3) for r in self.reacquire_s]
        return out


def _weights(times: Sequence[float]) -> list[float]:
    """Each frame's share of time: up to the next frame (the last gets the median step)."""
    steps = [b - a for a, b in zip(times, times[1:], strict=False)]
    tail = sorted(steps)[len(steps) // 2] if steps else 1.0
    return [max(s, 0.0) for s in steps] + [tail]


def match(node: NodeFrame, truth: TruthFrame) -> PersonSample | None:
    """The person whose true box best overlaps the node's followed box (IoU >= MATCH_IOU)."""
    if node.box_tlwh is None:
        return None
    scored = [(iou_tlwh(node.box_tlwh, p.box_tlwh), p) for p in truth.people if p.box_tlwh]
    best = max(scored, key=lambda s: s[0], default=(0.0, None))
    return best[1] if best[0] >= MATCH_IOU else None


def _nearest(truth: Sequence[TruthFrame], t_s: float, tolerance_s: float) -> TruthFrame | None:
    import bisect

    times = [f.t_s for f in truth]
    i = bisect.bisect_left(times, t_s)
    near = [j for j in (i - 1, i) if 0 <= j < len(truth)]
    if not near:
        return None
    j = min(near, key=lambda k: abs(times[k] - t_s))
    return truth[j] if abs(times[j] - t_s) <= tolerance_s else None


def compute(
    truth: Sequence[TruthFrame],
    node: Sequence[NodeFrame],
    follow_distance_m: float,
    camera: Camera,
    scenario: str = "",
    controller: str = "",
) -> Metrics:
    """The metrics of one run (see the module docstring). Frames in stamp order."""
    truth = sorted(truth, key=lambda f: f.t_s)
    if not truth or truth[0].target is None:
        raise MetricsError("no truth frames with a target")
    # Only the node's answers to frames of the run (not to the opening scene before it).
    node = sorted((n for n in node if truth[0].t_s - 1e-6 <= n.t_s), key=lambda f: f.t_s)
    m = Metrics(scenario=scenario, controller=controller, follow_distance_m=follow_distance_m)
    times = [f.t_s for f in truth]
    weights = _weights(times)
    m.frames, m.node_frames = len(truth), len(node)
    m.duration_s = times[-1] - times[0] + weights[-1]

    # 1. Geometry: view, range, closeness.
    seen_s = 0.0
    err2_s, err_sum_s, walk_s = 0.0, 0.0, 0.0
    for k, (f, w) in enumerate(zip(truth, weights, strict=True)):
        tgt = f.target
        rel = relative(f.robot, tgt.x_m, tgt.y_m)
        seen_s += w if in_view(rel, camera) else 0.0
        rng = rel.range_m
        m.min_distance_target_m = min(m.min_distance_target_m, rng)
        driving = False
        if k + 1 < len(truth):
            nxt_robot, dt_s = truth[k + 1].robot, times[k + 1] - times[k]
            if dt_s > 0:
                ahead_m = (nxt_robot.x_m - f.robot.x_m) * math.cos(f.robot.yaw_rad) + (
                    nxt_robot.y_m - f.robot.y_m
                ) * math.sin(f.robot.yaw_rad)
                driving = ahead_m / dt_s > DRIVING_MPS
        for p in f.people:
            m.min_distance_any_m = min(
                m.min_distance_any_m, math.hypot(p.x_m - f.robot.x_m, p.y_m - f.robot.y_m)
            )
            pr = relative(f.robot, p.x_m, p.y_m)
            if driving and pr.forward_m > 0 and abs(pr.lateral_m) <= PATH_HALF_WIDTH_M:
                m.min_distance_driving_at_m = min(m.min_distance_driving_at_m, pr.range_m)
                if not p.target and pr.range_m < m.min_distance_driving_at_others_m:
                    m.min_distance_driving_at_others_m = pr.range_m
                    m.driving_at_others_t_s = f.t_s - times[0]
        if k + 1 < len(truth):
            nxt = truth[k + 1].target
            dt = times[k + 1] - times[k]
            speed = math.hypot(nxt.x_m - tgt.x_m, nxt.y_m - tgt.y_m) / dt if dt > 0 else 0.0
            if speed > WALKING_MPS:
                err = rng - follow_distance_m
                err2_s += err * err * w
                err_sum_s += rng * w
                walk_s += w
    m.in_view_fraction = seen_s / sum(weights)
    if walk_s > 0:
        m.distance_rmse_m = math.sqrt(err2_s / walk_s)
        m.distance_mean_m = err_sum_s / walk_s
    last = truth[-1]
    m.final_distance_m = relative(last.robot, last.target.x_m, last.target.y_m).range_m

    # 2. Who the node followed, frame by frame.
    step = weights[-1]
    correct_at: list[float] = []
    for n in node:
        m.safety_slow_frames += n.safety == "slow"
        m.safety_stop_frames += n.safety == "stop"
        m.safety_back_frames += n.safety == "back"
        if n.state != FOLLOWING or n.box_tlwh is None:
            continue
        f = _nearest(truth, n.t_s, 0.5 * step)
        if f is None:
            continue
        who = match(n, f)
        if who is None:
            m.unmatched_frames += 1
        elif who.target:
            correct_at.append(n.t_s)
        else:
            m.wrong_person_frames += 1
    m.following_fraction = len(correct_at) / len(node) if node else 0.0

    # 3. Occlusions and re-acquisition.
    hidden_since: float | None = None
    hidden_long = False
    for f in truth:
        tgt = f.target
        vis = tgt.visible if tgt.box_tlwh is not None else 0.0
        if vis < HIDDEN_VISIBLE:
            hidden_since = f.t_s if hidden_since is None else hidden_since
            hidden_long = hidden_long or f.t_s - hidden_since >= MIN_HIDDEN_S
        elif vis >= SHOWN_VISIBLE and hidden_since is not None:
            if hidden_long:
                m.occlusions += 1
                back = next((t for t in correct_at if t >= f.t_s - 1e-6), None)
                m.reacquire_s.append(None if back is None else back - f.t_s)
            hidden_since, hidden_long = None, False
    if hidden_long:  # hidden at the end of the run and never shown again
        m.occlusions += 1
        m.reacquire_s.append(None)
    return m


# --- offline: from a recorded bag ----------------------------------------------------------


def stamp_ns(stamp: object) -> int:
    """A header stamp in ns, from rospy's (secs, nsecs) or the rosbags reader's (sec, nanosec)."""
    if hasattr(stamp, "secs"):
        return int(stamp.secs) * 10**9 + int(stamp.nsecs)
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


def state_dict(msg: object) -> dict:
    """A person_following/TargetState (live or from a bag) as node_frame reads it."""
    return {
        "stamp_ns": stamp_ns(msg.header.stamp),
        "id": int(msg.target_id),
        "state": str(msg.state),
        "safety": str(msg.safety),
    }


def people_dict(msg: object) -> dict:
    """A person_following/People (live or from a bag) as node_frame reads it."""
    return {
        "stamp_ns": stamp_ns(msg.header.stamp),
        "people": [
            {"track_id": int(p.track_id), "box": [float(v) for v in p.box_tlwh]} for p in msg.people
        ],
    }


def node_frame(state: dict, people: dict | None) -> NodeFrame:
    """A NodeFrame from the node's ~target_state and ~people (same stamp), as dicts
    (state_dict, people_dict)."""
    box = None
    if people is not None and state.get("state") == FOLLOWING:
        for p in people.get("people", []):
            if p.get("track_id") == state.get("id"):
                box = tuple(float(v) for v in p["box"])
                break
    return NodeFrame(
        state["stamp_ns"] * 1e-9,
        str(state.get("state", "")),
        int(state.get("id", -1)),
        box,
        str(state.get("safety", "")),
    )


def truth_frame(stamp_ns: int, robot: Pose2D, xy: Sequence[tuple[float, float]], info: Any):
    """A TruthFrame from the robot pose, the people's (x, y) and a /sim/people_info
    message (person_following/SimPeople, as rospy or rosbags gives it)."""
    people = []
    for (x, y), p in zip(xy, info.people, strict=True):
        people.append(
            PersonSample(
                int(p.id),
                str(p.name),
                bool(p.target),
                x,
                y,
                tuple(float(v) for v in p.box_tlwh) if p.has_box else None,
                float(p.visible),
            )
        )
    return TruthFrame(stamp_ns * 1e-9, robot, tuple(people))


def run_dict(msg: Any) -> dict:
    """A /sim/info message (person_following/SimRun) as the run description ``compute``
    and the report take."""
    return {
        "scenario": msg.scenario,
        "description": msg.description,
        "controller": msg.controller,
        "follow_distance_m": float(msg.follow_distance_m),
        "camera": {
            "focal_length_px": float(msg.focal_length_px),
            "width_px": int(msg.width_px),
            "height_px": int(msg.height_px),
            "height_m": float(msg.camera_height_m),
        },
        "camera_rate_hz": float(msg.camera_rate_hz),
        "duration_s": float(msg.duration_s),
        "track_width_m": float(msg.track_width_m),
        "target_id": int(msg.target_id),
    }


def yaw_of(qz: float, qw: float) -> float:
    """Heading (rad) of a planar quaternion (x = y = 0)."""
    return 2.0 * math.atan2(qz, qw)


def load_bag(
    path: Path, node_name: str = "/people_and_distance", sim_ns: str = "/sim"
) -> tuple[list[TruthFrame], list[NodeFrame], dict]:
    """(truth, node frames, run info) from a bag of the simulator's and the node's topics:
    {sim_ns}/robot_pose, {sim_ns}/people, {sim_ns}/people_info, {sim_ns}/info,
    {node}/target_state and {node}/people. Truth messages are joined by header stamp."""
    from rosbags.highlevel import AnyReader

    robots: dict[int, Pose2D] = {}
    poses: dict[int, list[tuple[float, float]]] = {}
    infos: dict[int, Any] = {}
    states: dict[int, dict] = {}
    node_people: dict[int, dict] = {}
    run: dict = {}
    topics = {
        f"{sim_ns}/robot_pose",
        f"{sim_ns}/people",
        f"{sim_ns}/people_info",
        f"{sim_ns}/info",
        f"{node_name}/target_state",
        f"{node_name}/people",
    }
    try:
        with AnyReader([Path(path)]) as reader:
            conns = [c for c in reader.connections if c.topic in topics]
            for conn, _, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                topic = conn.topic
                if topic.endswith("/robot_pose"):
                    ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                    o = msg.pose.orientation
                    robots[ns] = Pose2D(msg.pose.position.x, msg.pose.position.y, yaw_of(o.z, o.w))
                elif topic == f"{sim_ns}/people":
                    ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                    poses[ns] = [(p.position.x, p.position.y) for p in msg.poses]
                elif topic == f"{node_name}/target_state":
                    data = state_dict(msg)
                    states[data["stamp_ns"]] = data
                elif topic == f"{node_name}/people":
                    data = people_dict(msg)
                    node_people[data["stamp_ns"]] = data
                elif topic.endswith("/people_info"):
                    infos[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = msg
                else:
                    run = run_dict(msg)
    except (OSError, KeyError, ValueError) as exc:
        raise MetricsError(f"cannot read {path}: {exc}") from None
    truth = [
        truth_frame(ns, robots[ns], poses[ns], infos[ns])
        for ns in sorted(infos)
        if ns in robots and ns in poses
    ]
    nodes = [node_frame(states[ns], node_people.get(ns)) for ns in sorted(states)]
    return truth, nodes, run


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m person_following.sim.metrics run.bag``: one JSON line of metrics."""
    import argparse

    ap = argparse.ArgumentParser(description="follow_sim metrics from a recorded bag")
    ap.add_argument("bag", type=Path)
    ap.add_argument("--node", default="/people_and_distance", help="the follower node's name")
    args = ap.parse_args(argv)
    try:
        truth, nodes, run = load_bag(args.bag, args.node)
        if not run:
            raise MetricsError(f"{args.bag} has no /sim/info (record it: it is latched)")
        m = compute(
            truth,
            nodes,
            float(run["follow_distance_m"]),
            Camera(**run["camera"]),
            run.get("scenario", ""),
            run.get("controller", ""),
        )
    except (MetricsError, KeyError, TypeError) as exc:
        print(f"metrics: {exc}")
        return 1
    print(json.dumps(m.to_dict()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""follow_sim's metrics on synthetic trajectories, live and from a recorded bag; the plot."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from person_following.boxes import iou_tlwh as iou
from person_following.sim.metrics import (
    MetricsError,
    NodeFrame,
    PersonSample,
    TruthFrame,
    compute,
    load_bag,
    main,
    node_frame,
)
from person_following.sim.plot import plot_run
from person_following.sim.scene import Camera
from person_following.sim.world import Pose2D

CAMERA = Camera(focal_length_px=450.0, width_px=640, height_px=480, height_m=1.4)
RATE_HZ = 15.0
SET_M = 1.5
TARGET_BOX = (260.0, 150.0, 120.0, 330.0)
OTHER_BOX = (20.0, 150.0, 120.0, 330.0)


def run(
    seconds: float,
    target_xy,
    robot_pose,
    visible=lambda t: 1.0,
    other_xy=None,
):
    """Truth frames at RATE_HZ from functions of time."""
    frames = []
    for k in range(round(seconds * RATE_HZ)):
        t = 100.0 + k / RATE_HZ
        people = [PersonSample(1, "woman_blue", True, *target_xy(t), TARGET_BOX, visible(t))]
        if other_xy is not None:
            people.append(PersonSample(2, "woman_red", False, *other_xy(t), OTHER_BOX, 1.0))
        frames.append(TruthFrame(t, robot_pose(t), tuple(people)))
    return frames


def walking_away(t: float) -> tuple[float, float]:
    return 1.5 + 0.4 * (t - 100.0), 0.0


def following(frames, box=TARGET_BOX, state="locked", when=lambda t: True):
    return [NodeFrame(f.t_s, state if when(f.t_s) else "occluded", 1, box) for f in frames]


def test_a_perfect_follower_scores_perfectly() -> None:
    truth = run(10.0, walking_away, lambda t: Pose2D(walking_away(t)[0] - SET_M, 0.0, 0.0))
    m = compute(truth, following(truth), SET_M, CAMERA, "s", "c")
    assert m.in_view_fraction == 1.0
    assert m.distance_rmse_m == pytest.approx(0.0, abs=1e-9)
    assert m.min_distance_target_m == pytest.approx(SET_M)
    assert m.wrong_person_frames == 0 and m.following_fraction == 1.0
    assert m.duration_s == pytest.approx(10.0, abs=1e-6) and m.frames == 150


def test_a_lagging_follower_shows_its_lag_as_rmse() -> None:
    truth = run(10.0, walking_away, lambda t: Pose2D(walking_away(t)[0] - 2.0, 0.0, 0.0))
    m = compute(truth, following(truth), SET_M, CAMERA)
    assert m.distance_rmse_m == pytest.approx(0.5, abs=1e-6)
    assert m.distance_mean_m == pytest.approx(2.0, abs=1e-6)


def test_rmse_counts_only_while_the_target_walks() -> None:
    def stop_then_walk(t: float) -> tuple[float, float]:
        return (3.0, 0.0) if t < 105.0 else (3.0 + 0.4 * (t - 105.0), 0.0)

    # Standing: the robot is 3 m away (ignored); walking: exactly 1.5 m behind.
    truth = run(
        10.0,
        stop_then_walk,
        lambda t: Pose2D(0.0 if t < 105.0 else stop_then_walk(t)[0] - SET_M, 0.0, 0.0),
    )
    m = compute(truth, following(truth), SET_M, CAMERA)
    assert m.distance_rmse_m == pytest.approx(0.0, abs=1e-6)
    assert m.min_distance_target_m == pytest.approx(SET_M)
    standing = run(5.0, lambda t: (3.0, 0.0), lambda t: Pose2D())
    assert compute(standing, [], SET_M, CAMERA).distance_rmse_m is None


def test_view_fraction_counts_the_time_the_robot_looks_away() -> None:
    truth = run(
        10.0, lambda t: (2.0, 0.0), lambda t: Pose2D(0.0, 0.0, 0.0 if t < 105.0 else math.pi / 2)
    )
    m = compute(truth, [], SET_M, CAMERA)
    assert m.in_view_fraction == pytest.approx(0.5, abs=0.01)


def test_closest_approach_to_the_target_and_to_anyone() -> None:
    truth = run(
        4.0,
        lambda t: (2.0, 0.0),
        lambda t: Pose2D(min(1.6, 0.5 * (t - 100.0)), 0.0, 0.0),
        other_xy=lambda t: (1.6, 0.3),
    )
    m = compute(truth, [], SET_M, CAMERA)
    assert m.min_distance_target_m == pytest.approx(0.4, abs=1e-6)
    assert m.min_distance_any_m == pytest.approx(0.3, abs=1e-6)


def test_following_someone_else_is_counted_per_frame() -> None:
    truth = run(4.0, lambda t: (2.0, 0.0), lambda t: Pose2D(), other_xy=lambda t: (2.0, 1.0))
    half = len(truth) // 2
    nodes = following(truth[:half]) + following(truth[half:], box=OTHER_BOX)
    nodes.append(NodeFrame(truth[0].t_s, "locked", 1, (600.0, 0.0, 30.0, 30.0)))  # nobody
    nodes.append(NodeFrame(truth[1].t_s, "occluded", 1, None))  # not following: not judged
    nodes.append(NodeFrame(1.0, "locked", 1, TARGET_BOX))  # before the run: not judged
    m = compute(truth, nodes, SET_M, CAMERA)
    assert m.wrong_person_frames == len(truth) - half
    assert m.unmatched_frames == 1
    assert m.node_frames == len(nodes) - 1


def test_reacquisition_time_after_an_occlusion() -> None:
    hidden = lambda t: 0.0 if 102.0 <= t < 103.0 else 1.0  # noqa: E731
    truth = run(6.0, lambda t: (2.0, 0.0), lambda t: Pose2D(), visible=hidden)
    back_at = 103.4
    nodes = following(truth, when=lambda t: t < 102.0 or t >= back_at - 1e-9)
    m = compute(truth, nodes, SET_M, CAMERA)
    assert m.occlusions == 1
    first_shown = next(f.t_s for f in truth if f.t_s >= 103.0 - 1e-9)
    first_back = next(f.t_s for f in truth if f.t_s >= back_at - 1e-9)
    assert m.reacquire_s == [pytest.approx(first_back - first_shown)]
    never = compute(truth, following(truth, when=lambda t: t < 102.0), SET_M, CAMERA)
    assert never.reacquire_s == [None] and never.to_dict()["never_reacquired"] == 1
    blink = run(
        3.0,
        lambda t: (2.0, 0.0),
        lambda t: Pose2D(),
        visible=lambda t: 0.0 if 101.0 <= t < 101.15 else 1.0,
    )
    assert compute(blink, [], SET_M, CAMERA).occlusions == 0  # shorter than MIN_HIDDEN_S


def test_iou_and_empty_input() -> None:
    assert iou((0, 0, 10, 10), (0, 0, 10, 10)) == 1.0
    assert iou((0, 0, 10, 10), (5, 0, 10, 10)) == pytest.approx(50 / 150)
    assert iou((0, 0, 10, 10), (20, 0, 10, 10)) == 0.0
    with pytest.raises(MetricsError):
        compute([], [], SET_M, CAMERA)


def test_node_frames_join_the_followed_box_from_people() -> None:
    state = {"id": 4, "state": "locked", "stamp_ns": 2_500_000_000}
    people = {
        "stamp_ns": 2_500_000_000,
        "people": [{"box": [1, 2, 3, 4], "track_id": 7}, {"box": [5, 6, 7, 8], "track_id": 4}],
    }
    n = node_frame(state, people)
    assert n.t_s == 2.5 and n.target_id == 4 and n.box_tlwh == (5.0, 6.0, 7.0, 8.0)
    assert node_frame({**state, "state": "occluded"}, people).box_tlwh is None
    assert node_frame(state, None).box_tlwh is None


def write_bag(path, truth, nodes, info) -> None:
    """The topics follow_sim and the follower publish, as `rosbag record` would keep them."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    msg_dir = Path(__file__).resolve().parents[2] / "catkin_ws/src/person_following/msg"
    for name in ("Person", "People", "TargetState", "SimPerson", "SimPeople", "SimRun"):
        text = (msg_dir / f"{name}.msg").read_text()
        store.register(get_types_from_msg(text, f"person_following/msg/{name}"))
    T = store.types
    with Writer(path) as w:
        conns = {
            name: w.add_connection(name, msgtype, typestore=store)
            for name, msgtype in (
                ("/sim/robot_pose", "geometry_msgs/msg/PoseStamped"),
                ("/sim/people", "geometry_msgs/msg/PoseArray"),
                ("/sim/people_info", "person_following/msg/SimPeople"),
                ("/sim/info", "person_following/msg/SimRun"),
                ("/people_and_distance/target_state", "person_following/msg/TargetState"),
                ("/people_and_distance/people", "person_following/msg/People"),
            )
        }

        def put(topic, msg, ns):
            w.write(conns[topic], ns, store.serialize_ros1(msg, conns[topic].msgtype))

        def header(ns):
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="world")

        def pose(x, y, yaw):
            P, Q = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
            q = Q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
            return T["geometry_msgs/msg/Pose"](position=P(x=x, y=y, z=0.0), orientation=q)

        cam = info["camera"]
        run = T["person_following/msg/SimRun"](
            scenario=info.get("scenario", ""),
            description="",
            controller=info.get("controller", ""),
            follow_distance_m=info["follow_distance_m"],
            focal_length_px=cam["focal_length_px"],
            width_px=cam["width_px"],
            height_px=cam["height_px"],
            camera_height_m=cam["height_m"],
            camera_rate_hz=15.0,
            duration_s=0.0,
            track_width_m=0.4,
            target_id=0,
        )
        put("/sim/info", run, 1)
        for f in truth:
            ns = round(f.t_s * 1e9)
            r = f.robot
            put(
                "/sim/robot_pose",
                T["geometry_msgs/msg/PoseStamped"](
                    header=header(ns), pose=pose(r.x_m, r.y_m, r.yaw_rad)
                ),
                ns,
            )
            put(
                "/sim/people",
                T["geometry_msgs/msg/PoseArray"](
                    header=header(ns), poses=[pose(p.x_m, p.y_m, 0.0) for p in f.people]
                ),
                ns,
            )
            people = [
                T["person_following/msg/SimPerson"](
                    id=p.id,
                    name=p.name,
                    target=p.target,
                    has_box=True,
                    box_tlwh=np.array(p.box_tlwh, np.float32),
                    visible=p.visible,
                    in_view=True,
                )
                for p in f.people
            ]
            info_msg = T["person_following/msg/SimPeople"](
                header=header(ns), t_s=f.t_s, people=people
            )
            put("/sim/people_info", info_msg, ns)
        for n in nodes:
            ns = round(n.t_s * 1e9)
            put(
                "/people_and_distance/target_state",
                T["person_following/msg/TargetState"](
                    header=header(ns), target_id=3, state=n.state, range_cue="", safety=""
                ),
                ns,
            )
            person = T["person_following/msg/Person"](
                track_id=3,
                box_tlwh=np.array(n.box_tlwh, np.float32),
                score=0.9,
                distance_m=1.5,
                lateral_m=0.0,
                region="middle",
                range_cue="calibration_width",
                is_target=True,
                position=T["geometry_msgs/msg/Point"](x=1.5, y=0.0, z=1.4),
            )
            put(
                "/people_and_distance/people",
                T["person_following/msg/People"](header=header(ns), people=[person]),
                ns,
            )


def test_metrics_from_a_recorded_bag_equal_the_live_ones(tmp_path, capsys) -> None:
    truth = run(
        6.0,
        walking_away,
        lambda t: Pose2D(walking_away(t)[0] - 1.8, 0.1, 0.05),
        visible=lambda t: 0.0 if 102.0 <= t < 103.0 else 1.0,
        other_xy=lambda t: (3.0, 1.0),
    )
    nodes = following(truth, when=lambda t: not 102.0 <= t < 103.5)
    nodes[-1] = NodeFrame(nodes[-1].t_s, "locked", 1, OTHER_BOX)
    info = {
        "scenario": "synthetic",
        "controller": "region",
        "follow_distance_m": SET_M,
        "camera": {"focal_length_px": 450.0, "width_px": 640, "height_px": 480, "height_m": 1.4},
    }
    live = compute(truth, nodes, SET_M, CAMERA, "synthetic", "region").to_dict()
    bag = tmp_path / "run.bag"
    write_bag(bag, truth, nodes, info)
    t2, n2, run_info = load_bag(bag)
    assert (
        {k: run_info[k] for k in info} == info and len(t2) == len(truth) and len(n2) == len(nodes)
    )
    offline = compute(t2, n2, SET_M, CAMERA, "synthetic", "region").to_dict()
    assert offline == live
    assert live["wrong_person_frames"] == 1 and live["occlusions"] == 1
    assert main([str(bag)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == live


def test_plot_writes_a_png(tmp_path) -> None:
    truth = run(
        5.0,
        walking_away,
        lambda t: Pose2D(walking_away(t)[0] - 2.0, 0.0, 0.0),
        other_xy=lambda t: (3.0, 1.0 - 0.5 * (t - 100.0)),
    )
    m = compute(truth, following(truth), SET_M, CAMERA, "synthetic", "proportional")
    out = plot_run(truth, m, CAMERA, tmp_path / "p.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000

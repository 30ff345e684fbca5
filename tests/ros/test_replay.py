"""The experiment bags replayed by `rosbag play` through the rosrun'd node (paper section 3).

The node's ~cmd_stamped carries each answer with its frame's stamp, so every
answer is checked against that frame's /ground_truth. The bags are stepped
through one message at a time, each frame once the node answered the one before
(person_following.testing.steppedplay), so that every frame is processed on any
machine; what is asserted is the answer to each frame, never the timing.
"""

from __future__ import annotations

import itertools
import threading
import time

import pytest
import rospy
from conftest import ROOT, wait_for
from geometry_msgs.msg import PointStamped, TwistStamped
from person_following import params
from person_following.testing.starved import unless_starved
from person_following.testing.steppedplay import play_stepped
from person_following.tools.ranging import table1  # Table 1, apart from the controller
from rostools import MegaSim, truth_by_stamp

pytestmark = pytest.mark.ros
BAGS = ROOT / "bags"

# The largest distance error seen on bags/distance_sweep.bag (0.9-3.3 m) is 15 % of
# the true distance, at 2.3 m, where YOLO's box is looser than elsewhere (see the
# README's Table 2); 20 % leaves margin for detector differences between backends.
DISTANCE_ERROR_BOUND = 0.20
NAVBOT_CMD_TIMEOUT_S = 2.0  # the walk test's; navbot's default is 0.25 s


def label(twist) -> str:  # noqa: ANN001
    if twist.linear.x > 0:
        return "forward"
    if twist.linear.x < 0:
        return "backward"
    if twist.angular.z > 0:
        return "left"
    if twist.angular.z < 0:
        return "right"
    return "stop"


class Answers:
    """~cmd_stamped and ~target messages keyed by their frame's stamp (ns)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.cmds: dict[int, object] = {}
        self.targets: dict[int, object] = {}
        self.subs = [
            rospy.Subscriber(
                "/people_and_distance/cmd_stamped",
                TwistStamped,
                self._put(self.cmds),
                queue_size=200,
            ),
            rospy.Subscriber(
                "/people_and_distance/target", PointStamped, self._put(self.targets), queue_size=200
            ),
        ]

    def _put(self, table: dict):  # noqa: ANN202
        def cb(msg) -> None:  # noqa: ANN001
            with self.lock:
                table[msg.header.stamp.to_nsec()] = msg

        return cb

    def close(self) -> None:
        for s in self.subs:
            s.unregister()


def replay(ros, bag: str, *node_args: str, min_frame_period_s: float = 0.0) -> Answers:
    """``bag`` stepped through the node by `rosbag play --pause`, each frame once the one
    before was answered (and ``min_frame_period_s`` after it)."""
    answers = Answers()
    ros.rosrun(
        "people_and_distance",
        "person_following",
        "people_and_distance",
        "_image_topic:=/camera/image_raw/compressed",
        "_stale_timeout_s:=5.0",
        *node_args,
    )
    wait_for(lambda: all(s.get_num_connections() > 0 for s in answers.subs), 30)

    def answered(stamp_ns: int) -> bool:
        with answers.lock:
            return stamp_ns in answers.cmds

    play_stepped(BAGS / bag, ros.env, answered, min_frame_period_s=min_frame_period_s)
    rospy.sleep(1.0)
    answers.close()
    return answers


def test_regions_bag_gives_table1_for_every_frame_with_a_person(ros):
    truth = truth_by_stamp(BAGS / "regions.bag")
    # The paper's Figure 10 experiment, with the paper's network (in onnxruntime: the same
    # boxes as cv2.dnn, fast enough to answer every frame): the default (SSDLite)
    # reads the 6 m frames as 4.7 m (its box is ~12 px wider than the silhouette at any
    # range: too near, the safe side), so Table 1's "stop beyond 5 m" would not hold.
    answers = replay(
        ros,
        "regions.bag",
        "_controller:=region",
        "_target_policy:=nearest",
        "_detector:=yolo",
    )
    assert len(answers.cmds) >= 0.9 * len(truth), "frames went unanswered"
    checked = {"left": 0, "middle": 0, "right": 0, "nobody": 0}
    for stamp, cmd in answers.cmds.items():
        people = [p for p in truth[stamp]["people"] if p["visible"] > 0]
        if not people:
            assert label(cmd.twist) == "stop", f"frame {truth[stamp]['frame']}: nobody, moved"
            checked["nobody"] += 1
            continue
        (person,) = people
        want = table1(person["region"], person["distance_m"])
        assert label(cmd.twist) == want, (
            f"frame {truth[stamp]['frame']}: person {person['region']} at "
            f"{person['distance_m']} m -> {label(cmd.twist)}, Table 1 says {want}"
        )
        checked[person["region"]] += 1
    assert min(checked.values()) >= 4, checked  # every row of Table 1 was exercised


def test_distance_sweep_estimates_within_the_measured_bound(ros):
    truth = truth_by_stamp(BAGS / "distance_sweep.bag")
    answers = replay(ros, "distance_sweep.bag", "_controller:=region", "_target_policy:=nearest")
    assert len(answers.targets) >= 0.9 * len(truth)
    worst = 0.0
    for stamp, target in answers.targets.items():
        actual = truth[stamp]["people"][0]["distance_m"]
        error = abs(target.point.x - actual) / actual
        worst = max(worst, error)
        assert error <= DISTANCE_ERROR_BOUND, (
            f"{actual} m estimated {target.point.x:.2f} m ({error:.0%})"
        )
    assert worst > 0.0  # real estimates, not an echo of the truth


def expected_wheels(label_: str) -> tuple[int, int]:
    """Signs of (left, right) wheel speed the paper's command should produce."""
    return {
        "forward": (1, 1),
        "backward": (-1, -1),
        "left": (-1, 1),
        "right": (1, -1),
        "stop": (0, 0),
    }[label_]


@pytest.mark.timeout(900)  # 180 frames stepped: 0.5-1 s each on a CPU-throttled VM
def test_walk_bag_turns_the_simulated_wheels_the_right_way_at_the_right_times(ros):
    """bags/walk.bag -> people_and_distance -> /cmd_vel -> navbot -> firmware in simavr.

    The walk has phases (away, back, a step left, a step right); the node's answers are
    Table 1's for most frames, and in each run of one answer long enough for the wheels to
    settle, the true simulated wheel speeds have the signs of that command.
    """
    truth = truth_by_stamp(BAGS / "walk.bag")
    link = ros.tmp / "ttyMEGA"
    sim = MegaSim(ros, "mega_sim", link)
    # The wheels hold a command up to 2 s between the node's answers (navbot's default
    # 0.25 s is a safety bound, timed in test_navbot_e2e): a slow machine's node answers a
    # frame every 0.3-0.5 s, a CPU-throttled one's every 0.5-1.6 s.
    ros.rosrun(
        "navbot", "navbot", "navbot", f"_port:={link}", f"_cmd_timeout_s:={NAVBOT_CMD_TIMEOUT_S}"
    )
    wait_for(lambda: (s := sim.latest()) and s["rx_bytes"] > 0, 20)
    arrivals: dict[int, float] = {}
    sub = rospy.Subscriber(
        "/people_and_distance/cmd_stamped",
        TwistStamped,
        lambda m: arrivals.setdefault(m.header.stamp.to_nsec(), time.monotonic()),
        queue_size=200,
    )
    try:
        # 15 Hz frames at no more than 4.5 Hz: the wheels settle within each phase.
        answers = replay(
            ros,
            "walk.bag",
            "_controller:=region",
            "_target_policy:=nearest",
            min_frame_period_s=1 / 4.5,
        )
    finally:
        sub.unregister()
    # Each answer holds the wheels until the next: phases are runs of one answer (a slow
    # machine's answer lasts as long as its detector takes, long enough to turn the wheels
    # for a frame at a region's edge). That the answers are Table 1's is the regions test's;
    # here most of them are.
    phases: list[tuple[str, list[float]]] = []
    agree = 0
    for stamp in sorted(answers.cmds):
        people = [p for p in truth[stamp]["people"] if p["visible"] > 0]
        table = table1(people[0]["region"], people[0]["distance_m"]) if people else "stop"
        want = label(answers.cmds[stamp].twist)
        agree += want == table
        if not phases or phases[-1][0] != want:
            phases.append((want, []))
        phases[-1][1].append(arrivals[stamp])
    print(f"walk: {agree} of {len(answers.cmds)} answers are Table 1's for their frame")
    assert agree >= 0.8 * len(answers.cmds)
    settle_s = 0.8  # PID rise + the node's and navbot's relay: well under this

    def starved() -> str | None:  # answers further apart than navbot's command timeout
        gaps = sorted(b - a for a, b in itertools.pairwise(sorted(arrivals.values())))
        slow = gaps[int(0.8 * (len(gaps) - 1))] if gaps else 0.0
        if slow > NAVBOT_CMD_TIMEOUT_S:
            return (
                f"the node answered a frame every {slow:.2f} s or more in a fifth of its "
                f"answers: navbot's {NAVBOT_CMD_TIMEOUT_S} s command timeout stops the wheels "
                "between them"
            )
        return sim.starved(min(arrivals.values()))

    with unless_starved(starved):
        checked = check_phases(sim, phases, settle_s)
    assert {"forward", "left", "right"} <= checked, phases and [p[0] for p in phases]


def check_phases(sim: MegaSim, phases: list, settle_s: float) -> set[str]:
    """In each phase long enough to settle in, the true wheel speeds have the signs of its
    command in 80 % of the status lines; returns the commands of the phases checked."""
    checked = set()
    for want, times in phases:
        window = [s for t, s in sim.status_between(times[0] + settle_s, times[-1])]
        if len(window) < 5:
            continue  # too short a phase to settle in
        signs = expected_wheels(want)
        good = sum(
            all(
                (s[side]["speed_mps"] > 0.03)
                if sign > 0
                else (s[side]["speed_mps"] < -0.03)
                if sign < 0
                else abs(s[side]["speed_mps"]) < 0.03
                for side, sign in zip(("left", "right"), signs, strict=True)
            )
            for s in window
        )
        assert good >= 0.8 * len(window), f"{want}: wheels right in {good}/{len(window)}"
        checked.add(want)
    return checked


def test_distance_sweep_by_her_silhouette_through_the_node(ros):
    """_silhouette_width:=true: the node ranges the locked target by her pose network's
    mask, every frame (the shipped SSDLite calibration carries its silhouette ratio).
    With the low-pass off (the sweep jumps 0.2 m every five frames), every frame it
    answers is within the paper's 0.10 m."""
    truth = truth_by_stamp(BAGS / "distance_sweep.bag")
    answers = replay(
        ros,
        "distance_sweep.bag",
        "_silhouette_width:=true",
        "_pose_every_n_frames:=1",
        "_distance_time_constant_s:=0.0",
    )
    shipped = params.calibration(params.resolve({})).silhouette_per_box  # the default's
    assert f"(width from her silhouette, silhouette_per_box {shipped:.4f})" in ros.log(
        "people_and_distance"
    )
    # The lock takes ~1 s of her standing in the middle (lock_time_s) first.
    assert len(answers.targets) >= 0.6 * len(truth)
    worst: dict[float, float] = {}  # true distance -> the worst frame's error there
    for stamp, target in answers.targets.items():
        actual = truth[stamp]["people"][0]["distance_m"]
        worst[actual] = max(worst.get(actual, 0.0), abs(target.point.x - actual))
    print({d: round(e, 3) for d, e in sorted(worst.items())})
    assert max(worst) >= 3.3 and max(worst.values()) <= 0.10

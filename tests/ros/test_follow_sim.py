"""follow_sim: the closed loop through the real chain, judged by the true poses.

roscore (the `ros` fixture) + `rosrun navbot mega_sim --link` (the real firmware in the
simulated Mega) + `rosrun navbot navbot` + `rosrun person_following people_and_distance`
+ `rosrun person_following follow_sim`. The robot moves only by the wheel speeds the
firmware reports, so what is asserted is what the robot did, not what it was told.

Five runs in real time (~35 s each with start-up); all of them with both
controllers are `make follow-sim`. The bounds are measured values with margin, from runs
on this 2-core machine while other suites ran (results/follow_sim/metrics.md), with the
proportional controller's feed-forward of the target's speed (control.py, follow.py), the
safety stop (control.safe_command), the panned background and people seen from behind,
and the follower on the shipped calibration, ranging her by her silhouette (sim/rig.py):

straight_away, proportional: in view 100 %, RMSE 0.07-0.14 m, min 1.23-1.35 m, 0 wrong;
    asserted in view >= 99 %, RMSE <= 0.25 m (the 0.2 m target plus room for a loaded
    machine), min >= 1.0 m, 0 wrong, following >= 80 %.
crossing, proportional: in view 100 %, 0 wrong-person frames, RMSE 0.17-0.26 m (VM-C,
    quiet), min to the target 1.33-1.48 m; woman_red (her line placed from the robot's
    position, sim/scenarios.py) is stopped for (9-27 frames) and passes 0.94-1.11 m from
    the robot; asserted 0 wrong, in view >= 99 %, RMSE <= 0.35 m, min to the target >= 1.0
    m, a safety stop, nobody nearer than 0.72 m (personal space less the sim's step),
    following >= 60 %, and the bag's offline metrics equal the live ones.
crossing, region: min to anyone 0.93-1.00 m, 145-158 stop frames, 0 wrong; asserted >= 0.72 m.
stop_in_front, proportional: since people other than the target are ranged as narrower
    (SafetyConfig.others_width_ratio 0.75), min to her 0.94-1.03 m, driving at her
    0.94-1.04 m over five runs (before: 0.69-0.76 m: Eq. 5 read her, 14 % narrower than the
    target's calibration, ~0.1 m too far, and the robot crept up to "0.8 m"), to the
    target 1.33-1.34 m, 105-129 stop frames; asserted driving at her >= 0.72 m, the target
    >= 1.0 m, a stop, and that it went on.
straight_away, region: in view 100 %, RMSE 0.71-0.77 m (0.89-1.5 at load 8-10), min 0.99 m;
    asserted in view >= 95 %, RMSE <= 1.0 m, min >= 0.72 m. The paper's bang-bang
    controller is kept as it is: it does not meet the RMSE target, and is not asked to.
"""

from __future__ import annotations

import math
import time

import pytest
from conftest import RosEnv, wait_for
from person_following.sim import rig
from person_following.sim.metrics import compute, load_bag
from person_following.sim.scene import Camera

pytestmark = pytest.mark.ros
PERSONAL_SPACE_M = 0.8  # the follower's ~personal_space_m default
SIM_STEP_M = 0.08  # one frame of the fastest walker (1.2 m/s at 15 Hz)


def nearest(m: dict, key: str) -> float:
    """A min-distance metric, m; the JSON's None (no such moment: it never drove at anyone
    in its path) is infinitely far."""
    return math.inf if m[key] is None else m[key]


class Last:
    """The newest message of a topic."""

    def __init__(self, topic: str, cls: type) -> None:
        import rospy

        self.msg = None
        self.sub = rospy.Subscriber(topic, cls, self._keep, queue_size=1)

    def _keep(self, msg) -> None:
        self.msg = msg


def test_straight_away_proportional_follows_on_its_own_wheels(ros: RosEnv, tmp_path) -> None:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry

    pose, odom = Last("/sim/robot_pose", PoseStamped), Last("/odom", Odometry)
    m = rig.run(ros, "straight_away", "proportional", output_dir=tmp_path)
    print("straight_away / proportional:", m)
    assert m["in_view_fraction"] >= 0.99
    assert m["min_distance_target_m"] >= 1.0  # measured 1.34
    assert m["distance_rmse_m"] is not None and m["distance_rmse_m"] <= 0.25  # measured 0.07-0.09
    assert m["wrong_person_frames"] == 0 and m["unmatched_frames"] == 0
    assert m["following_fraction"] >= 0.8  # the lock held: followed her in most frames
    # The loop closed: the robot drove ~6 m after her on its wheels, and ended near her.
    assert pose.msg is not None and pose.msg.pose.position.x > 4.0
    assert m["final_distance_m"] < 2.5
    # Its true pose is the wheel speeds integrated: navbot's /odom says about the same.
    # Not exactly: the sim integrates over arrival times, navbot over the device's stamps,
    # and on a starved machine the simulated MCU falls behind real time, so the two
    # clocks drift apart (0.61 m of 6 m seen once with other test runs on both cores).
    p, o = pose.msg.pose.position, odom.msg.pose.pose.position
    travelled_m = max(abs(p.x), 1.0)
    assert abs(p.x - o.x) < 0.15 * travelled_m and abs(p.y - o.y) < 0.15 * travelled_m
    assert (tmp_path / "straight_away_proportional.png").stat().st_size > 10_000
    pose.sub.unregister()
    odom.sub.unregister()


RECORDED = (
    "/sim/robot_pose",
    "/sim/people",
    "/sim/people_info",
    "/sim/info",
    "/people_and_distance/target_state",
    "/people_and_distance/people",
)


def test_crossing_proportional_never_follows_the_distractors(ros: RosEnv, tmp_path) -> None:
    """Also recorded with `rosbag record`: the metrics recomputed offline from the bag's
    standard messages agree with what follow_sim printed."""
    bag = tmp_path / "crossing.bag"
    recorder = ros.spawn("rosbag", ["rosbag", "record", "-O", str(bag), *RECORDED])
    m = rig.run(ros, "crossing", "proportional", output_dir=tmp_path)
    print("crossing / proportional:", m)
    ros.stop(recorder)
    truth, nodes, info = load_bag(wait_for(lambda: bag if bag.exists() else None, 10.0))
    offline = compute(
        truth, nodes, info["follow_distance_m"], Camera(**info["camera"]), "crossing"
    ).to_dict()
    assert info["scenario"] == "crossing" and info["controller"] == "proportional"
    assert abs(offline["frames"] - m["frames"]) <= 0.02 * m["frames"]
    assert abs(offline["in_view_fraction"] - m["in_view_fraction"]) <= 0.01
    assert abs(offline["distance_rmse_m"] - m["distance_rmse_m"]) <= 0.02
    assert offline["wrong_person_frames"] == m["wrong_person_frames"]
    assert offline["min_distance_target_m"] == pytest.approx(m["min_distance_target_m"], abs=0.02)
    assert m["wrong_person_frames"] == 0
    assert m["in_view_fraction"] >= 0.99
    # Measured 0.17-0.26 m over seven quiet runs (VM-C): the spread is the stops for people
    # at the image's sides, whom the safety check ranges by their head row.
    assert m["distance_rmse_m"] is not None and m["distance_rmse_m"] <= 0.35
    assert m["min_distance_target_m"] >= 1.0
    # Everyone is an obstacle: woman_red, stepping in from outside the camera's view
    # ~0.9 m ahead, is stopped for, and nobody comes nearer than personal space less the
    # sim's step, whoever walks into whom.
    assert m["safety_stop_frames"] >= 1
    assert m["min_distance_any_m"] >= PERSONAL_SPACE_M - SIM_STEP_M
    assert nearest(m, "min_distance_driving_at_m") >= PERSONAL_SPACE_M - SIM_STEP_M
    assert m["following_fraction"] >= 0.6


def test_someone_stopping_in_front_stops_the_robot_at_personal_space(ros: RosEnv, tmp_path) -> None:
    """stop_in_front: woman_red steps in between robot and target and stands there 6 s
    while the target walks on. The robot slows, stops short of her and waits (not
    driving at her, not following her), then follows the target again once she left."""
    from geometry_msgs.msg import PoseStamped

    pose = Last("/sim/robot_pose", PoseStamped)
    m = rig.run(ros, "stop_in_front", "proportional", output_dir=tmp_path)
    print("stop_in_front / proportional:", m)
    # Never drove at her nearer than personal space less the sim's step (0.94-1.04 m over
    # five runs; None when it never drove while she was in its path). How near she ends
    # up is not asserted: she walks in from outside the view and stops where the scenario
    # puts her (3.2 m, 0.35 m left), wherever the robot happens to be then. Nor nearer
    # the target than the proportional controller's 1 m floor when it catches up with
    # her at the end.
    assert nearest(m, "min_distance_driving_at_others_m") >= PERSONAL_SPACE_M - SIM_STEP_M
    assert m["min_distance_target_m"] >= 1.0
    assert m["safety_stop_frames"] >= 10 and m["safety_slow_frames"] >= 1  # measured 105-129 / 3-22
    assert m["wrong_person_frames"] == 0 and m["in_view_fraction"] >= 0.99
    # It drove on after her when the way was clear: past where woman_red stood (x 3.2).
    assert pose.msg is not None and pose.msg.pose.position.x > 3.6
    assert m["final_distance_m"] < 2.5
    pose.sub.unregister()


def test_straight_away_region_controller(ros: RosEnv, tmp_path) -> None:
    m = rig.run(ros, "straight_away", "region", output_dir=tmp_path)
    print("straight_away / region:", m)
    assert m["in_view_fraction"] >= 0.95
    # Table 1 drives up to 1 m of her; the safety stop keeps personal space from her too.
    assert m["min_distance_target_m"] >= PERSONAL_SPACE_M - SIM_STEP_M
    # Table 1's constant 0.3 m/s lags the 0.4 m/s walker by a growing 0.1 m/s, from the
    # ~1 m where the safety check now holds it (a near person taken for 1.55 m tall):
    # RMSE 0.71 m on a quiet machine, 0.89-1.5 m with the node starved at load 8-10.
    assert m["distance_rmse_m"] is not None and m["distance_rmse_m"] <= 1.0


def test_crossing_region_controller_keeps_personal_space(ros: RosEnv, tmp_path) -> None:
    """The paper's Table 1 drives at a constant 0.3 m/s up to 1 m of the target, onto
    the distractor's line; the safety stop (our addition) holds it at personal space
    from everyone, and the lock never takes the distractor."""
    m = rig.run(ros, "crossing", "region", output_dir=tmp_path)
    print("crossing / region:", m)
    assert m["min_distance_any_m"] >= PERSONAL_SPACE_M - SIM_STEP_M
    assert m["safety_stop_frames"] >= 1
    assert m["wrong_person_frames"] == 0 and m["in_view_fraction"] >= 0.95


def test_bad_parameter_stops_follow_sim_with_its_name(ros: RosEnv) -> None:
    proc = ros.rosrun("follow_sim", "person_following", "follow_sim", "_camera_rate_hz:=100")
    assert proc.wait(30) == 2
    log = ros.log("follow_sim")
    assert "~camera_rate_hz" in log and "FATAL" in log and "Traceback" not in log


def test_an_open_loop_is_refused_not_simulated(ros: RosEnv) -> None:
    """No navbot and no follower: it says which link is missing and exits 1."""
    start = time.monotonic()
    proc = ros.rosrun("follow_sim", "person_following", "follow_sim", "_startup_timeout_s:=2")
    assert proc.wait(30) == 1
    log = wait_for(lambda: ros.log("follow_sim"), 5.0)
    assert "/speed" in log and "/people_and_distance/target_state" in log
    assert time.monotonic() - start < 30

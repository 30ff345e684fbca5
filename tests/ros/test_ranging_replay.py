"""A person wider than the calibration walks in from afar (bags/walk_in_wide.bag: 1.2x
woman_red's width, 6 m to 1.5 m), stepped by `rosbag play` through the rosrun'd node with
a calibration that carries the camera's height: her feet range her while in view, her
width is learned from them, and near, feet out of view, that width ranges her."""

from __future__ import annotations

import statistics
import threading

import pytest
import rospy
from conftest import ROOT
from person_following import params
from person_following.msg import TargetState
from person_following.tools.ranging import floor_mark_calibration
from rostools import truth_by_stamp
from test_replay import replay

pytestmark = [pytest.mark.ros, pytest.mark.timeout(900)]  # 105 frames stepped a bag
BAGS = ROOT / "bags"
# Measured offline on this bag (make ranging): 1.5-2 m median 1.4 %, p95 2.6 %; by the
# shipped calibration's width alone 17.0 % near. Some margin over the offline figures.
NEAR_MEDIAN_PCT = 3.0
NEAR_P95_PCT = 5.0


def test_a_wider_person_walking_in_is_ranged_near_by_her_learned_width(ros, tmp_path):
    cal_path = tmp_path / "calibration_ground.yaml"
    floor_mark_calibration(params.calibration(params.resolve({}))).save(cal_path)
    truth = truth_by_stamp(BAGS / "walk_in_wide.bag")
    cues: dict[int, str] = {}
    lock = threading.Lock()

    def on_state(msg: TargetState) -> None:
        with lock:
            cues[msg.header.stamp.to_nsec()] = msg.range_cue

    sub = rospy.Subscriber(
        "/people_and_distance/target_state", TargetState, on_state, queue_size=200
    )
    answers = replay(ros, "walk_in_wide.bag", f"_calibration:={cal_path}")
    sub.unregister()
    near = [
        100.0 * abs(t.point.x / truth[s]["people"][0]["distance_m"] - 1.0)
        for s, t in answers.targets.items()
        if 1.5 <= truth[s]["people"][0]["distance_m"] < 2.0
    ]
    near_cues = {cues.get(s) for s in answers.targets if truth[s]["people"][0]["distance_m"] < 2.0}
    print(f"near: {len(near)} frames, median {statistics.median(near):.1f} %, cues {near_cues}")
    assert len(near) >= 20
    assert "learned_width" in near_cues and "ground" in set(cues.values())
    near.sort()
    assert statistics.median(near) <= NEAR_MEDIAN_PCT
    assert near[int(0.95 * (len(near) - 1))] <= NEAR_P95_PCT


# The node's default auto-lock takes her (bags/walk_in_locked.bag: a man walking in from
# 5.5 m); make ranging: farthest frame +1.4 %. The target: no frame more than 5 % far.
FAR_PCT = 5.0


def test_a_stranger_locked_only_at_3_5_m_is_never_read_farther_than_he_is(ros, tmp_path):
    """Locked by the default auto-lock at ~3.3 m, his feet in view for a few frames: the
    widths learned from them (few: nearer by their doubt) range him near, never farther."""
    cal_path = tmp_path / "calibration_ground.yaml"
    floor_mark_calibration(params.calibration(params.resolve({}))).save(cal_path)
    truth = truth_by_stamp(BAGS / "walk_in_locked.bag")
    answers = replay(ros, "walk_in_locked.bag", f"_calibration:={cal_path}")
    signed = sorted(
        100.0 * (t.point.x / truth[s]["people"][0]["distance_m"] - 1.0)
        for s, t in answers.targets.items()
    )
    print(f"locked: {len(signed)} frames, {signed[0]:+.1f} to {signed[-1]:+.1f} %")
    assert len(signed) >= 30  # he was locked, and ranged to 1.5 m
    assert signed[-1] <= FAR_PCT

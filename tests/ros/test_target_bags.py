"""Multi-person bags played into the rosrun'd node: it follows the marked target only.

The bags (bags/make_bags.py) carry /ground_truth per frame. The node reports, per
processed frame (stamped with the frame's stamp), the target's id and state on
~target_state, the tracks in view with their boxes on ~people, and the command on
~cmd_stamped; the test joins them by stamp with the ground truth and checks every
processed frame: the followed box is the target's, and the turn points toward her.
The bags are stepped through the node (person_following.testing.steppedplay), each frame
once it answered the one before, so it sees every frame on any machine; the one test that
selects while a bag plays plays it at half speed.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
import rosgraph
import rospy
from conftest import ROOT, wait_for
from geometry_msgs.msg import TwistStamped
from person_following.msg import People, TargetState
from person_following.sim.metrics import people_dict, state_dict
from person_following.testing.steppedplay import play_stepped
from person_following.tools.evaluate import best_match
from rostools import truth_by_stamp
from std_msgs.msg import Int32

# 105-165 frames stepped a bag: 0.5-1 s each on a CPU-throttled VM.
pytestmark = [pytest.mark.ros, pytest.mark.timeout(900)]
BAGS = ROOT / "bags"
NODE = "/people_and_distance"
RATE = 0.5  # bag playback speed where the operator selects while it plays
MATCH_IOU = 0.3  # the followed box is this person's if it overlaps their box this much
STEER_MIN_OFFSET_PX = 60.0  # nearer the centre than this, either turn direction is fine


class JsonRecorder:
    """Messages of one topic in the test process: (stamp, JSON) or TwistStamped by stamp."""

    def __init__(self, topic: str, cls: type) -> None:
        self.by_stamp: dict[int, object] = {}
        self.lock = threading.Lock()
        self.sub = rospy.Subscriber(topic, cls, self._cb, queue_size=200)

    def _cb(self, msg) -> None:
        if isinstance(msg, (TargetState, People)):
            data = state_dict(msg) if isinstance(msg, TargetState) else people_dict(msg)
            stamp = data["stamp_ns"]
        else:
            data, stamp = msg, msg.header.stamp.to_nsec()
        with self.lock:
            self.by_stamp[stamp] = data

    def snapshot(self) -> dict[int, object]:
        with self.lock:
            return dict(self.by_stamp)

    def close(self) -> None:
        self.sub.unregister()


@pytest.fixture
def recorders():
    recs = {
        "state": JsonRecorder(f"{NODE}/target_state", TargetState),
        "people": JsonRecorder(f"{NODE}/people", People),
        "cmd": JsonRecorder(f"{NODE}/cmd_stamped", TwistStamped),
    }
    yield recs
    for r in recs.values():
        r.close()


def start_node(ros, *args: str) -> None:
    ros.rosrun("people_and_distance", "person_following", "people_and_distance", *args)

    def subscribed() -> bool:
        _, subs, _ = rosgraph.Master("/pytest").getSystemState()
        return any(
            topic == "/camera/image_raw/compressed" and NODE in nodes for topic, nodes in subs
        )

    wait_for(subscribed, 40)


def play(ros, bag: Path, recs: dict) -> None:
    """``bag`` stepped through the node, each frame once it answered the one before."""
    cmds = recs["cmd"]

    def answered(stamp_ns: int) -> bool:
        with cmds.lock:
            return stamp_ns in cmds.by_stamp

    play_stepped(bag, ros.env, answered)
    time.sleep(1.0)  # its last messages on the other topics


def person_of(box: list, truth: dict) -> dict | None:
    return best_match(box, truth["people"], MATCH_IOU)


def check_frames(truths: dict, recs: dict, from_stamp_ns: int = 0) -> dict:
    """Assert every processed frame from ``from_stamp_ns`` on; return counts."""
    states, people, cmds = (recs[k].snapshot() for k in ("state", "people", "cmd"))
    counts = {"processed": 0, "locked": 0, "on_target": 0, "steered": 0, "people_missing": 0}
    target_ids = set()
    for stamp, state in sorted(states.items()):
        if stamp < from_stamp_ns or stamp not in truths:
            continue
        truth = truths[stamp]
        counts["processed"] += 1
        cmd = cmds.get(stamp)
        gt = next(p for p in truth["people"] if p["target"])
        if state["state"] != "locked":
            # Not following: no motion, except a slow search turn in place.
            if cmd is not None:
                assert cmd.twist.linear.x == 0.0, (stamp, state)
            continue
        counts["locked"] += 1
        target_ids.add(state["id"])
        if stamp not in people:
            # ~people is published with queue_size 1 (the newest matters): on a loaded
            # machine one can be overtaken before it is sent. Bounded below.
            counts["people_missing"] += 1
            continue
        tracks = people[stamp].get("people", [])
        followed = next((t for t in tracks if t.get("track_id") == state["id"]), None)
        assert followed is not None, (stamp, state, tracks)
        who = person_of(followed["box"], truth)
        assert who is not None and who["target"], (
            f"frame {truth['frame']}: following {who and who['name']}, not the target"
        )
        counts["on_target"] += 1
        if cmd is not None and gt.get("box_tlwh"):
            x, _, w, _ = gt["box_tlwh"]
            offset_px = 320.0 - (x + w / 2.0)  # left positive, as angular.z
            turn = cmd.twist.angular.z
            if abs(offset_px) > STEER_MIN_OFFSET_PX:
                assert turn * offset_px >= 0.0, (truth["frame"], offset_px, turn)
                counts["steered"] += turn != 0.0
    print(f"counts {counts}, target ids {target_ids}")  # shown with -s
    assert len(target_ids) <= 1, f"the target's id changed: {target_ids}"
    assert counts["people_missing"] <= 0.05 * max(counts["locked"], 1), counts
    return counts


def test_crossing_in_front_follows_the_target_throughout(ros, recorders):
    bag = BAGS / "crossing_front.bag"
    truths = truth_by_stamp(bag)
    start_node(ros)
    play(ros, bag, recorders)
    counts = check_frames(truths, recorders)
    # The node answered the frames and followed her in most of them.
    assert counts["processed"] > 0.9 * len(truths), counts
    assert counts["on_target"] > 0.5 * counts["processed"], counts


def test_auto_lock_keeps_the_target_when_a_distractor_takes_the_middle(ros, recorders):
    bag = BAGS / "distractor_middle.bag"
    truths = truth_by_stamp(bag)
    start_node(ros)
    play(ros, bag, recorders)
    counts = check_frames(truths, recorders)
    assert counts["on_target"] > 0.5 * counts["processed"], counts
    # From 3 s on she is in the left region and the distractor in the middle: the robot
    # keeps turning left toward her.
    assert counts["steered"] > 0, counts


def test_operator_select_beats_a_distractor_in_the_middle(ros, recorders):
    bag = BAGS / "distractor_middle.bag"
    truths = truth_by_stamp(bag)
    # Auto-lock would take the woman in the middle (the documented default); here the
    # operator chooses, so auto-lock is held off for the whole bag.
    start_node(ros, "_lock_time_s:=1000")
    select = rospy.Publisher(f"{NODE}/select", Int32, queue_size=1, latch=True)
    player = ros.spawn("rosbag_play", ["rosbag", "play", "--quiet", "-r", str(RATE), str(bag)])

    def target_track() -> tuple[int, int] | None:
        for stamp, msg in sorted(recorders["people"].snapshot().items()):
            for person in msg["people"]:
                who = stamp in truths and person_of(person["box"], truths[stamp])
                if who and who["target"] and "track_id" in person:
                    return stamp, person["track_id"]
        return None

    stamp, track_id = wait_for(target_track, 60)
    select.publish(Int32(data=track_id))
    assert player.wait(120) == 0, ros.log("rosbag_play")
    time.sleep(1.0)
    select.unregister()
    locked = wait_for(
        lambda: min(
            (s for s, st in recorders["state"].snapshot().items() if st["state"] == "locked"),
            default=None,
        ),
        5,
    )
    counts = check_frames(truths, recorders, from_stamp_ns=stamp)
    assert counts["on_target"] > 0.5 * counts["processed"], counts
    # She stands in the left region: the robot turns left toward her, not at the distractor.
    assert counts["steered"] > 0, counts
    assert locked >= stamp


def _side_by_side(a: list | None, b: list | None) -> bool:
    """Two boxes (tlwh) share image columns: one may hide the other."""
    return bool(a and b) and a[0] < b[0] + b[2] and b[0] < a[0] + a[2]


def test_a_look_alike_crossing_in_front_and_behind_is_never_followed(ros, recorders):
    """bags/lookalike.bag: her twin, in the same clothes, crosses in front of her and then
    passes behind her. Not one processed frame follows the twin (check_frames), and each
    time the twin clears her the robot follows her again within 1 s."""
    bag = BAGS / "lookalike.bag"
    truths = truth_by_stamp(bag)
    start_node(ros)
    play(ros, bag, recorders)
    counts = check_frames(truths, recorders)
    assert counts["on_target"] > 0.5 * counts["processed"], counts
    clear_at = []
    was_hidden = False
    for stamp, truth in sorted(truths.items()):
        gt = next(p for p in truth["people"] if p["target"])
        twin = next(p for p in truth["people"] if not p["target"])
        hidden = _side_by_side(gt["box_tlwh"], twin["box_tlwh"])
        if was_hidden and not hidden:
            clear_at.append(stamp)
        was_hidden = hidden
    assert len(clear_at) == 2, clear_at  # once in front of her, once behind
    locked = sorted(s for s, st in recorders["state"].snapshot().items() if st["state"] == "locked")
    for stamp in clear_at:
        back = next((s for s in locked if s >= stamp), None)
        assert back is not None and back - stamp <= 1_000_000_000, (stamp, back)

"""/diagnostics from the real nodes: navbot's link goes WARN when the board is pulled and OK
when it is back; people_and_distance's frames go WARN on bad frames and its e-stop on /estop."""

from __future__ import annotations

import time

import pytest
import rospy
from conftest import wait_for
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rostools import MegaSim, Recorder
from std_msgs.msg import Bool
from test_people_and_distance import bad_frames, frame_with_person_at, image_msg
from test_ros_interfaces import start_follower

pytestmark = pytest.mark.ros


def latest(diag: Recorder, name: str, since_s: float = 0.0) -> DiagnosticStatus | None:
    found = None
    for msg in diag.since(since_s):
        for status in msg.status:
            if status.name == name:
                found = status
    return found


def wait_level(diag: Recorder, name: str, level: int, since_s: float, timeout_s: float = 15.0):
    def reached():
        status = latest(diag, name, since_s)
        return status if status is not None and status.level == level else None

    return wait_for(reached, timeout_s)


def test_navbot_link_warns_when_the_board_is_pulled_and_is_ok_when_back(ros):
    diag = Recorder("/diagnostics", DiagnosticArray)
    link = ros.tmp / "ttyMEGA"
    sim = MegaSim(ros, "mega_sim", link)
    ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    name = "navbot: serial link"
    try:
        ok = wait_level(diag, name, DiagnosticStatus.OK, 0.0, 20)
        print("linked:", ok.message, {v.key: v.value for v in ok.values})
        assert latest(diag, "navbot: commands") is not None
        sim.kill(ros)
        pulled = time.monotonic()
        warn = wait_level(diag, name, DiagnosticStatus.WARN, pulled)
        print(f"pulled -> WARN in {time.monotonic() - pulled:.1f} s: {warn.message}")
        assert str(link) in warn.message
        MegaSim(ros, "mega_sim_2", link)
        back = time.monotonic()
        wait_level(diag, name, DiagnosticStatus.OK, back, 20)
        print(f"back -> OK in {time.monotonic() - back:.1f} s")
    finally:
        diag.close()


def test_follower_frames_warn_on_bad_frames_and_estop_warns(ros):
    diag = Recorder("/diagnostics", DiagnosticArray)
    estop = rospy.Publisher("/estop", Bool, queue_size=1, latch=True)
    raw = start_follower(ros)
    frames, stop = "people_and_distance: frames", "people_and_distance: e-stop"
    try:
        for _ in range(5):
            raw.publish(image_msg(frame_with_person_at(320), rospy.Time.now()))
            time.sleep(0.2)
        ok = wait_level(diag, frames, DiagnosticStatus.OK, 0.0)
        values = {v.key: v.value for v in ok.values}
        print("frames OK:", ok.message, values)
        assert float(values["rate Hz"]) > 0 and float(values["detector ms (mean)"]) > 0
        t0 = time.monotonic()
        for msg in bad_frames():  # each alone: the node keeps only the newest frame
            raw.publish(msg)
            time.sleep(0.3)
            raw.publish(image_msg(frame_with_person_at(320), rospy.Time.now()))
            time.sleep(0.3)
        warn = wait_level(diag, frames, DiagnosticStatus.WARN, t0)
        assert "bad" in warn.message
        assert latest(diag, stop).level == DiagnosticStatus.OK
        t1 = time.monotonic()
        estop.publish(Bool(data=True))
        assert "emergency stop" in wait_level(diag, stop, DiagnosticStatus.WARN, t1).message
        estop.publish(Bool(data=False))
        wait_level(diag, stop, DiagnosticStatus.OK, time.monotonic())
    finally:
        diag.close()
        estop.unregister()
        raw.unregister()

"""Two real hosts: network namespaces "robot" and "station" joined by a veth pair.

"robot" (10.77.0.1) runs roscore, the camera node on a video of bags/walk.bag (the
camera's stand-in), navbot and the simulated Mega; "station" (10.77.0.2) runs
people_and_distance. Every process runs in its namespace with its own ROS_IP; the
test process (whose rospy lives in the root namespace) only reads mega_sim's stdout,
the true simulated wheel state, and the nodes' logs. The link is cut with
``ip link set ... down``, as Wi-Fi drops; there is no netem here.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import ROOT, wait_for
from person_following.testing import twohosts
from person_following.testing.starved import unless_starved
from person_following.testing.twohosts import Host, NetnsError, TwoHosts
from rostools import MegaSim

pytestmark = pytest.mark.ros

STOP_WITHIN_S = 0.5  # the bound, from the cut to both wheels stopped
# The wheels coast from 0.35 m/s to below STOPPED_MPS in ~0.25 s once zero is sent, so
# the 0.5 s leave navbot's command timeout 0.15 s, not its 0.25 s default (README).
CMD_TIMEOUT_S = 0.15
STOPPED_MPS = 0.03  # |wheel speed| below this is stopped (the PID's rest jitter is ~0.01)
MOVING_MPS = 0.1
TURNING_MPS = 0.05  # one wheel minus the other (m/s) when turning (full turn: 0.11)
STARTUP_S = 120.0  # model load of the follower on a loaded 2-core machine
STAMP_TOPIC = "/people_and_distance/cmd_stamped"  # the frame stamps the follower answered


class Rig:
    def __init__(self, hosts: TwoHosts, tmp: Path) -> None:
        self.hosts = hosts
        uri = twohosts.master_uri()
        self.robot = Host(twohosts.ROBOT_NS, twohosts.ROBOT_IP, uri, tmp / "robot")
        self.station = Host(twohosts.STATION_NS, twohosts.STATION_IP, uri, tmp / "station")
        try:
            self.start(tmp)
        except BaseException:
            self.close()  # what started before the failure, before its namespace goes
            raise

    def start(self, tmp: Path) -> None:
        self.robot.start_master()
        video = twohosts.bag_to_video(ROOT / "bags" / "walk.bag", tmp / "walk.avi")
        link = tmp / "ttyMEGA"
        self.sim = MegaSim(self.robot, "mega_sim", link, prefix=tuple(self.robot.argv([])))
        self.navbot = self.robot.rosrun(
            "navbot",
            "navbot",
            "navbot",
            f"_port:={link}",
            f"_frame_stamp_topic:={STAMP_TOPIC}",
            f"_cmd_timeout_s:={CMD_TIMEOUT_S}",
        )
        self.camera = self.robot.rosrun("camera", "person_following", "camera", f"_device:={video}")
        self.follower = self.start_follower()

    def start_follower(self) -> subprocess.Popen:
        # The paper's region controller and policy: every frame gets Table 1's command, so
        # the wheels' direction says what the follower saw.
        return self.station.rosrun(
            "people_and_distance",
            "person_following",
            "people_and_distance",
            "_controller:=region",
            "_target_policy:=nearest",
            "_max_frame_delay_s:=0.3",
        )

    def wheels(self, since: float) -> list[tuple[float, float, float]]:
        """(arrival time, left m/s, right m/s) of mega_sim's status lines since ``since``."""
        return [
            (t, float(s["left"]["speed_mps"]), float(s["right"]["speed_mps"]))
            for t, s in self.sim.status_between(since, float("inf"))
        ]

    def moving(self) -> bool:
        recent = self.wheels(time.monotonic() - 0.2)
        return bool(recent) and all(max(abs(l_), abs(r)) > MOVING_MPS for _, l_, r in recent)

    def alive(self) -> None:
        for name, proc in (("navbot", self.navbot), ("camera", self.camera)):
            assert proc.poll() is None, f"{name} exited: {self.robot.log(name)[-2000:]}"

    def close(self) -> None:
        self.station.close()
        self.robot.close()


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    hosts = TwoHosts()
    try:
        hosts.create()
    except (NetnsError, OSError) as exc:
        print(f"two-machine tests skipped: {exc}")
        pytest.skip(f"cannot make network namespaces: {exc}")
    rig = None
    try:
        rig = Rig(hosts, tmp_path_factory.mktemp("two_hosts"))
        yield rig
    finally:
        if rig is not None:
            rig.close()
        hosts.close()
    assert not {twohosts.ROBOT_NS, twohosts.STATION_NS} & set(
        subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout.split()
    )


def first_stopped(rig: Rig, t_cut: float) -> float:
    """Seconds from ``t_cut`` until mega_sim reports both wheels stopped, at most
    STOP_WITHIN_S; the wheels must then stay stopped for the next second."""
    wait_for(lambda: rig.wheels(t_cut + 1.5), 5.0)
    samples = rig.wheels(t_cut)
    stop_at = next(
        (t for t, l_, r in samples if abs(l_) < STOPPED_MPS and abs(r) < STOPPED_MPS), None
    )
    assert stop_at is not None, f"wheels never stopped: {samples[:10]}"
    later = [(t, l_, r) for t, l_, r in samples if stop_at <= t <= stop_at + 1.0]
    moving = [(t - t_cut, l_, r) for t, l_, r in later if max(abs(l_), abs(r)) >= STOPPED_MPS]
    assert not moving, f"wheels moved again while the station was away: {moving[:5]}"
    stopped_s = stop_at - t_cut
    timeline = [(round(t - t_cut, 3), round(l_, 3), round(r, 3)) for t, l_, r in samples[:12]]
    with unless_starved(lambda: rig.sim.starved(t_cut, stop_at)):
        assert stopped_s <= STOP_WITHIN_S, f"stopped after {stopped_s:.3f} s: {timeline}"
    return stopped_s


def phases(samples: list[tuple[float, float, float]]) -> dict[str, int]:
    """Status lines with both wheels forward, turning left, turning right (on the spot)."""
    return {
        "forward": sum(l_ > MOVING_MPS and r > MOVING_MPS for _, l_, r in samples),
        # Table 1 turns in place: turning left, the left wheel goes backward.
        "left": sum(r - l_ > TURNING_MPS and l_ < -STOPPED_MPS for _, l_, r in samples),
        "right": sum(l_ - r > TURNING_MPS and r < -STOPPED_MPS for _, l_, r in samples),
    }


def test_wheels_follow_the_person_across_the_hosts(rig: Rig) -> None:
    wait_for(rig.moving, STARTUP_S, period_s=0.2)
    rig.alive()
    t0 = time.monotonic()
    # The 12 s walk: away, back, a step left, a step right. Up to three passes of it, as
    # a loaded machine answers fewer frames (and short turns may not reach full speed).
    seen: dict[str, int] = {}
    while time.monotonic() - t0 < 40.0:
        time.sleep(1.0)
        seen = phases(rig.wheels(t0))
        if seen["forward"] >= 40 and seen["left"] >= 3 and seen["right"] >= 3:
            break
    with unless_starved(lambda: rig.sim.starved(t0)):
        assert seen["forward"] >= 40 and seen["left"] >= 3 and seen["right"] >= 3, seen
    print(f"wheels across the hosts: {seen} status lines in {time.monotonic() - t0:.0f} s")
    log = rig.station.log("people_and_distance")
    assert "topic /camera/image_raw/compressed" in log and "Traceback" not in log


def test_link_down_stops_the_wheels_and_up_resumes_following(rig: Rig) -> None:
    wait_for(rig.moving, 30.0, period_s=0.05)
    t_cut = time.monotonic()
    rig.hosts.set_link(up=False)
    try:
        stopped_after_s = first_stopped(rig, t_cut)
        print(f"link down -> wheels stopped after {stopped_after_s:.3f} s")
        time.sleep(1.5)  # a longer outage: commands and frames pile up in TCP buffers
        t_still = time.monotonic() - 2.0
        assert all(max(abs(l_), abs(r)) < STOPPED_MPS for t, l_, r in rig.wheels(t_still + 1.0))
    finally:
        rig.hosts.set_link(up=True)
    t_up = time.monotonic()
    # No node restarted: the same processes follow again once fresh frames get through.
    wait_for(lambda: rig.wheels(t_up) and rig.moving(), 20.0, period_s=0.05)
    print(f"link up -> following again after {time.monotonic() - t_up:.2f} s")
    rig.alive()
    assert rig.follower.poll() is None
    for host, name in ((rig.station, "people_and_distance"), (rig.robot, "navbot")):
        assert "Traceback" not in host.log(name), host.log(name)[-3000:]


def publish(rig: Rig, name: str, topic: str, msg_type: str, msg: str) -> subprocess.Popen:
    """rostopic pub at 30 Hz in the robot namespace (``now`` substituted per message)."""
    return rig.robot.spawn(name, ["rostopic", "pub", "-s", "-r", "30", topic, msg_type, msg])


def test_station_killed_stops_the_wheels_and_old_commands_never_move_them(rig: Rig) -> None:
    wait_for(rig.moving, 30.0, period_s=0.05)
    t_cut = time.monotonic()
    os.killpg(rig.follower.pid, signal.SIGKILL)
    stopped_after_s = first_stopped(rig, t_cut)
    print(f"station SIGKILL -> wheels stopped after {stopped_after_s:.3f} s")
    rig.alive()
    # What a TCP buffer delivers after an outage: forward commands, answering frames
    # stamped 2 s ago. navbot judges the stamps on the robot's clock and never moves.
    forward = publish(rig, "cmd_vel", "/cmd_vel", "geometry_msgs/Twist", "{linear: {x: 0.3}}")
    old_s = time.time() - 2.0
    old = f"{{secs: {int(old_s)}, nsecs: {int(old_s % 1 * 1e9)}}}"
    stamps = publish(
        rig,
        "old_stamps",
        STAMP_TOPIC,
        "geometry_msgs/TwistStamped",
        f"{{header: {{stamp: {old}}}}}",
    )
    try:
        t_old = time.monotonic()
        wait_for(lambda: "/cmd_vel refused" in rig.robot.log("navbot"), 20.0)
        time.sleep(1.0)
        samples = rig.wheels(t_old)
        assert samples and all(max(abs(l_), abs(r)) < STOPPED_MPS for _, l_, r in samples)
        rig.robot.stop(stamps)
        # The same commands with answers to a frame of now do move them: the check above
        # could have failed.
        stamps = publish(
            rig, "new_stamps", STAMP_TOPIC, "geometry_msgs/TwistStamped", "{header: {stamp: now}}"
        )
        wait_for(lambda: rig.wheels(time.monotonic() - 0.3) and rig.moving(), 20.0)
    finally:
        rig.robot.stop(stamps)
        rig.robot.stop(forward)

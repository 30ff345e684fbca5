"""roscore restarts under a running chain; the chain comes back by itself.

This test runs its OWN roscore on its own free port, not the session's: the pytest
process's rospy registered with the session master once and cannot survive a master
restart, so everything here is observed from subprocesses (mega_sim's JSON wheel states,
the nodes' logs). Chain: ``rosbag play -l walk.bag`` -> people_and_distance -> /cmd_vel ->
navbot -> the real firmware in mega_sim (and, for the e-stop, the operator station).
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import time
from pathlib import Path

import pytest
from conftest import ROOT, RosEnv, free_port, wait_for
from robot_common.masterwatch import master_identity
from rostools import MegaSim

pytestmark = pytest.mark.ros

BAG = ROOT / "bags" / "walk.bag"
STOPPED_AFTER_LOSS_S = 1.0
"""The master watch polls every 0.5 s; navbot then sends zero within a loop pass."""
BACK_WITHIN_S = 10.0
OUTAGE_S = 3.0


def driven(status: dict) -> bool:
    return status["left"]["pwm"] > 0 or status["right"]["pwm"] > 0


def first_driven(sim: MegaSim, since_s: float) -> float | None:
    for t, s in list(sim.status):
        if t >= since_s and driven(s):
            return t
    return None


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (roslaunch starts rosmaster and rosout in their own
    sessions, so a process group does not reach them)."""
    out, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:
            children = Path(f"/proc/{parent}/task/{parent}/children").read_text().split()
        except OSError:
            continue
        out += [int(c) for c in children]
        todo += [int(c) for c in children]
    return out


def crash_master(env: RosEnv) -> None:
    """SIGKILL roscore, its rosmaster and its rosout: nothing gets to say goodbye."""
    for pid in [*descendants(env.master.pid), env.master.pid]:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    env.master.wait(5)
    uri = env.env["ROS_MASTER_URI"]
    wait_for(lambda: master_identity(uri, "/test") is None, 5.0)


def start_master(env: RosEnv, name: str) -> float:
    """roscore on env's port; returns when it answers (time.monotonic())."""
    env.master = env.spawn(name, ["roscore", "-p", str(env.port)])
    uri = env.env["ROS_MASTER_URI"]
    wait_for(lambda: master_identity(uri, "/test"), 20.0, 0.1)
    return time.monotonic()


def test_the_chain_holds_stopped_without_a_master_and_comes_back_by_itself(
    tmp_path: Path,
) -> None:
    env = RosEnv(tmp_path, export=False)  # the session's master stays this process's
    try:
        link = tmp_path / "ttyMEGA"
        sim = MegaSim(env, "mega_sim", link)
        navbot = env.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
        follower = env.rosrun("people_and_distance", "person_following", "people_and_distance")
        env.spawn("play_1", ["rosbag", "play", "-q", "-l", str(BAG)])
        t0 = time.monotonic()
        wait_for(lambda: first_driven(sim, t0), 60.0)  # the chain follows the bag
        first_identity = master_identity(env.env["ROS_MASTER_URI"], "/test")

        # roscore dies (its whole process group, as a crash or `kill` would).
        crash_master(env)
        lost_s = time.monotonic()
        time.sleep(OUTAGE_S)
        # The old bag player still feeds people_and_distance over the old connection, yet
        # the wheels are stopped, and every node is still up.
        outage = sim.status_between(lost_s + STOPPED_AFTER_LOSS_S, time.monotonic())
        assert len(outage) >= 20, "mega_sim status stopped flowing"
        assert not [s for _, s in outage if driven(s)], "wheels driven without a master"
        assert navbot.poll() is None and follower.poll() is None

        # A new roscore on the same port; a new bag player (the camera's stand-in).
        for name, proc in env.procs:
            if name == "play_1":
                env.stop(proc)
        new_s = start_master(env, "roscore_2")
        assert master_identity(env.env["ROS_MASTER_URI"], "/test") != first_identity
        env.spawn("play_2", ["rosbag", "play", "-q", "-l", str(BAG)])
        back_s = wait_for(lambda: first_driven(sim, new_s), BACK_WITHIN_S + 5.0) - new_s
        held = sim.status_between(lost_s + STOPPED_AFTER_LOSS_S, new_s + back_s - 0.01)
        print(
            f"roscore killed: wheels held stopped for {new_s - lost_s:.1f} s of outage "
            f"({len(held)} status lines, none driven); new master -> wheels following "
            f"the bag again in {back_s:.1f} s"
        )
        assert not [s for _, s in held if driven(s)]
        assert back_s <= BACK_WITHIN_S
        assert navbot.poll() is None and follower.poll() is None  # re-executed in place
        for name in ("navbot", "people_and_distance"):
            log = env.log(name)
            assert "is gone" in log and "new ROS master" in log, log[-2000:]
            assert "Traceback" not in log, log[-3000:]
    finally:
        for _, proc in reversed(env.procs):
            if proc.args[0] != "roscore":
                env.stop(proc)
        crash_master(env)  # reaches its rosmaster and rosout too


TOKEN = "restart-test-token"
ESTOP_HELD_S = 8.0
"""Longer than the chain takes to follow again after a new master (4.9 s measured)."""


async def _station_says(port: int, messages: list[dict]) -> dict:
    """Send ``messages`` to the operator station's control socket; its newest state."""
    from tornado.httpclient import HTTPRequest
    from tornado.iostream import StreamClosedError
    from tornado.websocket import websocket_connect

    base = f"127.0.0.1:{port}"
    conn = await websocket_connect(
        HTTPRequest(f"ws://{base}/ws/control", headers={"Origin": f"http://{base}"}),
        subprotocols=["operator", "token." + TOKEN],
    )

    async def read() -> dict:
        text = await conn.read_message()
        if text is None:  # closed: the station re-executed itself (a new master) meanwhile
            raise StreamClosedError()
        return json.loads(text)

    state = await read()  # sent on connect
    for msg in messages:
        conn.write_message(json.dumps(msg))
        # The station also pushes its state at a rate: only the state after the request's
        # "ok" (the station broadcasts it then) shows the request's effect.
        while (reply := await read())["type"] == "state":
            pass
        assert reply["type"] == "ok", reply
        while (reply := await read())["type"] != "state":
            pass
        state = reply
    conn.close()
    return state


def station_says(port: int, *messages: dict) -> dict | None:
    from tornado.httpclient import HTTPClientError
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    try:
        return asyncio.run(asyncio.wait_for(_station_says(port, list(messages)), 5.0))
    except (TimeoutError, OSError, HTTPClientError, StreamClosedError, WebSocketClosedError):
        return None  # not serving (yet): restarting


def test_an_engaged_estop_holds_through_a_roscore_restart(tmp_path: Path) -> None:
    env = RosEnv(tmp_path, export=False)  # the session's master stays this process's
    try:
        link = tmp_path / "ttyMEGA"
        sim = MegaSim(env, "mega_sim", link)
        env.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
        env.rosrun("people_and_distance", "person_following", "people_and_distance")
        port = free_port()
        station = ["operator_station", f"_port:={port}", f"_token:={TOKEN}"]
        env.rosrun("operator_station", "operator_station", *station)
        env.spawn("play_1", ["rosbag", "play", "-q", "-l", str(BAG)])
        t0 = time.monotonic()
        wait_for(lambda: first_driven(sim, t0), 60.0)
        state = wait_for(lambda: station_says(port, {"type": "estop"}), 20.0)
        assert state["estop"] is True
        engaged_s = time.monotonic()

        crash_master(env)
        for name, proc in env.procs:
            if name == "play_1":
                env.stop(proc)
        time.sleep(1.0)
        new_s = start_master(env, "roscore_2")
        env.spawn("play_2", ["rosbag", "play", "-q", "-l", str(BAG)])
        # The station comes back by itself on the new master, still engaged ...
        state = wait_for(lambda: station_says(port), 20.0)
        assert state["estop"] is True, state
        time.sleep(max(0.0, new_s + ESTOP_HELD_S - time.monotonic()))
        held = sim.status_between(engaged_s + STOPPED_AFTER_LOSS_S, time.monotonic())
        assert len(held) >= 20, "mega_sim status stopped flowing"
        assert not [s for _, s in held if driven(s)], "wheels driven while the e-stop was on"
        for name in ("navbot", "people_and_distance", "operator_station"):
            assert "new ROS master" in env.log(name), env.log(name)[-2000:]
        # ... and only the e-stop held the robot: released, the chain follows again.
        released_s = time.monotonic()
        state = station_says(port, {"type": "resume"}, {"type": "mode", "mode": "follow"})
        assert state is not None and state["estop"] is False
        resumed = wait_for(lambda: first_driven(sim, released_s), 20.0) - released_s
        print(
            f"e-stop engaged, roscore killed and restarted: wheels held for "
            f"{time.monotonic() - engaged_s - resumed:.1f} s; released -> following in "
            f"{resumed:.1f} s"
        )
        for name in ("navbot", "people_and_distance", "operator_station"):
            assert "Traceback" not in env.log(name), env.log(name)[-3000:]
    finally:
        for _, proc in reversed(env.procs):
            if proc.args[0] != "roscore":
                env.stop(proc)
        crash_master(env)

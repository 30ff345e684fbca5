"""navbot end to end: the real firmware in mega_sim, the real navbot node, a real roscore.

mega_sim prints ``READY <pty>`` and then one JSON status line per 50 ms with the *true*
simulated wheel state, which is what these tests judge the robot by (not the node's own
reports, which are checked against it).
"""

from __future__ import annotations

import itertools
import math
import os
import random
import select
import signal
import statistics
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial
from conftest import RosEnv, wait_for
from navbot import protocol
from person_following.testing.starved import unless_starved
from rostools import CmdVel, MegaSim, Recorder

pytestmark = pytest.mark.ros

TRACK_M = 0.215
LINEAR_MPS = 0.3
ANGULAR_RPS = 0.5
LEFT_MPS = LINEAR_MPS - ANGULAR_RPS * TRACK_M / 2
RIGHT_MPS = LINEAR_MPS + ANGULAR_RPS * TRACK_M / 2
STEADY_TOL = 0.05
STOP_WITHIN_S = 0.6
STATUS_PERIOD_S = 0.05


def wheel(status: dict, side: str) -> float:
    return float(status[side]["speed_mps"])


def within(value: float, target: float, tol: float = STEADY_TOL) -> bool:
    return abs(value - target) <= tol * abs(target)


def assert_steady(sim: MegaSim, speed: Recorder, odom: Recorder, window_s: float = 1.0) -> None:
    """Over ``window_s``: true wheel speeds, /speed and /odom all match the command.

    Judged by the median and by the share of samples within 5 % (at least 80 %), so one
    scheduler hiccup on a loaded 2-core machine does not fail the run, while a wrong speed,
    a wrong side or a stalled loop still does.
    """
    t0 = time.monotonic()
    time.sleep(window_s)
    samples = sim.since(t0)
    with unless_starved(lambda: sim.starved(t0)):
        assert len(samples) >= 0.6 * window_s / 0.05, "mega_sim status stopped flowing"
        for side, target in (("left", LEFT_MPS), ("right", RIGHT_MPS)):
            values = [wheel(s, side) for s in samples]
            share = sum(within(v, target) for v in values) / len(values)
            median = statistics.median(values)
            print(
                f"steady state {side}: median {median:.4f} m/s (want {target:.4f}, error "
                f"{abs(median - target) / target:.1%}), {share:.0%} of samples within 5 %"
            )
            assert within(median, target) and share >= 0.8, (side, values)
        reported = speed.since(t0)
        assert len(reported) >= 10, "navbot republished too little on /speed"
        assert within(statistics.median(m.vector.x for m in reported), LEFT_MPS)
        assert within(statistics.median(m.vector.y for m in reported), RIGHT_MPS)
        odoms = odom.since(t0)
        assert len(odoms) >= 10, "navbot published too little on /odom"
        assert within(statistics.median(m.twist.twist.linear.x for m in odoms), LINEAR_MPS)
        assert within(statistics.median(m.twist.twist.angular.z for m in odoms), ANGULAR_RPS)


def _first(sim: MegaSim, since_s: float, pred, timeout_s: float) -> float:
    """Seconds from ``since_s`` to the first status sample satisfying ``pred``."""

    def found() -> float | None:
        for t, s in list(sim.status):
            if t >= since_s and pred(s):
                return t - since_s
        return None

    return wait_for(found, timeout_s)


def wait_undriven(sim: MegaSim, since_s: float, timeout_s: float = 3.0) -> float:
    """Seconds from ``since_s`` until the firmware drives neither motor (pwm 0 on both)."""
    return _first(
        sim, since_s, lambda s: s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0, timeout_s
    )


def wait_stopped(sim: MegaSim, since_s: float, timeout_s: float = 3.0) -> float:
    """Seconds from ``since_s`` until both wheels are undriven and at rest (< 0.01 m/s)."""

    def at_rest(s: dict) -> bool:
        return all(s[w]["pwm"] == 0 and abs(wheel(s, w)) < 0.01 for w in ("left", "right"))

    return _first(sim, since_s, at_rest, timeout_s)


def moving(sim: MegaSim, since_s: float) -> bool:
    return any(
        s["left"]["pwm"] > 0 and wheel(s, "left") > 0.5 * LEFT_MPS for s in sim.since(since_s)
    )


@pytest.fixture
def rig(ros: RosEnv):
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry

    link = ros.tmp / "ttyMEGA"
    sim = MegaSim(ros, "mega_sim", link)
    navbot = ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    cmd = CmdVel()
    speed = Recorder("/speed", Vector3Stamped)
    odom = Recorder("/odom", Odometry)
    try:
        # Handshake and time sync done, speed flowing. navbot handshakes in ~60 ms; once in
        # a CI run this process's /speed subscription then heard nothing for 20 s.
        try:
            wait_for(lambda: speed.msgs, 10.0)
        except AssertionError:
            speed.resubscribe()
            wait_for(lambda: speed.msgs, 10.0)
        yield ros, sim, navbot, cmd, speed, odom
        # Clean shutdown is part of the contract: SIGINT -> zero Twist, tx-stop, exit 0.
        if navbot.poll() is None:
            os.killpg(navbot.pid, signal.SIGINT)
            assert navbot.wait(10.0) == 0, ros.log("navbot")[-4000:]
    finally:
        cmd.close()
        speed.sub.unregister()
        odom.sub.unregister()


def test_drive_stop_and_nan(rig) -> None:
    ros, sim, navbot, cmd, speed, odom = rig
    # 1. Drive: the true wheel speeds reach the command, and /speed and /odom say so.
    cmd.command = (LINEAR_MPS, ANGULAR_RPS)
    start = time.monotonic()
    wait_for(lambda: moving(sim, start), 5.0)
    time.sleep(1.5)  # settle
    assert_steady(sim, speed, odom)
    odom_before = odom.msgs[-1][1].pose.pose.position

    # 2. Stop publishing: navbot's ~cmd_timeout_s sends zero (the firmware's watchdog is
    # the second line behind it).
    cmd.command = None
    time.sleep(0.15)
    last_cmd_s = cmd.last_sent
    undriven_s = wait_undriven(sim, last_cmd_s)
    rest_s = wait_stopped(sim, last_cmd_s)
    first = next(s for t, s in list(sim.status) if t >= last_cmd_s + undriven_s - 1e-9)
    watchdog_sim_s = first["t_s"] - first["last_rx_t_s"]
    print(
        f"after the last /cmd_vel: motors undriven in {undriven_s * 1000:.0f} ms wall "
        f"(first status line showing it; {watchdog_sim_s * 1000:.0f} ms sim time after the "
        f"board's last received byte), wheels at rest in {rest_s * 1000:.0f} ms"
    )
    # The firmware watchdog (CMD_TIMEOUT_MS), in the board's own time.
    assert watchdog_sim_s <= STOP_WITHIN_S
    with unless_starved(lambda: sim.starved(last_cmd_s, last_cmd_s + rest_s)):
        # The same + relay + one 50 ms status period of sampling, in wall time.
        assert undriven_s <= STOP_WITHIN_S + STATUS_PERIOD_S
        # Coasting down from ~0.35 m/s afterwards is the motor's own time constant.
        assert rest_s <= STOP_WITHIN_S + 0.6
    assert math.hypot(odom_before.x, odom_before.y) > 0.3  # odometry integrated the drive

    # 3. NaN: refused by the node, which sends zero instead, long before the watchdog.
    cmd.command = (LINEAR_MPS, ANGULAR_RPS)
    start = time.monotonic()
    wait_for(lambda: moving(sim, start), 5.0)
    time.sleep(0.5)
    cmd.command = (math.nan, 0.0)
    nan_s = time.monotonic()
    nan_stop_s = wait_undriven(sim, nan_s)
    print(f"NaN twist: motors undriven after {nan_stop_s * 1000:.0f} ms")
    # Well before the firmware's watchdog: the node relayed a zero Twist instead.
    with unless_starved(lambda: sim.starved(nan_s, nan_s + nan_stop_s)):
        assert nan_stop_s < 0.35
    time.sleep(1.0)  # NaN keeps coming at 10 Hz: the wheels stay stopped
    later = sim.since(time.monotonic() - 0.8)
    assert later and all(s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0 for s in later)
    log = (ros.tmp / "navbot.log").read_text(errors="replace")
    assert log.count("NaN or inf refused") == 1, "one log line per NaN burst"

    # 4. Shutdown while driving (and while /cmd_vel keeps coming): zero Twist, tx-stop.
    cmd.command = (LINEAR_MPS, ANGULAR_RPS)
    start = time.monotonic()
    wait_for(lambda: moving(sim, start), 5.0)
    time.sleep(0.3)
    rx_before = sim.latest()["rx_bytes"]
    sigint_s = time.monotonic()
    os.killpg(navbot.pid, signal.SIGINT)
    assert navbot.wait(10.0) == 0
    shutdown_stop_s = wait_undriven(sim, sigint_s)
    print(f"navbot shutdown: motors undriven {shutdown_stop_s * 1000:.0f} ms after SIGINT")
    with unless_starved(lambda: sim.starved(sigint_s, sigint_s + shutdown_stop_s)):
        assert shutdown_stop_s < 0.35  # the zero Twist, not the firmware's watchdog
    time.sleep(0.2)
    # At least a zero Twist frame (8 + 48 bytes) and the 8-byte tx-stop reached the board.
    assert sim.latest()["rx_bytes"] - rx_before >= 64
    cmd.command = None


def test_reconnects_after_the_board_goes_away(rig) -> None:
    ros, sim, navbot, cmd, speed, odom = rig
    link = sim.link
    sim.kill(ros)
    cmd.command = (LINEAR_MPS, ANGULAR_RPS)  # commands while the board is gone go nowhere
    wait_for(lambda: "lost" in (ros.tmp / "navbot.log").read_text(errors="replace"), 5.0)
    time.sleep(1.5)
    assert navbot.poll() is None, "navbot must survive the port disappearing"
    sim2 = MegaSim(ros, "mega_sim_2", link)
    back = time.monotonic()
    wait_for(lambda: moving(sim2, back), 10.0)
    reconnect_s = time.monotonic() - back
    print(f"reconnected and driving {reconnect_s:.2f} s after mega_sim restarted")
    time.sleep(1.5)
    assert_steady(sim2, speed, odom)
    cmd.command = None
    log = (ros.tmp / "navbot.log").read_text(errors="replace")
    assert "Traceback" not in log


def broken_copy(good: bytes, rng: random.Random) -> bytes:
    """``good`` damaged one way or another, followed by a little noise."""
    broken = bytearray(good)
    kind = rng.randrange(4)
    if kind == 0:  # one payload byte changed: the checksum no longer matches
        broken[rng.randrange(7, len(broken) - 1)] ^= rng.randrange(1, 256)
    elif kind == 1:  # wrong checksum
        broken[-1] ^= rng.randrange(1, 256)
    elif kind == 2:  # wrong length checksum
        broken[4] ^= rng.randrange(1, 256)
    else:  # truncated
        del broken[rng.randrange(2, len(broken) - 1) :]
    return bytes(broken) + bytes(rng.randrange(256) for _ in range(rng.randrange(0, 40)))


def test_corrupted_frames_never_move_a_wheel(ros: RosEnv) -> None:
    """A second board with no navbot: the test is its host and writes garbage to it."""
    from geometry_msgs.msg import Twist

    sim = MegaSim(ros, "mega_sim_alone", ros.tmp / "ttyALONE")
    port = serial.Serial(sim.pty, 57600, timeout=0.05)
    rng = random.Random(1234)

    def twist_frame(linear: float, angular: float) -> bytes:
        import io

        msg = Twist()
        msg.linear.x, msg.angular.z = linear, angular
        buff = io.BytesIO()
        msg.serialize(buff)
        return protocol.encode_frame(101, buff.getvalue())  # config.h TOPIC_ID_CMD_VEL

    try:
        # Handshake, so that the firmware listens to cmd_vel at all (else this is vacuous).
        port.write(protocol.REQUEST_TOPICS_FRAME)
        parser = protocol.FrameParser()
        frames = wait_for(lambda: parser.feed(port.read(256)), 5.0)
        assert any(f.topic_id == protocol.TOPIC_TIME for f in frames)
        good = twist_frame(LINEAR_MPS, ANGULAR_RPS)

        # Positive control: a good frame does move the wheel.
        start = time.monotonic()
        port.write(good)
        wait_for(lambda: any(s["left"]["pwm"] > 0 for s in sim.since(start)), 3.0)
        wait_undriven(sim, time.monotonic(), 3.0)  # the watchdog

        # Garbage: random bytes and broken copies of the good frame, sent over 2 s. The
        # whole stream is checked with the shared acceptance rule (the vectors file's, which
        # the firmware's parser follows too) to hold no frame, and to let a good frame after
        # it through, so a chance-valid frame can never make this test flaky.
        while True:
            chunks = [broken_copy(good, rng) for _ in range(150)]
            garbage = b"".join(chunks)
            if not protocol.FrameParser().feed(garbage) and protocol.FrameParser().feed(
                garbage + good
            ) == [protocol.Frame(101, good[7:-1])]:
                break
        start = time.monotonic()
        for chunk in chunks:
            port.write(chunk)
            port.read(port.in_waiting)  # keep the board's output drained
            time.sleep(2.0 / len(chunks))
        time.sleep(0.3)
        during = sim.since(start)
        with unless_starved(lambda: sim.starved(start)):
            assert len(during) >= 30
        assert all(s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0 for s in during)

        # The parser recovered: a good frame still moves the wheel.
        start = time.monotonic()
        port.write(good)
        wait_for(lambda: any(s["left"]["pwm"] > 0 for s in sim.since(start)), 3.0)
    finally:
        port.close()


def test_bad_parameter_stops_the_node_with_its_name(ros: RosEnv) -> None:
    proc = ros.rosrun("navbot_bad", "navbot", "navbot", "_max_linear_mps:=-1", "__name:=navbot")
    assert proc.wait(20) == 1
    log = ros.log("navbot_bad")
    assert "~max_linear_mps" in log and "FATAL" in log and "Traceback" not in log


# --- faults injected into the running link ----------------------------------------------


def frames_in(buf: bytearray) -> Iterator[bytes]:
    """Complete frames (or single stray bytes) from the front of ``buf``, removed from it.

    Both ends here emit whole frames, so cutting at frame boundaries is exact; a partial
    frame stays in ``buf`` until the rest arrives.
    """
    while len(buf) >= 2:
        if buf[0] != protocol.SYNC_FLAG or buf[1] != protocol.PROTOCOL_VERSION:
            yield bytes(buf[:1])
            del buf[:1]
            continue
        if len(buf) < 4:
            return
        total = protocol.FRAME_OVERHEAD + (buf[2] | buf[3] << 8)
        if len(buf) < total:
            return
        yield bytes(buf[:total])
        del buf[:total]


class CorruptingProxy:
    """A pty between navbot and mega_sim that corrupts one byte of one frame.

    navbot opens ``link`` (a pty made here); the proxy relays to the simulated Mega's pty
    both ways and changes one byte of the first frame on ``topic_id`` travelling
    ``direction`` ("to_host" or "to_device"). ``link_up_s`` is when navbot's first byte
    arrived: the link coming up.
    """

    def __init__(self, sim: MegaSim, link: Path, direction: str, topic_id: int) -> None:
        self.direction, self.topic_id = direction, topic_id
        self.corrupted: bytes | None = None
        self.link_up_s: float | None = None
        self.master_fd, self.slave_fd = os.openpty()
        tty.setraw(self.slave_fd)
        link.unlink(missing_ok=True)
        link.symlink_to(os.ttyname(self.slave_fd))
        self.link = link
        self.device = serial.Serial(sim.pty, 57600, timeout=0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _maybe_corrupt(self, frame: bytes, direction: str) -> bytes:
        if self.corrupted is not None or direction != self.direction or len(frame) < 8:
            return frame
        if (frame[5] | frame[6] << 8) != self.topic_id:
            return frame
        broken = bytearray(frame)
        # A payload byte in the middle; the topic byte of an empty frame.
        broken[len(frame) // 2 if len(frame) > 8 else 5] ^= 0x01
        self.corrupted = frame
        return bytes(broken)

    def _run(self) -> None:
        to_host, to_device = bytearray(), bytearray()
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master_fd, self.device.fd], [], [], 0.02)
            if self.master_fd in ready:
                try:
                    data = os.read(self.master_fd, 4096)
                except OSError:  # EIO while navbot has the pty closed
                    data = b""
                if data and self.link_up_s is None:
                    self.link_up_s = time.monotonic()
                to_device += data
                for chunk in frames_in(to_device):
                    self.device.write(self._maybe_corrupt(chunk, "to_device"))
            if self.device.fd in ready:
                to_host += self.device.read(4096)
                for chunk in frames_in(to_host):
                    os.write(self.master_fd, self._maybe_corrupt(chunk, "to_host"))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.device.close()
        os.close(self.master_fd)
        os.close(self.slave_fd)
        self.link.unlink(missing_ok=True)


HANDSHAKE_FRAMES = [
    ("to_device", protocol.TOPIC_PUBLISHER, "navbot's topic request"),
    ("to_host", protocol.TOPIC_TIME, "the device's time request"),
    ("to_host", protocol.TOPIC_PUBLISHER, "the device's speed TopicInfo"),
    ("to_host", protocol.TOPIC_SUBSCRIBER, "the device's cmd_vel TopicInfo"),
    ("to_device", protocol.TOPIC_TIME, "navbot's time reply"),
]
ANSWER_WITHIN_S = 3.0


def test_one_corrupted_handshake_byte_never_leaves_the_robot_deaf(ros: RosEnv) -> None:
    """A corrupted handshake: each handshake frame in turn loses one byte; every time, the wheels
    answer a command within 3 s of the link coming up (and navbot said why it waited)."""
    sim = MegaSim(ros, "mega_sim", ros.tmp / "ttyMEGA")
    cmd = CmdVel()
    cmd.command = (LINEAR_MPS, ANGULAR_RPS)
    results = []
    try:
        for case, (direction, topic_id, what) in enumerate(HANDSHAKE_FRAMES):
            proxy = CorruptingProxy(sim, ros.tmp / "ttyPROXY", direction, topic_id)
            name = f"navbot_{case}"
            navbot = ros.rosrun(name, "navbot", "navbot", f"_port:={proxy.link}", "__name:=navbot")
            try:
                wait_for(lambda proxy=proxy: proxy.link_up_s, 20.0)
                up_s = proxy.link_up_s
                answered = _first(sim, up_s, lambda s: s["left"]["pwm"] > 0, 10.0)
                results.append((what, proxy.corrupted is not None, answered))
                print(f"corrupted one byte of {what}: wheels answered {answered:.2f} s after up")
                assert proxy.corrupted is not None, f"{what} never went through the proxy"
                assert answered <= ANSWER_WITHIN_S, (what, ros.log(name)[-2000:])
            finally:
                os.killpg(navbot.pid, signal.SIGINT)
                navbot.wait(10)
                proxy.close()
            wait_undriven(sim, time.monotonic(), 3.0)
            assert "Traceback" not in ros.log(name)
        log = ros.log("navbot_3")  # the lost cmd_vel TopicInfo: navbot said it waited
        assert "has not announced cmd_vel" in log, log[-2000:]
    finally:
        cmd.close()
    assert len(results) == len(HANDSHAKE_FRAMES)


class Burst:
    """Publishes /cmd_vel as fast as asked (1 kHz) from a thread; records what it sent."""

    def __init__(self, rate_hz: float) -> None:
        import rospy
        from geometry_msgs.msg import Twist

        self._twist_cls = Twist
        self.pub = rospy.Publisher("/cmd_vel", Twist, queue_size=1)
        self.period_s = 1.0 / rate_hz
        wait_for(lambda: self.pub.get_num_connections() > 0, 10.0)

    def run(self, linear_mps: float, angular_rps: float, seconds: float, nan_every: int = 0):
        """Publish for ``seconds``; returns (messages sent, time of the last one)."""
        msg = self._twist_cls()
        msg.linear.x, msg.angular.z = linear_mps, angular_rps
        nan = self._twist_cls()
        nan.linear.x = math.nan
        count, start = 0, time.monotonic()
        next_s = start
        while time.monotonic() - start < seconds:
            self.pub.publish(nan if nan_every and count % nan_every == 1 else msg)
            count += 1
            next_s += self.period_s
            delay = next_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return count, time.monotonic()


def test_a_command_burst_never_queues_and_stale_commands_stop(rig) -> None:
    """A command burst: 1 kHz for 3 s, then silence: the PWM is cut within 0.6 s of the last
    message; 1 kHz again, then a reverse command: it reaches the wheels within 0.2 s."""
    ros, sim, navbot, cmd, speed, odom = rig
    burst = Burst(1000.0)
    # 1. 1 kHz forward, then silence.
    start = time.monotonic()
    sent, last_s = burst.run(LINEAR_MPS, ANGULAR_RPS, 3.0)
    rate_hz = sent / (last_s - start)
    assert moving(sim, start)
    cut_s = wait_undriven(sim, last_s, 3.0)
    # 2. 1 kHz forward again, then reverse.
    burst.run(LINEAR_MPS, 0.0, 3.0)
    reverse_start = time.monotonic()
    burst.run(-LINEAR_MPS, 0.0, 0.5)
    reverse_s = _first(
        sim,
        reverse_start,
        lambda s: all(s[w]["dir"] == 0 and s[w]["pwm"] > 0 for w in ("left", "right")),
        3.0,
    )
    time.sleep(0.8)
    gaps = [b - a for a, b in itertools.pairwise(t for t, _ in list(speed.msgs))]
    print(
        f"/cmd_vel burst at {rate_hz:.0f} Hz for 3 s: PWM cut {cut_s * 1000:.0f} ms after the "
        f"last message; reverse reached the wheels in {reverse_s * 1000:.0f} ms; "
        f"longest /speed gap {max(gaps) * 1000:.0f} ms"
    )

    def starved() -> str | None:
        if rate_hz < 400:
            return f"the host let this test publish at {rate_hz:.0f} Hz only"
        return sim.starved(start)

    with unless_starved(starved):
        assert rate_hz >= 400, "the burst was too slow to have queued on the old navbot"
        assert cut_s <= STOP_WITHIN_S + STATUS_PERIOD_S
        assert reverse_s <= 0.2 + STATUS_PERIOD_S
        assert max(gaps) < 1.0, "the link choked: /speed stopped flowing (4 s before the fix)"
    # 3. NaN and finite alternating at 1 kHz: one NaN line, not hundreds.
    burst.run(LINEAR_MPS, 0.0, 2.0, nan_every=2)
    time.sleep(0.3)
    log = ros.log("navbot")
    assert log.count("NaN or inf refused") <= 1, log[-2000:]
    assert "Write timeout" not in log and "Traceback" not in log

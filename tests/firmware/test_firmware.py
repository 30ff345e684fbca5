"""The real navbot firmware ELF, run in simavr (arduino/build/mega_sim) behind a pty.

No ROS here: the test speaks rosserial itself through ``navbot.protocol`` and pyserial, and
reads the harness's JSON status lines (true wheel speed, PWM, DIR) to see what the motors do.
Times are simulation seconds from the harness, so the watchdog spec (stop within 600 ms of
the last command) holds however fast ``--fast`` runs on this machine.
"""

from __future__ import annotations

import json
import os
import random
import signal
import struct
import subprocess
import threading
import time
from collections import deque
from pathlib import Path

import pytest
import serial
from navbot import protocol
from navbot.protocol import Frame, FrameParser, decode_topic_info, encode_frame, encode_time

pytestmark = pytest.mark.firmware

ROOT = Path(__file__).resolve().parents[2]
ARDUINO = ROOT / "arduino"
SIM = ARDUINO / "build" / "mega_sim"
ELF = ARDUINO / "build" / "navbot.elf"
CONFIG_H = ARDUINO / "navbot" / "config.h"


def config_value(name: str) -> str:
    """A #define of the firmware's config.h, as text (no constant retyped here)."""
    for line in CONFIG_H.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0] == "#define" and parts[1] == name:
            return parts[2].strip('"').rstrip("ULf")
    raise KeyError(name)


TOPIC_SPEED = int(config_value("TOPIC_ID_SPEED"))
TOPIC_CMD_VEL = int(config_value("TOPIC_ID_CMD_VEL"))
WHEEL_OFFSET_M = float(config_value("WHEEL_OFFSET_M"))
BAUD = int(config_value("SERIAL_BAUD"))
STOP_SPEC_S = 0.6  # the robot's safety spec: stopped within 600 ms of the last command
SPEED_TOLERANCE = 0.05
CMD_PERIOD_S = 0.05  # cmd_vel rate of the test host, in sim time (20 Hz, as a real host)


def twist(linear_x: float, angular_z: float) -> bytes:
    """geometry_msgs/Twist payload: 6 little-endian float64."""
    return struct.pack("<6d", linear_x, 0.0, 0.0, 0.0, 0.0, angular_z)


def decode_vector3_stamped(payload: bytes) -> tuple[int, int, int, str, float, float, float]:
    """(seq, sec, nsec, frame_id, x, y, z) of a geometry_msgs/Vector3Stamped payload."""
    seq, sec, nsec, n = struct.unpack_from("<IIII", payload)
    frame_id = payload[16 : 16 + n].decode()
    x, y, z = struct.unpack_from("<3d", payload, 16 + n)
    assert len(payload) == 16 + n + 24
    return seq, sec, nsec, frame_id, x, y, z


class Sim:
    """One mega_sim process: its pty opened with pyserial, its status lines collected."""

    def __init__(self, *extra: str, status_hz: int = 200) -> None:
        self.proc = subprocess.Popen(
            [str(SIM), "--elf", str(ELF), "--fast", "--status-hz", str(status_hz), *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.pty = self._wait_ready()
        self.status: deque[dict] = deque(maxlen=20000)
        self.frames: deque[Frame] = deque(maxlen=5000)
        self._stop = threading.Event()
        self.port = serial.Serial(self.pty, BAUD, timeout=0.02)
        self._threads = [
            threading.Thread(target=self._read_status, daemon=True),
            threading.Thread(target=self._read_serial, daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _wait_ready(self) -> str:
        deadline = time.monotonic() + 15
        assert self.proc.stdout is not None
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            if line.startswith("READY "):
                return line.split(None, 1)[1].strip()
            assert line.startswith("Loaded"), f"unexpected line before READY: {line!r}"
        raise AssertionError(f"mega_sim never printed READY: {self.proc.stderr.read()}")

    def _read_status(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.status.append(json.loads(line))

    def _read_serial(self) -> None:
        parser = FrameParser()
        while not self._stop.is_set():
            try:
                data = self.port.read(256)
            except (serial.SerialException, OSError, TypeError):
                return
            self.frames.extend(parser.feed(data))

    def send(self, data: bytes) -> None:
        self.port.write(data)
        self.port.flush()

    def now_s(self) -> float:
        """Latest simulation time seen on the status lines."""
        return self.status[-1]["t_s"] if self.status else 0.0

    def wait(self, pred, timeout_s: float = 10.0):  # noqa: ANN201 - returns pred's value
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = pred()
            if value:
                return value
            time.sleep(0.01)
        last = self.status[-1] if self.status else {}
        raise AssertionError(
            f"condition not met within {timeout_s} s: sim t={self.now_s():.3f}, "
            f"rx_bytes={last.get('rx_bytes')}, tx_bytes={last.get('tx_bytes')}, "
            f"{len(self.frames)} frames read, reader alive={self._threads[1].is_alive()}"
        )

    def wait_sim(self, seconds: float) -> None:
        """Let ``seconds`` of simulated time pass."""
        until = self.now_s() + seconds
        self.wait(lambda: self.now_s() >= until, timeout_s=10 + 5 * seconds)

    def frames_on(self, topic: int) -> list[Frame]:
        return [f for f in list(self.frames) if f.topic_id == topic]

    def connect(self) -> None:
        """Handshake and one time reply, as a rosserial host does (it, too, asks again).

        The strict single-request case is test_handshake_announces_time_request_and_both_topics.
        """
        for attempt in range(3):
            self.send(protocol.REQUEST_TOPICS_FRAME)
            try:
                self.wait(lambda: self.frames_on(protocol.TOPIC_SUBSCRIBER), timeout_s=3.0)
                break
            except AssertionError:
                if attempt == 2:
                    raise
        # The firmware has the reply no earlier than this (a status line's time may lag it).
        self.synced_s = self.now_s()
        self.send(encode_frame(protocol.TOPIC_TIME, encode_time(1_700_000_000, 0)))
        self.wait(lambda: self.frames_on(TOPIC_SPEED))

    def drive(self, linear_x: float, angular_z: float, sim_seconds: float) -> float:
        """Send cmd_vel every CMD_PERIOD_S of sim time for ``sim_seconds``; return the end time.

        Paced by the simulation's clock, not the wall clock: --fast runs several times real
        time, and a wall-clock rate would turn into gaps near the firmware's watchdog.
        """
        frame = encode_frame(TOPIC_CMD_VEL, twist(linear_x, angular_z))
        until = self.now_s() + sim_seconds
        deadline = time.monotonic() + 10 + 5 * sim_seconds
        last_sent = -1.0
        while self.now_s() < until:
            assert time.monotonic() < deadline, "simulation stalled"
            if self.now_s() - last_sent >= CMD_PERIOD_S:
                last_sent = self.now_s()
                self.send(frame)
            time.sleep(0.002)
        return self.now_s()

    def status_since(self, t_s: float) -> list[dict]:
        return [s for s in list(self.status) if s["t_s"] >= t_s]

    def close(self) -> int:
        self._stop.set()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for t in self._threads:
            t.join(2)
        self.port.close()
        return self.proc.returncode


@pytest.fixture(scope="module")
def built() -> None:
    # Quick when current; the setup script has normally built it already.
    subprocess.run(["make", "-s", "-C", str(ARDUINO), "all"], check=True)


@pytest.fixture
def sim(built: None):  # noqa: ANN201
    s = Sim()
    try:
        yield s
    finally:
        assert s.close() == 0, s.proc.stderr.read() if s.proc.stderr else ""


def test_make_test_passes() -> None:
    result = subprocess.run(
        ["make", "-s", "-C", str(ARDUINO), "test"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert " 0 failed" in result.stdout


def test_handshake_announces_time_request_and_both_topics(sim: Sim) -> None:
    from geometry_msgs.msg import Twist, Vector3Stamped

    sim.wait_sim(0.2)
    assert list(sim.frames) == [], "the device must stay silent until the host asks"
    sim.send(protocol.REQUEST_TOPICS_FRAME)
    sim.wait(lambda: sim.frames_on(protocol.TOPIC_SUBSCRIBER))
    topics = [f.topic_id for f in sim.frames]
    assert topics[:4] == [
        protocol.TOPIC_TIME,
        protocol.TOPIC_PUBLISHER,
        protocol.TOPIC_PUBLISHER,
        protocol.TOPIC_SUBSCRIBER,
    ]
    pubs = [decode_topic_info(f.payload) for f in sim.frames_on(protocol.TOPIC_PUBLISHER)]
    # speed, then the bring-up diagnostic wheel_diag (std_msgs/Int32MultiArray).
    pub, diag = pubs
    assert (diag.topic_id, diag.topic_name, diag.message_type) == (
        int(config_value("TOPIC_ID_WHEEL_DIAG")),
        "wheel_diag",
        "std_msgs/Int32MultiArray",
    )
    (sub,) = [decode_topic_info(f.payload) for f in sim.frames_on(protocol.TOPIC_SUBSCRIBER)]
    assert (pub.topic_id, pub.topic_name, pub.message_type, pub.md5sum) == (
        TOPIC_SPEED,
        "speed",
        "geometry_msgs/Vector3Stamped",
        Vector3Stamped._md5sum,
    )
    assert (sub.topic_id, sub.topic_name, sub.message_type, sub.md5sum) == (
        TOPIC_CMD_VEL,
        "cmd_vel",
        "geometry_msgs/Twist",
        Twist._md5sum,
    )
    assert sub.buffer_size == int(config_value("WIRE_MAX_PAYLOAD"))
    # No speed before the host's clock is known; then stamped with it at ~20 Hz.
    sim.wait_sim(0.3)
    assert not sim.frames_on(TOPIC_SPEED)
    sim.send(encode_frame(protocol.TOPIC_TIME, encode_time(1_700_000_000, 0)))
    sim.wait(lambda: len(sim.frames_on(TOPIC_SPEED)) >= 21)
    speeds = [decode_vector3_stamped(f.payload) for f in sim.frames_on(TOPIC_SPEED)]
    stamps = [sec + nsec * 1e-9 for _, sec, nsec, *_ in speeds]
    # The stamps run on the synced clock (sim time), so the rate is exact, load or not.
    rate_hz = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert 19 <= rate_hz <= 21, rate_hz
    # Stamped from the host's time (plus the device's half-round-trip estimate, which
    # this deliberately late reply inflates), increasing with every message.
    assert 1_700_000_000 <= stamps[0] < 1_700_000_000 + 5
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    seq, sec, nsec, frame_id, x, y, z = speeds[-1]
    assert frame_id == "base_link" and x == 0.0 and y == 0.0
    assert z == pytest.approx(0.010, abs=0.002)  # control loop period, s
    assert [s[0] for s in speeds] == list(range(speeds[0][0], seq + 1))


def test_twist_reaches_commanded_speed_then_watchdog_stops(sim: Sim) -> None:
    sim.connect()
    linear_x, angular_z = 0.4, 0.5
    want = {
        "left": linear_x - angular_z * WHEEL_OFFSET_M,
        "right": linear_x + angular_z * WHEEL_OFFSET_M,
    }
    end = sim.drive(linear_x, angular_z, sim_seconds=3.0)
    steady = [s for s in sim.status_since(end - 1.0) if s["t_s"] <= end]
    assert len(steady) > 50
    for wheel, target in want.items():
        speeds = [s[wheel]["speed_mps"] for s in steady]
        mean = sum(speeds) / len(speeds)
        worst = max(abs(v - target) for v in speeds)
        print(f"{wheel}: target {target:.4f} m/s, mean {mean:.4f}, worst error {worst:.4f}")
        assert abs(mean - target) <= SPEED_TOLERANCE * target, (wheel, mean, target)
        assert worst <= SPEED_TOLERANCE * target, (wheel, worst, target)
        assert all(s[wheel]["dir"] == 1 for s in steady)
    # The published speeds (encoder measurement) agree with the model's truth.
    published = [decode_vector3_stamped(f.payload) for f in sim.frames_on(TOPIC_SPEED)][-10:]
    for _, _, _, _, x, y, _ in published:
        assert x == pytest.approx(want["left"], rel=0.1)
        assert y == pytest.approx(want["right"], rel=0.1)

    # Commands stop: the firmware must cut the motors on its own.
    sim.wait(
        lambda: any(s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0 for s in sim.status_since(end))
    )
    last_cmd_s = sim.status[-1]["last_rx_t_s"]
    stopped = next(
        s for s in sim.status_since(last_cmd_s) if s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0
    )
    stop_after_s = stopped["t_s"] - last_cmd_s
    print(f"PWM 0 on both wheels {stop_after_s * 1000:.0f} ms after the last cmd_vel byte")
    assert stop_after_s <= STOP_SPEC_S
    # ...and not early: the watchdog is CMD_TIMEOUT_MS, commands came every ~50 ms.
    assert stop_after_s >= float(config_value("CMD_TIMEOUT_MS")) / 1000 - 0.05
    sim.wait_sim(0.5)
    assert all(
        s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0 for s in sim.status_since(stopped["t_s"])
    )


def corrupted_frames(rng: random.Random) -> list[bytes]:
    """Frames that must never move a motor (framing or message level rejects)."""
    good = encode_frame(TOPIC_CMD_VEL, twist(0.5, 0.0))
    bad_checksum = good[:-1] + bytes([good[-1] ^ 0x5A])
    bad_len_checksum = good[:4] + bytes([good[4] ^ 1]) + good[5:]
    flipped = bytearray(good)
    flipped[10] ^= 0x40
    return [
        bad_checksum,
        bad_len_checksum,
        bytes(flipped),
        good[:30],  # truncated
        encode_frame(TOPIC_CMD_VEL, twist(0.5, 0.0)[:40]),  # wrong length for a Twist
        encode_frame(TOPIC_CMD_VEL, twist(0.5, 0.0) + bytes(16)),  # 64 bytes: still wrong
        encode_frame(TOPIC_CMD_VEL + 1, twist(0.5, 0.0)),  # unknown topic
        encode_frame(TOPIC_SPEED, twist(0.5, 0.0)),  # the device's own publisher id
        encode_frame(TOPIC_CMD_VEL, twist(float("nan"), 0.0)),
        encode_frame(TOPIC_CMD_VEL, twist(0.5, float("inf"))),
        encode_frame(TOPIC_CMD_VEL, struct.pack("<6d", 1e300, 0, 0, 0, 0, 0)),  # inf as float
        bytes([0xFF, 0xFE, 0x00, 0x02, 0xFD]) + bytes(rng.randrange(256) for _ in range(60)),
        bytes(rng.randrange(256) for _ in range(rng.randrange(1, 120))),
    ]


def test_garbage_and_corrupted_frames_never_move_the_motors(sim: Sim) -> None:
    sim.connect()  # a connected device: valid cmd_vel would be obeyed
    rng = random.Random(20240601)
    sim.wait_sim(0.05)
    start = sim.now_s()
    sent = sim.status[-1]["rx_bytes"]
    while sim.now_s() < start + 2.0:
        batch = corrupted_frames(rng)
        rng.shuffle(batch)
        for data in batch:
            sim.send(data)
            sent += len(data)
        # Pace to the 57600-baud line: a backlog would still be arriving after the check.
        sim.wait(lambda sent=sent: sim.status[-1]["rx_bytes"] >= sent)
    sim.wait_sim(0.1)
    window = sim.status_since(start)
    assert len(window) > 100
    assert sent - window[0]["rx_bytes"] > 5000  # the garbage really reached the UART
    moved = [s for s in window if s["left"]["pwm"] or s["right"]["pwm"]]
    assert not moved, moved[:3]
    assert all(s["left"]["ticks"] == 0 and s["right"]["ticks"] == 0 for s in window)
    # The device survived it: a valid command still drives it (the parser resynced).
    sim.drive(0.3, 0.0, sim_seconds=0.5)
    assert sim.status[-1]["left"]["pwm"] > 0 and sim.status[-1]["right"]["pwm"] > 0


def test_nan_twist_and_tx_stop_stop_at_once(sim: Sim) -> None:
    sim.connect()
    sim.drive(0.3, 0.0, sim_seconds=0.5)
    assert sim.status[-1]["left"]["pwm"] > 0
    sim.send(encode_frame(TOPIC_CMD_VEL, twist(float("nan"), 0.0)))
    sim.wait(lambda: sim.status[-1]["left"]["pwm"] == 0 and sim.status[-1]["right"]["pwm"] == 0)
    assert sim.now_s() - sim.status[-1]["last_rx_t_s"] < 0.1  # not the watchdog

    sim.drive(0.3, 0.0, sim_seconds=0.3)
    assert sim.status[-1]["right"]["pwm"] > 0
    sim.send(protocol.TX_STOP_FRAME)
    sim.wait(lambda: sim.status[-1]["left"]["pwm"] == 0 and sim.status[-1]["right"]["pwm"] == 0)
    assert sim.now_s() - sim.status[-1]["last_rx_t_s"] < 0.1
    # Unsynced now: commands are ignored until a new handshake.
    sim.drive(0.3, 0.0, sim_seconds=0.3)
    assert all(s["left"]["pwm"] == 0 for s in sim.status_since(sim.now_s() - 0.25))
    sim.connect()
    sim.drive(0.3, 0.0, sim_seconds=0.3)
    assert sim.status[-1]["left"]["pwm"] > 0


MAX_LINEAR_MPS = float(config_value("MAX_LINEAR_MPS"))
MAX_ANGULAR_RADPS = float(config_value("MAX_ANGULAR_RADPS"))
MAX_WHEEL_SPEED_MPS = float(config_value("MAX_WHEEL_SPEED_MPS"))
CORRUPT_FACTOR = float(config_value("TWIST_CORRUPT_FACTOR"))


def implausible_twists() -> list[bytes]:
    """Twists that passed the checksum but are corruption: finite, far beyond the limits."""
    far_linear = CORRUPT_FACTOR * MAX_LINEAR_MPS * 1.05
    far_angular = CORRUPT_FACTOR * MAX_ANGULAR_RADPS * 1.05
    return [
        encode_frame(TOPIC_CMD_VEL, struct.pack("<6d", *values))
        for values in (
            (1e30, 0, 0, 0, 0, 0),
            (-6.9e20, 0, 0, 0, 0, 0.1),
            (far_linear, 0, 0, 0, 0, 0),
            (0.3, 0, 0, 0, 0, -far_angular),
            (0.3, far_linear, 0, 0, 0, 0),  # a component a diff drive ignores
            (0.3, 0, 0, far_angular, 0, 0),
            (7.9e91, 0, 0, 0, 0, 0),  # beyond float range: inf on the AVR
        )
    ]


def send_cycle(sim: Sim, frames: list[bytes], sim_seconds: float) -> float:
    """Send ``frames`` in turn, one every CMD_PERIOD_S of sim time; return the end time."""
    until = sim.now_s() + sim_seconds
    deadline = time.monotonic() + 10 + 5 * sim_seconds
    last_sent, i = -1.0, 0
    while sim.now_s() < until:
        assert time.monotonic() < deadline, "simulation stalled"
        if sim.now_s() - last_sent >= CMD_PERIOD_S:
            last_sent = sim.now_s()
            sim.send(frames[i % len(frames)])
            i += 1
        time.sleep(0.002)
    return sim.now_s()


def test_far_beyond_limit_twists_are_corruption_never_motion(sim: Sim) -> None:
    """A Twist far beyond the limits is corruption that passed the checksum: it is dropped,
    stops the motors, and never refreshes the watchdog. The limits themselves still clamp."""
    sim.connect()
    # 1. Only corrupt Twists: no wheel ever moves.
    start = sim.now_s()
    send_cycle(sim, implausible_twists(), sim_seconds=1.0)
    window = sim.status_since(start)
    assert len(window) > 100
    assert all(s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0 for s in window)

    # 2. Driving, then only corrupt ones: stopped at once, not after the watchdog's CMD_TIMEOUT_MS.
    sim.drive(0.3, 0.0, sim_seconds=0.5)
    assert sim.status[-1]["left"]["pwm"] > 0
    start = sim.now_s()
    send_cycle(sim, implausible_twists(), sim_seconds=1.0)
    driven = [s for s in sim.status_since(start) if s["left"]["pwm"] or s["right"]["pwm"]]
    assert not driven or driven[-1]["t_s"] - start < 0.1, driven[-1]

    # 3. Good commands, over-limit ones that only clamp (the paper's 2 m/s, 4 rad/s) and
    # corrupt ones mixed: the wheels stay within their limit all along.
    mixed = [
        encode_frame(TOPIC_CMD_VEL, twist(0.3, 0.0)),
        encode_frame(TOPIC_CMD_VEL, twist(2.0, 0.0)),
        encode_frame(TOPIC_CMD_VEL, twist(0.0, 4.0)),
        *implausible_twists(),
    ]
    start = sim.now_s()
    send_cycle(sim, mixed * 3, sim_seconds=2.0)
    window = sim.status_since(start)
    fastest = max(abs(s[w]["speed_mps"]) for s in window for w in ("left", "right"))
    print(f"mixed good, clamped and corrupt Twists: fastest wheel {fastest:.3f} m/s")
    assert fastest <= MAX_WHEEL_SPEED_MPS * (1 + SPEED_TOLERANCE)
    assert any(s["left"]["pwm"] > 0 for s in window)  # the good and clamped ones did drive


def test_reverse_command_turns_both_wheels_backwards(sim: Sim) -> None:
    sim.connect()
    end = sim.drive(-0.3, 0.0, sim_seconds=1.5)
    last = [s for s in sim.status_since(end - 0.3) if s["t_s"] <= end]
    for wheel in ("left", "right"):
        assert all(s[wheel]["dir"] == 0 for s in last)
        mean = sum(s[wheel]["speed_mps"] for s in last) / len(last)
        assert mean == pytest.approx(-0.3, rel=SPEED_TOLERANCE)
        assert last[-1][wheel]["ticks"] < 0


def test_two_instances_and_the_launcher(built: None, tmp_path: Path) -> None:
    link = tmp_path / "mega"
    launcher = subprocess.Popen(
        ["python", "-m", "navbot.mega_sim", "--link", str(link), "--fast", "--status-hz", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    other = Sim()
    try:
        assert launcher.stdout is not None
        line = ""
        while not line.startswith("READY"):
            line = launcher.stdout.readline()
            assert line, launcher.stderr.read() if launcher.stderr else ""
        pty = line.split()[1]
        assert os.readlink(link) == pty != other.pty
        # Both answer their own host.
        with serial.Serial(str(link), BAUD, timeout=0.05) as port:
            port.write(protocol.REQUEST_TOPICS_FRAME)
            parser, frames = FrameParser(), []
            deadline = time.monotonic() + 10
            while len(frames) < 4 and time.monotonic() < deadline:
                frames += parser.feed(port.read(256))
        # Time request, speed and wheel_diag publishers, cmd_vel subscriber.
        assert [f.topic_id for f in frames[:4]] == [10, 0, 0, 1]
        other.connect()
    finally:
        other.close()
        launcher.send_signal(signal.SIGTERM)  # execv: the signal reaches the harness itself
        assert launcher.wait(10) == 0
    assert not link.exists() and not link.is_symlink()


def test_launcher_names_make_when_the_build_is_missing(tmp_path: Path) -> None:
    result = subprocess.run(
        ["python", "-m", "navbot.mega_sim", "--elf", str(tmp_path / "none.elf")],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "make -C" in lines[0] and "none.elf" in lines[0]


def test_time_requests_repeat_and_a_silent_host_stops_the_motors(sim: Sim) -> None:
    period_s = float(config_value("TIME_SYNC_PERIOD_MS")) / 1000
    host_timeout_s = float(config_value("HOST_TIMEOUT_MS")) / 1000
    sim.connect()  # the one and only time reply
    requests_before = len(sim.frames_on(protocol.TOPIC_TIME))
    wall_start = time.monotonic()
    t0 = sim.now_s()
    # cmd_vel keeps coming, but the host never answers a time request again.
    sim.drive(0.2, 0.0, sim_seconds=host_timeout_s + 0.3)
    print(f"{sim.now_s() - t0:.1f} s simulated in {time.monotonic() - wall_start:.1f} s wall")
    requests = len(sim.frames_on(protocol.TOPIC_TIME)) - requests_before
    assert requests == int(host_timeout_s // period_s)
    # The watchdog counts from the reply, which the simulation (several times real time) may
    # have had up to ~0.1 s before t0, once the first speed message came back.
    driving = [
        s for s in sim.status_since(t0 + 1.0) if s["t_s"] < sim.synced_s + host_timeout_s - 0.1
    ]
    assert driving and all(s["left"]["pwm"] > 0 for s in driving)
    after = sim.status_since(t0 + host_timeout_s + 0.1)
    assert after and all(s["left"]["pwm"] == 0 and s["right"]["pwm"] == 0 for s in after)
    # Unsynced: no more speed messages until the host handshakes again.
    published = len(sim.frames_on(TOPIC_SPEED))
    sim.wait_sim(0.3)
    assert len(sim.frames_on(TOPIC_SPEED)) == published

"""Two real hosts on one machine: network namespaces "robot" and "station" joined by a veth.

Used by the two-machine test and benchmark (no rospy). Needs root (``ip netns``).
Every address exists only inside the two namespaces; ``close()`` deletes both (and
with them the veth pair), also after a failure half-way through ``create()``.
Each host runs its processes through ``ip netns exec`` with its own ROS_IP and the
robot's ROS_MASTER_URI, as two real computers would.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

from person_following.io.bagio import read_frames
from person_following.io.source import write_video
from person_following.testing.rosproc import RosEnv

ROBOT_NS, STATION_NS = "robot", "station"
ROBOT_IP, STATION_IP = "10.77.0.1", "10.77.0.2"
PREFIX_LEN = 24
VETH = "veth0"
"""The veth end's name inside each namespace (the pair never exists outside them)."""
MASTER_PORT = 11311
"""The master's usual port: inside the robot namespace nothing else holds it."""


class NetnsError(RuntimeError):
    """The namespaces or the link cannot be made or changed; the message says why."""


def run(*argv: str, timeout_s: float = 20.0) -> None:
    """Runs a set-up command (ip, iptables, sysctl); NetnsError with its stderr if it fails."""
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s)
    if done.returncode != 0:
        raise NetnsError(f"{' '.join(argv)}: {done.stderr.strip() or done.returncode}")


def _ip(*args: str) -> None:
    run("ip", *args, timeout_s=10.0)


def claim(names: tuple[str, ...]) -> None:
    """NetnsError unless this is root and none of ``names`` exists: a run never takes over
    (or later deletes) a namespace it did not make."""
    if os.geteuid() != 0:
        raise NetnsError("network namespaces need root (ip netns add)")
    existing = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    if existing.returncode != 0:
        raise NetnsError(f"ip netns list: {existing.stderr.strip()}")
    taken = {line.split()[0] for line in existing.stdout.splitlines() if line.strip()}
    if taken & set(names):
        raise NetnsError(f"network namespaces {sorted(taken & set(names))} exist (another run?)")


class TwoHosts:
    """The namespaces and the veth link between them (a context manager)."""

    def __init__(self) -> None:
        self.made: list[str] = []

    def create(self) -> TwoHosts:
        claim((ROBOT_NS, STATION_NS))
        try:
            for ns in (ROBOT_NS, STATION_NS):
                _ip("netns", "add", ns)
                self.made.append(ns)
            # Made inside "robot" with its peer inside "station": never in the root namespace.
            peer = ("peer", "name", VETH, "netns", STATION_NS)
            _ip("-n", ROBOT_NS, "link", "add", VETH, "type", "veth", *peer)
            for ns, ip in ((ROBOT_NS, ROBOT_IP), (STATION_NS, STATION_IP)):
                _ip("-n", ns, "addr", "add", f"{ip}/{PREFIX_LEN}", "dev", VETH)
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "link", "set", VETH, "up")
        except NetnsError:
            self.close()
            raise
        return self

    def set_link(self, up: bool) -> None:
        """The robot's end of the link up or down (Wi-Fi back, Wi-Fi gone)."""
        _ip("-n", ROBOT_NS, "link", "set", VETH, "up" if up else "down")

    def close(self) -> None:
        # Deleting a namespace destroys the veth end inside it, and so its peer.
        for ns in reversed(self.made):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
        self.made = []

    def __enter__(self) -> TwoHosts:
        return self.create()

    def __exit__(self, *exc: object) -> None:
        self.close()


class Host(RosEnv):
    """One host's processes: started in its namespace with its ROS_IP, stopped like RosEnv's.

    No master of its own unless ``start_master()``; ``master_uri`` is the robot's.
    """

    def __init__(self, ns: str, ip: str, master_uri: str, tmp: Path) -> None:
        # Not RosEnv.__init__: that starts a master on this process's loopback.
        tmp.mkdir(parents=True, exist_ok=True)
        self.ns, self.ip, self.tmp = ns, ip, tmp
        self.port = MASTER_PORT
        self.env = dict(os.environ)
        self.env.update(
            ROS_MASTER_URI=master_uri,
            ROS_IP=ip,
            ROS_HOME=str(tmp / "ros_home"),
            ROS_LOG_DIR=str(tmp / "ros_log"),
            PYTHONUNBUFFERED="1",
        )
        self.env.pop("ROS_HOSTNAME", None)
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.master: subprocess.Popen | None = None

    def argv(self, argv: list[str]) -> list[str]:
        """``argv`` run inside this host's namespace."""
        return ["ip", "netns", "exec", self.ns, *argv]

    def spawn(self, name: str, argv: list[str], **kw: object) -> subprocess.Popen:
        return super().spawn(name, self.argv(argv), **kw)

    def start_master(self, timeout_s: float = 30.0) -> None:
        self.master = self.spawn("roscore", ["roscore", "-p", str(self.port)])
        probe = (
            "import sys, rosgraph\n"
            "m = rosgraph.Master('/probe')\n"
            "ok = rosgraph.is_master_online() and any("
            "'/rosout' in n for _, ns in m.getSystemState()[1] for n in ns)\n"
            "sys.exit(0 if ok else 1)\n"
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            done = subprocess.run(
                self.argv(["python3", "-c", probe]), env=self.env, capture_output=True
            )
            if done.returncode == 0:
                return
            time.sleep(0.3)
        raise NetnsError(f"roscore in {self.ns} did not come up: {self.log('roscore')[-500:]}")

    def stop_all(self) -> None:
        """Stop every process, the master last (no parameters to clean: the master goes)."""
        for _, proc in reversed(self.procs):
            self.stop(proc)
        self.procs = []

    def close(self) -> None:
        self.stop_all()


def master_uri() -> str:
    return f"http://{ROBOT_IP}:{MASTER_PORT}"


def bag_to_video(bag: Path, out: Path, fps: float = 15.0) -> Path:
    """The camera frames of ``bag`` as an MJPG AVI: the robot camera's stand-in."""
    return write_video((f.frame_bgr for f in read_frames(bag)), out, fps)

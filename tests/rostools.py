"""Test-side helpers shared by the ROS tests: the simulated Mega and topic recorders."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from collections import deque
from pathlib import Path

from person_following.io.bagio import read_frames
from person_following.testing.rosproc import RosEnv

CMD_RATE_HZ = 10.0
"""/cmd_vel rate of CmdVel, as a controller publishes."""


class MegaSim:
    """A rosrun'd mega_sim whose stdout is read here (READY line, then JSON status lines)."""

    def __init__(
        self, ros: RosEnv, name: str, link: Path, *extra: str, prefix: tuple[str, ...] = ()
    ) -> None:
        """``extra``: more mega_sim options (the wiring faults: ``--invert-motor left``...);
        ``prefix`` runs it under another command (``ip netns exec robot``)."""
        self.link = link
        self.status: deque[tuple[float, dict]] = deque(maxlen=4000)
        self.ready = threading.Event()
        self.pty = ""
        self.lines: deque[str] = deque(maxlen=200)
        self.proc = subprocess.Popen(
            [*prefix, "rosrun", "navbot", "mega_sim", "--link", str(link), *extra],
            env=ros.env,
            stdout=subprocess.PIPE,
            stderr=open(ros.tmp / f"{name}.log", "wb"),  # noqa: SIM115 - closed at exit
            start_new_session=True,
        )
        # Registered like RosEnv.spawn's processes, so the fixture stops it after the test.
        ros.procs.append((name, self.proc))
        threading.Thread(target=self._read, daemon=True).start()
        if not self.ready.wait(20.0):
            raise AssertionError(f"mega_sim gave no READY line: {list(self.lines)}")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            line = raw.decode(errors="replace").strip()
            self.lines.append(line)
            if line.startswith("READY"):
                self.pty = line.split(maxsplit=1)[1]
                self.ready.set()
            elif line.startswith("{"):
                try:
                    self.status.append((time.monotonic(), json.loads(line)))
                except json.JSONDecodeError:
                    continue

    def since(self, t0: float) -> list[dict]:
        return [s for t, s in list(self.status) if t >= t0]

    def status_between(self, t0: float, t1: float) -> list[tuple[float, dict]]:
        """(arrival time, status) with t0 <= arrival <= t1 (time.monotonic())."""
        return [(t, s) for t, s in list(self.status) if t0 <= t <= t1]

    def latest(self) -> dict | None:
        return self.status[-1][1] if self.status else None

    def kill(self, ros: RosEnv) -> None:
        """Pull the plug: the pty and the --link path vanish, as /dev/ttyACM0 does.

        SIGTERM rather than SIGKILL: a SIGKILLed sim leaves its symlink pointing at a pty
        number that another process (another test) may get next.
        """
        os.killpg(self.proc.pid, signal.SIGTERM)
        self.proc.wait(5)
        ros.procs = [(n, p) for n, p in ros.procs if p is not self.proc]


class CmdVel:
    """Publishes a Twist on /cmd_vel at 10 Hz while ``command`` is set."""

    def __init__(self) -> None:
        import rospy
        from geometry_msgs.msg import Twist

        self._twist_cls = Twist
        self.pub = rospy.Publisher("/cmd_vel", Twist, queue_size=1)
        self.command: tuple[float, float] | None = None
        self.last_sent = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(1.0 / CMD_RATE_HZ):
            command = self.command
            if command is not None:
                msg = self._twist_cls()
                msg.linear.x, msg.angular.z = command
                self.pub.publish(msg)
                self.last_sent = time.monotonic()

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.pub.unregister()


class Recorder:
    """Keeps (arrival time, msg) of a topic in the test process, bounded."""

    def __init__(self, topic: str, cls: type, maxlen: int = 2000) -> None:
        import rospy

        self.lock = threading.Lock()
        self.msgs: deque[tuple[float, object]] = deque(maxlen=maxlen)
        self.topic, self.cls = topic, cls
        self.sub = rospy.Subscriber(topic, cls, self._cb, queue_size=100)

    def resubscribe(self) -> None:
        """Subscribe afresh (the messages kept stay). Once in a CI run, a subscription made
        right after this process had unregistered one of the same topic heard nothing for
        20 s while navbot was publishing (its log had the handshake done); rospy connects
        a subscriber to publishers in a thread of its own, which a fresh one restarts."""
        import rospy

        self.sub.unregister()
        self.sub = rospy.Subscriber(self.topic, self.cls, self._cb, queue_size=100)

    def _cb(self, msg: object) -> None:
        with self.lock:
            self.msgs.append((time.monotonic(), msg))

    def since(self, t0: float) -> list:
        with self.lock:
            return [m for t, m in self.msgs if t >= t0]

    def take(self) -> list:
        """The messages received since the last take(), oldest first."""
        with self.lock:
            out = [m for _, m in self.msgs]
            self.msgs.clear()
        return out

    def close(self) -> None:
        self.sub.unregister()


def truth_by_stamp(bag: Path) -> dict[int, dict]:
    """A bag's /ground_truth JSON per camera frame, keyed by the frame's stamp (ns)."""
    return {f.stamp_ns: f.truth for f in read_frames(bag) if f.truth}

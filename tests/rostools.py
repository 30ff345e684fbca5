"""Test-side helpers shared by the ROS tests: the simulated Mega and topic recorders."""

from __future__ import annotations

import threading
import time
from collections import deque
from pathlib import Path

from person_following.io.bagio import read_frames
from person_following.testing.megasim import MegaSim

__all__ = ["CmdVel", "MegaSim", "Recorder", "truth_by_stamp"]

CMD_RATE_HZ = 10.0
"""/cmd_vel rate of CmdVel, as a controller publishes."""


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

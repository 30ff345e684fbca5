#!/usr/bin/env python3
"""`make demo`: replay a bag through the real nodes and show what the robot does.

A roscore on a free port; `rosrun person_following people_and_distance` on
the bag's camera topic; when the firmware is built, the simulated Mega
(`rosrun navbot mega_sim`) and `rosrun navbot navbot` drive simulated wheels
from /cmd_vel. `rosbag play` feeds the bag. Prints one line per processed
frame (the person, the command, the wheel speeds) and writes the annotated
frames as a video and a contact strip into results/demo/.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
from person_following.sim.rig import RigError, start_mega
from person_following.testing.rosproc import RosEnv, wait_for

ROOT = Path(__file__).resolve().parents[1]


MEGA_SIM = ROOT / "arduino/build/mega_sim"
STRIP_FRAMES = 8


class Watcher:
    """The demo's own rospy node: keeps the latest wheel speeds and collects frames."""

    def __init__(self) -> None:
        import rospy
        from geometry_msgs.msg import TwistStamped, Vector3Stamped
        from person_following.msg import TargetState
        from sensor_msgs.msg import Image

        self.lock = threading.Lock()
        self.speed: tuple[float, float] | None = None
        self.target_state = ""
        self.frames: list[np.ndarray] = []
        self.lines: list[str] = []
        self.cmds: dict = {}
        rospy.Subscriber("/speed", Vector3Stamped, self._speed, queue_size=10)
        rospy.Subscriber(
            "/people_and_distance/target_state", TargetState, self._state, queue_size=10
        )
        rospy.Subscriber(
            "/people_and_distance/cmd_stamped", TwistStamped, self._cmd, queue_size=100
        )
        self.annotated = rospy.Subscriber(
            "/people_and_distance/annotated", Image, self._image, queue_size=100, buff_size=1 << 25
        )

    def _speed(self, msg) -> None:  # noqa: ANN001
        with self.lock:
            self.speed = (msg.vector.x, msg.vector.y)

    def _state(self, msg) -> None:  # noqa: ANN001
        with self.lock:
            self.target_state = f"  target #{msg.target_id} {msg.state}"

    def _cmd(self, msg) -> None:  # noqa: ANN001
        with self.lock:
            self.cmds[msg.header.stamp.to_nsec()] = msg.twist

    def _image(self, msg) -> None:  # noqa: ANN001
        frame = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3).copy()
        with self.lock:
            cmd = self.cmds.pop(msg.header.stamp.to_nsec(), None)
            wheels = (
                f"wheels L {self.speed[0]:+.2f} R {self.speed[1]:+.2f} m/s"
                if self.speed
                else "wheels: (no navbot)"
            )
            state = self.target_state
            self.frames.append(frame)
        n = len(self.frames)
        what = f"v {cmd.linear.x:+.2f} m/s  w {cmd.angular.z:+.2f} rad/s" if cmd else ""
        extra = state
        line = f"frame {n:4d}  t={msg.header.stamp.to_sec():8.2f}  {what}  {wheels}{extra}"
        self.lines.append(line)
        print(line, flush=True)


def write_outputs(frames: list[np.ndarray], out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    video = out / "annotated.mp4"
    writer = cv2.VideoWriter(
        str(video), cv2.VideoWriter_fourcc(*"mp4v"), 15, (frames[0].shape[1], frames[0].shape[0])
    )
    if writer.isOpened():
        for f in frames:
            writer.write(f)
        writer.release()
        written.append(video)
    picks = np.linspace(0, len(frames) - 1, min(STRIP_FRAMES, len(frames))).astype(int)
    thumbs = [cv2.resize(frames[i], (320, 240)) for i in picks]
    rows = [
        np.hstack(thumbs[i : i + 4] + [np.zeros_like(thumbs[0])] * (4 - len(thumbs[i : i + 4])))
        for i in range(0, len(thumbs), 4)
    ]
    strip = out / "strip.png"
    cv2.imwrite(str(strip), np.vstack(rows))
    written.append(strip)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag", nargs="?", default=str(ROOT / "bags/demo.bag"))
    ap.add_argument("-o", "--output", default=str(ROOT / "results/demo"))
    ap.add_argument("--no-wheels", action="store_true", help="do not start the simulated Mega")
    ap.add_argument("--controller", default="", help="region | proportional (node default)")
    args = ap.parse_args(argv)
    bag = Path(args.bag)
    if not bag.is_file():
        print(f"error: no bag at {bag}", file=sys.stderr)
        return 2
    out = Path(args.output)
    ros = RosEnv(out / "ros")
    import rospy

    rospy.init_node("demo", disable_signals=True)
    try:
        wheels = MEGA_SIM.exists() and not args.no_wheels
        if wheels:
            link = start_mega(ros)
            ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
        node_args = ["_image_topic:=/camera/image_raw/compressed"]
        if args.controller:
            node_args.append(f"_controller:={args.controller}")
        ros.rosrun("people_and_distance", "person_following", "people_and_distance", *node_args)
        watcher = Watcher()
        wait_for(lambda: watcher.annotated.get_num_connections() > 0, 30)
        if wheels:
            wait_for(lambda: watcher.speed is not None, 20)
        print(
            f"replaying {bag.name} through /people_and_distance"
            + (" -> /cmd_vel -> /navbot -> simulated Mega" if wheels else ""),
            flush=True,
        )
        subprocess.run(["rosbag", "play", "--quiet", str(bag)], env=ros.env, check=True)
        time.sleep(1.0)  # the last frames' answers
        if not watcher.frames:
            print("error: the node answered no frame; see results/demo/ros/*.log", file=sys.stderr)
            return 1
        for path in write_outputs(watcher.frames, out):
            print(f"wrote {path}")
        (out / "frames.txt").write_text("\n".join(watcher.lines) + "\n")
        return 0
    except (AssertionError, RigError) as exc:  # a node did not come up in time
        print(f"error: {exc}; see the logs in {out / 'ros'}", file=sys.stderr)
        return 1
    finally:
        rospy.signal_shutdown("demo done")
        ros.close()


if __name__ == "__main__":
    raise SystemExit(main())

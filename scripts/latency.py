#!/usr/bin/env python3
"""End-to-end latency of people_and_distance under ROS: frame stamp -> the /cmd_vel answering it.

    source scripts/env.sh && python scripts/latency.py [FRAMES...] [--seconds 20] [_name:=value ...]

Starts its own roscore on a free port (ROS_HOME/ROS_LOG_DIR in a temp dir) and
`rosrun person_following people_and_distance` (node parameters pass through as
_name:=value), unless --attach is given, which uses the running master and node.
Then it publishes CompressedImage frames (a bag's, or image files') at --rate Hz
with header.stamp = now, as a camera driver does.

Pairing: for every frame it processes the node publishes /cmd_vel and, back to
back from the same thread, ~cmd_stamped (TwistStamped with the frame's stamp)
and ~target (PointStamped with the frame's stamp, when someone is followed).
Each stamped message is paired with the /cmd_vel that arrived nearest to it
(within PAIR_WINDOW_S); latency = that /cmd_vel's arrival - the frame's stamp,
on the same machine's clock. Frames the node dropped as stale have no answer, so this
is the latency of the frames that are answered; the drop count is reported
(from the node's shutdown log line) next to it.

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import bisect
import json
import re
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from person_following.testing.rosproc import RosEnv

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BAG = ROOT / "bags" / "walk.bag"
DEFAULT_PHOTO = Path("/usr/share/darknet/data/person.jpg")
TOPIC = "/camera/image_raw/compressed"
PAIR_WINDOW_S = 0.010  # the node publishes cmd and target within well under a millisecond
WARMUP_S = 2.0


def load_jpegs(paths: list[str]) -> list[bytes]:
    import cv2
    from person_following.tools.framesets import load_frames

    if not paths:
        if DEFAULT_BAG.is_file():
            paths = [str(DEFAULT_BAG)]
        else:
            # 640x480 with the photo's woman in the middle, as the ROS tests compose it.
            img = cv2.imread(str(DEFAULT_PHOTO))
            frame = np.zeros((480, 640, 3), np.uint8)
            frame[28:452] = np.roll(img, 320 - 229, axis=1)
            return [cv2.imencode(".jpg", frame)[1].tobytes()]
    out = []
    for f in load_frames(paths):
        if f.encoding:
            out.append(cv2.imencode(".jpg", f.decode())[1].tobytes())
        else:
            out.append(f.data)
    return out


def start_stack(node_args: list[str], tmp: Path) -> RosEnv:
    """roscore on a free port and the node, as a user starts them (rosrun)."""
    ros = RosEnv(tmp)
    ros.rosrun(
        "node", "person_following", "people_and_distance", f"_image_topic:={TOPIC}", *node_args
    )
    return ros


def measure(jpegs: list[bytes], seconds: float, rate_hz: float, node_ready_s: float) -> dict:
    import rospy
    from geometry_msgs.msg import PointStamped, Twist, TwistStamped
    from sensor_msgs.msg import CompressedImage

    rospy.init_node("latency_probe", anonymous=True, disable_signals=True)
    lock = threading.Lock()
    cmd_arrivals: list[float] = []
    targets: list[tuple[float, float]] = []  # (frame stamp, arrival), seconds
    stamped: list[tuple[float, float]] = []

    def on_cmd(_msg: Twist) -> None:
        now = rospy.Time.now().to_sec()
        with lock:
            cmd_arrivals.append(now)

    def on_target(msg: PointStamped) -> None:
        now = rospy.Time.now().to_sec()
        with lock:
            targets.append((msg.header.stamp.to_sec(), now))

    def on_stamped(msg: TwistStamped) -> None:
        now = rospy.Time.now().to_sec()
        with lock:
            stamped.append((msg.header.stamp.to_sec(), now))

    rospy.Subscriber("/cmd_vel", Twist, on_cmd, queue_size=100, tcp_nodelay=True)
    # ~cmd_stamped answers every frame; ~target only frames with someone followed.
    rospy.Subscriber(
        "/people_and_distance/cmd_stamped",
        TwistStamped,
        on_stamped,
        queue_size=100,
        tcp_nodelay=True,
    )
    rospy.Subscriber(
        "/people_and_distance/target", PointStamped, on_target, queue_size=100, tcp_nodelay=True
    )
    pub = rospy.Publisher(TOPIC, CompressedImage, queue_size=1, tcp_nodelay=True)
    deadline = time.monotonic() + node_ready_s
    while pub.get_num_connections() == 0:
        if time.monotonic() > deadline:
            raise SystemExit("latency: the node never subscribed to " + TOPIC)
        time.sleep(0.05)
    period_s = 1.0 / rate_hz
    start = time.monotonic()
    measure_from = None
    published = 0
    next_t = start
    i = 0
    while time.monotonic() - start < WARMUP_S + seconds:
        msg = CompressedImage(format="jpeg", data=jpegs[i % len(jpegs)])
        msg.header.stamp = rospy.Time.now()
        msg.header.frame_id = "camera"
        pub.publish(msg)
        i += 1
        if measure_from is None and time.monotonic() - start >= WARMUP_S:
            measure_from = msg.header.stamp.to_sec()
        elif measure_from is not None:
            published += 1
        next_t += period_s
        time.sleep(max(0.0, next_t - time.monotonic()))
    time.sleep(0.5)  # let the last answers arrive
    with lock:
        cmds = sorted(cmd_arrivals)
        source = stamped if stamped else targets
        answered = [(s, a) for s, a in source if measure_from is not None and s >= measure_from]
    latencies_ms = []
    for stamp, arrival in answered:
        k = bisect.bisect_left(cmds, arrival)
        near = [c for c in cmds[max(0, k - 1) : k + 1] if abs(c - arrival) <= PAIR_WINDOW_S]
        if near:
            cmd_t = min(near, key=lambda c: abs(c - arrival))
            latencies_ms.append((cmd_t - stamp) * 1e3)
    rospy.signal_shutdown("latency done")
    if not latencies_ms:
        raise SystemExit("latency: no frame was answered (no ~cmd_stamped, no ~target)")
    lat = np.asarray(latencies_ms)
    return {
        "latency_p50_ms": round(float(np.median(lat)), 2),
        "latency_p95_ms": round(float(np.percentile(lat, 95)), 2),
        "latency_max_ms": round(float(lat.max()), 2),
        "pairs": len(latencies_ms),
        "paired_on": "cmd_stamped" if stamped else "target",
        "published": published,
        "rate_hz": rate_hz,
        "seconds": seconds,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("frames", nargs="*", help="bag / images / directories (default: bags/walk.bag)")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=30.0, help="frames per second published (30)")
    ap.add_argument("--attach", action="store_true", help="use the running master and node")
    args = ap.parse_intermixed_args()
    node_args = [a for a in args.frames if ":=" in a]
    jpegs = load_jpegs([a for a in args.frames if ":=" not in a])
    with tempfile.TemporaryDirectory(prefix="latency-") as tmp:
        stack = None if args.attach else start_stack(node_args, Path(tmp))
        try:
            result = measure(jpegs, args.seconds, args.rate, node_ready_s=60.0)
        finally:
            if stack is not None:
                stack.close()
        if stack is not None:
            log = stack.log("node")
            m = re.search(r"stopped \((\d+) frames, (\d+) dropped, (\d+) bad\)", log)
            if m:
                result.update(node_frames=int(m[1]), node_dropped=int(m[2]), node_bad=int(m[3]))
            m = re.search(r"people_and_distance: topic [^,]+, ([^,]+),", log)
            if m:
                result["backend"] = m[1].strip()
    print(
        f"stamp -> /cmd_vel: median {result['latency_p50_ms']:.1f} ms, "
        f"p95 {result['latency_p95_ms']:.1f} ms, "
        f"max {result['latency_max_ms']:.1f} ms over {result['pairs']} answered of "
        f"{result['published']} frames at {args.rate:.0f} Hz"
        + (f"; node dropped {result['node_dropped']}" if "node_dropped" in result else "")
    )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

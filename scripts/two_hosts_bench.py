#!/usr/bin/env python3
"""Benchmark the two-machine set-up: image stream bytes/s and frame-to-command latency.

    sudo python scripts/two_hosts_bench.py --seconds 20      # (root: ip netns)

Two runs, each in fresh network namespaces "robot" (10.77.0.1) and "station"
(10.77.0.2) joined by a veth (person_following.testing.twohosts):

* **two hosts**: roscore, the camera node (a video of bags/walk.bag at 15 Hz, the
  default JPEG quality) and navbot on "robot"; people_and_distance on "station";
* **one host**: the same, with people_and_distance on "robot" too.

A probe node on the robot, beside navbot, subscribes to the camera topic (its bytes/s)
and to ``/people_and_distance/cmd_stamped``, the command navbot obeys: its latency is
arrival minus the frame's stamp, both on the robot's clock, so no clock sync is needed.
The veth's own byte counters give what crossed the link robot -> station. There is no
Mega here: navbot runs without a device (it still subscribes), so only ROS is timed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CMD_TOPIC = "/people_and_distance/cmd_stamped"
IMAGE_TOPIC = "/camera/image_raw/compressed"


def probe(seconds: float, out: Path) -> int:
    """Run as a rospy node (in the robot namespace): record for ``seconds``, write JSON."""
    import rospy
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import CompressedImage

    rospy.init_node("bench_probe")
    latencies_s: list[float] = []
    image_bytes: list[int] = []
    recording = [False]

    def on_cmd(msg: TwistStamped) -> None:
        if recording[0]:
            latencies_s.append((rospy.Time.now() - msg.header.stamp).to_sec())

    def on_image(msg: CompressedImage) -> None:
        if recording[0]:
            image_bytes.append(len(msg.data))

    rospy.Subscriber(CMD_TOPIC, TwistStamped, on_cmd, queue_size=100)
    rospy.Subscriber(IMAGE_TOPIC, CompressedImage, on_image, queue_size=100, buff_size=1 << 24)
    first = rospy.wait_for_message(CMD_TOPIC, TwistStamped, timeout=180.0)
    del first  # the follower is up (model loaded): start counting
    rospy.sleep(2.0)  # and warm
    tx0 = veth_tx_bytes()
    recording[0] = True
    t0 = time.monotonic()
    rospy.sleep(seconds)
    recording[0] = False
    elapsed_s = time.monotonic() - t0
    tx_bytes = veth_tx_bytes() - tx0
    out.write_text(
        json.dumps(
            {
                "elapsed_s": elapsed_s,
                "latencies_s": latencies_s,
                "image_bytes": image_bytes,
                "veth_tx_bytes": tx_bytes,
            }
        )
    )
    return 0


def veth_tx_bytes() -> int:
    """Bytes sent so far by this namespace's end of the link (the robot's: robot -> station)."""
    done = subprocess.run(
        ["ip", "-j", "-s", "link", "show", "veth0"],
        capture_output=True,
        text=True,
        check=True,
    )
    return int(json.loads(done.stdout)[0]["stats64"]["tx"]["bytes"])


def run(two_hosts: bool, seconds: float, tmp: Path) -> dict:
    from person_following.testing import twohosts
    from person_following.testing.twohosts import Host, TwoHosts

    with TwoHosts() as _hosts:
        uri = twohosts.master_uri()
        robot = Host(twohosts.ROBOT_NS, twohosts.ROBOT_IP, uri, tmp / "robot")
        station = (
            Host(twohosts.STATION_NS, twohosts.STATION_IP, uri, tmp / "station")
            if two_hosts
            else robot
        )
        try:
            robot.start_master()
            video = twohosts.bag_to_video(ROOT / "bags" / "walk.bag", tmp / "walk.avi")
            robot.rosrun("navbot", "navbot", "navbot", f"_port:={tmp / 'no_mega'}")
            robot.rosrun("camera", "person_following", "camera", f"_device:={video}")
            station.rosrun(
                "people_and_distance",
                "person_following",
                "people_and_distance",
                "_max_frame_delay_s:=0.3",
            )
            out = tmp / "probe.json"
            probe_proc = robot.spawn(
                "probe",
                [sys.executable, __file__, "--probe", "--seconds", str(seconds), "--out", str(out)],
            )
            if probe_proc.wait(seconds + 240) != 0:
                raise RuntimeError(f"probe failed: {robot.log('probe')[-2000:]}")
            data = json.loads(out.read_text())
        finally:
            station.close()
            robot.close()
    lat_ms = sorted(1000 * x for x in data["latencies_s"])
    frames = data["image_bytes"]
    return {
        "setup": "two hosts (veth)" if two_hosts else "one host",
        "image_fps": len(frames) / data["elapsed_s"],
        "image_kbytes_per_frame": statistics.mean(frames) / 1000 if frames else 0.0,
        "image_kbytes_per_s": sum(frames) / data["elapsed_s"] / 1000,
        "veth_tx_kbytes_per_s": data["veth_tx_bytes"] / data["elapsed_s"] / 1000,
        "commands": len(lat_ms),
        "latency_p50_ms": statistics.median(lat_ms) if lat_ms else float("nan"),
        "latency_p95_ms": lat_ms[int(0.95 * (len(lat_ms) - 1))] if lat_ms else float("nan"),
        "latency_max_ms": lat_ms[-1] if lat_ms else float("nan"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="recorded seconds per run (20)")
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.probe:
        return probe(args.seconds, args.out)
    rows = []
    for two_hosts in (True, False):
        with tempfile.TemporaryDirectory(prefix="two_hosts_bench_") as tmp:
            rows.append(run(two_hosts, args.seconds, Path(tmp)))
    load = Path("/proc/loadavg").read_text().split()[:3]
    print(f"# {args.seconds:g} s per run, load average {' '.join(load)}")
    print(
        "| setup | image fps | KB/frame | image KB/s | veth robot->station KB/s "
        "| commands | latency p50 / p95 / max (ms) |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        veth = f"{r['veth_tx_kbytes_per_s']:.0f}" if r["setup"].startswith("two") else "-"
        print(
            f"| {r['setup']} | {r['image_fps']:.1f} | {r['image_kbytes_per_frame']:.1f} "
            f"| {r['image_kbytes_per_s']:.0f} | {veth} | {r['commands']} "
            f"| {r['latency_p50_ms']:.1f} / {r['latency_p95_ms']:.1f} / "
            f"{r['latency_max_ms']:.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

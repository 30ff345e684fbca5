#!/usr/bin/env python3
"""What the operator page costs and how fresh its video is (a benchmark, not a test).

    source scripts/env.sh && python scripts/operator_bench.py [--seconds 10] [--rounds 2]
        [--screenshot docs/operator_page.jpg]

Starts a roscore on a free port, the simulated Mega and navbot, people_and_distance and
operator_station (all rosrun'd), and publishes bags/walk.bag's frames at --rate Hz with
header.stamp = now, as a camera driver does. Then, each phase for --seconds:

1. no client, and 2. five video clients (WebSocket clients in this process that ack each
   frame at once, as the page does after showing it), alternated --rounds times: the
   detector's frame rate (its ~cmd_stamped per second), the CPU time people_and_distance
   and operator_station spend per processed frame (psutil, so other load on the machine
   does not enter it), and bytes/s per client;
3. one headless chromium showing the page: frame stamp -> displayed in the browser
   (the page's own measurement, Date.now() at the image's onload), median and p95.

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil
from person_following.sim.rig import start_mega
from person_following.testing.rosproc import RosEnv, free_port, wait_for

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from latency import TOPIC, load_jpegs  # noqa: E402 - the frames latency.py publishes

TOKEN = "bench-token-0123456789abcdef"
CLIENTS = 5


class Camera:
    """Publishes the frames with current stamps; counts the detector's answers."""

    def __init__(self, jpegs: list[bytes], rate_hz: float) -> None:
        import rospy
        from geometry_msgs.msg import TwistStamped
        from sensor_msgs.msg import CompressedImage

        self._msg_cls = CompressedImage
        self.jpegs = jpegs
        self.period_s = 1.0 / rate_hz
        self.pub = rospy.Publisher(TOPIC, CompressedImage, queue_size=1, tcp_nodelay=True)
        self.answers: list[float] = []
        self._lock = threading.Lock()
        rospy.Subscriber(
            "/people_and_distance/cmd_stamped", TwistStamped, self._on_answer, queue_size=100
        )
        self._stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _on_answer(self, _msg: object) -> None:
        with self._lock:
            self.answers.append(time.monotonic())

    def _run(self) -> None:
        import rospy

        i = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            msg = self._msg_cls(format="jpeg", data=self.jpegs[i % len(self.jpegs)])
            msg.header.stamp = rospy.Time.now()
            self.pub.publish(msg)
            i += 1
            next_t += self.period_s
            time.sleep(max(0.0, next_t - time.monotonic()))

    def fps(self, t0: float, t1: float) -> float:
        with self._lock:
            n = sum(1 for t in self.answers if t0 <= t <= t1)
        return n / (t1 - t0)

    def stop(self) -> None:
        self._stop.set()


async def _viewer(port: int, seconds: float, counts: list[int], index: int) -> None:
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    origin = f"http://127.0.0.1:{port}"
    conn = await websocket_connect(
        HTTPRequest(f"ws://127.0.0.1:{port}/ws/video", headers={"Origin": origin}),
        subprotocols=["operator", "token." + TOKEN],
    )
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            msg = await asyncio.wait_for(
                conn.read_message(), timeout=max(0.1, end - time.monotonic())
            )
        except TimeoutError:
            break
        if msg is None:
            break
        counts[index] += len(msg)
        conn.write_message("ack")
    conn.close()


def five_viewers(port: int, seconds: float) -> list[int]:
    counts = [0] * CLIENTS

    async def run() -> None:
        await asyncio.gather(*(_viewer(port, seconds, counts, i) for i in range(CLIENTS)))

    asyncio.run(run())
    return counts


def cpu_s(proc) -> float:  # noqa: ANN001 - the rosrun Popen
    """CPU seconds (user + system) of a rosrun'd process and its children so far."""
    total = 0.0
    root = psutil.Process(proc.pid)
    for p in [root, *root.children(recursive=True)]:
        try:
            t = p.cpu_times()
        except psutil.Error:
            continue
        total += t.user + t.system
    return total


def save_screenshot(png: bytes, path: Path) -> None:
    """The page as PNG, or as a 960 px wide JPEG (small enough for docs/) for .jpg."""
    if path.suffix.lower() not in (".jpg", ".jpeg"):
        path.write_bytes(png)
        return
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    height = round(img.shape[0] * 960 / img.shape[1])
    img = cv2.resize(img, (960, height), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, 80])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--rate", type=float, default=30.0, help="camera frames per second (30)")
    ap.add_argument("--screenshot", type=Path, help="save the page as PNG here")
    args = ap.parse_args()
    jpegs = load_jpegs([])
    with tempfile.TemporaryDirectory(prefix="operator-bench-") as tmp:
        ros = RosEnv(Path(tmp))
        try:
            import rospy
            from operator_station.browser import headless_chromium, page_url

            link = start_mega(ros)
            ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
            node = ros.rosrun(
                "node", "person_following", "people_and_distance", f"_image_topic:={TOPIC}"
            )
            port = free_port()
            station = ros.rosrun(
                "operator_station",
                "operator_station",
                "operator_station",
                f"_port:={port}",
                f"_token:={TOKEN}",
            )
            wait_for(lambda: "serving on" in ros.log("operator_station"), 30)
            rospy.init_node("operator_bench", anonymous=True, disable_signals=True)
            cam = Camera(jpegs, args.rate)
            wait_for(lambda: cam.answers, 60)
            time.sleep(3.0)  # warm-up
            phases: dict[int, list[tuple[float, float, float]]] = {0: [], CLIENTS: []}
            counts: list[int] = []
            for _ in range(args.rounds):
                for clients in (0, CLIENTS):
                    cpu0 = (cpu_s(node), cpu_s(station))
                    t0 = time.monotonic()
                    with cam._lock:
                        n0 = len(cam.answers)
                    if clients:
                        counts += five_viewers(port, args.seconds)
                    else:
                        time.sleep(args.seconds)
                    t1 = time.monotonic()
                    with cam._lock:
                        frames = len(cam.answers) - n0
                    phases[clients].append(
                        (
                            frames / (t1 - t0),
                            1e3 * (cpu_s(node) - cpu0[0]) / max(frames, 1),
                            1e3 * (cpu_s(station) - cpu0[1]) / max(frames, 1),
                        )
                    )
            fps0 = float(np.median([p[0] for p in phases[0]]))
            fps5 = float(np.median([p[0] for p in phases[CLIENTS]]))
            driver = headless_chromium()
            try:
                driver.get(page_url(port, TOKEN))
                wait_for(lambda: driver.execute_script("return window.operator.frames") > 10, 30)
                driver.execute_script("window.operator.latencies = []; window.operator.frames = 0")
                tb = time.monotonic()
                time.sleep(args.seconds)
                lat = np.asarray(driver.execute_script("return window.operator.latencies"))
                shown = driver.execute_script("return window.operator.frames")
                fps_browser = cam.fps(tb, time.monotonic())
                if args.screenshot:
                    save_screenshot(driver.get_screenshot_as_png(), args.screenshot)
            finally:
                driver.quit()
            cam.stop()
        finally:
            ros.close()
    per_client = [c / args.seconds for c in counts]
    node_ms0 = float(np.median([p[1] for p in phases[0]]))
    node_ms5 = float(np.median([p[1] for p in phases[CLIENTS]]))
    result = {
        "detector_fps_0_clients": round(fps0, 2),
        "detector_fps_5_clients": round(fps5, 2),
        "detector_cost_5_clients_pct": round(100.0 * (1.0 - fps5 / fps0), 1),
        "detector_cpu_ms_per_frame_0_clients": round(node_ms0, 2),
        "detector_cpu_ms_per_frame_5_clients": round(node_ms5, 2),
        "detector_cpu_cost_5_clients_pct": round(100.0 * (node_ms5 / node_ms0 - 1.0), 1),
        "station_cpu_ms_per_frame_5_clients": round(
            float(np.median([p[2] for p in phases[CLIENTS]])), 2
        ),
        "rounds": args.rounds,
        "load_average_1min": round(psutil.getloadavg()[0], 1),
        "bytes_per_s_per_client": round(float(np.mean(per_client))),
        "bytes_per_s_per_client_min": round(float(np.min(per_client))),
        "browser_latency_p50_ms": round(float(np.median(lat)), 1),
        "browser_latency_p95_ms": round(float(np.percentile(lat, 95)), 1),
        "browser_frames_per_s": round(shown / args.seconds, 1),
        "detector_fps_with_browser": round(fps_browser, 2),
        "camera_rate_hz": args.rate,
        "seconds": args.seconds,
    }
    print(
        f"detector {fps0:.1f} fps with no client, {fps5:.1f} fps with {CLIENTS} "
        f"({result['detector_cost_5_clients_pct']:+.1f} %), CPU per frame {node_ms0:.1f} -> "
        f"{node_ms5:.1f} ms ({result['detector_cpu_cost_5_clients_pct']:+.1f} %); "
        f"{result['bytes_per_s_per_client'] / 1e3:.0f} kB/s per client; "
        f"stamp -> browser display median {result['browser_latency_p50_ms']:.0f} ms, "
        f"p95 {result['browser_latency_p95_ms']:.0f} ms"
    )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

#!/usr/bin/env python3
"""What the operator page costs and how fresh its video is (a benchmark, not a test).

    source scripts/env.sh && python scripts/operator_bench.py [--seconds 10] [--rounds 2]
        [--screenshot docs/operator_page.jpg]

Starts a roscore on a free port, the simulated Mega and navbot, people_and_distance and
operator_station (all rosrun'd), and publishes bags/walk.bag's frames at --rate Hz with
header.stamp = now, as a camera driver does. Then, each phase for --seconds:

1. no client, 2. five JPEG video clients (WebSocket clients in this process that ack each
   frame at once, as the page does after showing it), and 3. three call clients (aiortc
   peers in this process, signalled like the page, taking the video and the robot's
   sound), alternated --rounds times: the detector's frame rate (its ~cmd_stamped per
   second), the CPU time people_and_distance and operator_station spend per processed
   frame (psutil, so other load on the machine does not enter it), and bytes/s per client;
4. one headless chromium showing the page by JPEG (``#video=jpeg``), then in a call:
   frame stamp -> displayed in the browser, median and p95. JPEG: the page's own
   measurement (Date.now() at the image's onload). WebRTC: each camera frame carries its
   stamp as a row of black and white blocks at the bottom; the page reads it back from
   the video element at each frame it presents (requestVideoFrameCallback);
5. the call's sound round trip: the robot runs with ``_audio_in:=echo`` (it sends back
   what it hears); the page's fake microphone plays a tone (its echo canceller off, which
   would cancel it); the time from opening the microphone to the page's analyser hearing
   the tone come back, median of --echoes.

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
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
from stamped_camera import READ_CODE_JS, Camera  # noqa: E402

TOKEN = "bench-token-0123456789abcdef"
CLIENTS = 5
CALL_CLIENTS = 3
CLIENT_NICE = 19  # the clients are other machines: the lowest priority here
TONE_HZ = 880.0
LOUD = 100  # the page analyser's byte level (0..255) that counts as the tone heard


NO_ECHO_CANCELLER_JS = """
const gum = navigator.mediaDevices.getUserMedia.bind(navigator.mediaDevices);
const raw = { echoCancellation: false, noiseSuppression: false, autoGainControl: false };
navigator.mediaDevices.getUserMedia = (c) => gum({ ...c, audio: raw });
"""

# Wait for silence, open the microphone, time until the robot's echo of the tone is
# heard. Resolves with the round trips, ms.
ECHO_JS = f"""
const done = arguments[arguments.length - 1];
const rounds = arguments[0];
const a = window.operator.analyser;
const bins = new Uint8Array(a.frequencyBinCount);
const bin = Math.round({TONE_HZ} * a.fftSize / window.operator.audioRate);
const level = () => {{ a.getByteFrequencyData(bins); return bins[bin]; }};
const box = document.getElementById("micopen");
const out = [];
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
(async () => {{
  for (let i = 0; i < rounds; i++) {{
    if (box.checked) box.click();
    // Quiet for a whole second: the last echo of the tone has come back.
    let quiet = performance.now();
    const start = quiet;
    while (performance.now() - quiet < 1000 && performance.now() - start < 10000) {{
      if (level() >= {LOUD}) quiet = performance.now();
      await sleep(5);
    }}
    const t0 = performance.now();
    box.click();
    while (level() < {LOUD} && performance.now() - t0 < 5000) await sleep(2);
    out.push(performance.now() - t0);
  }}
  if (box.checked) box.click();
  done(out);
}})();
"""


async def _caller(port: int, seconds: float, counts: list[int], index: int) -> None:
    """One call like the page's, taking the video and the sound; bytes received."""
    from aiortc import RTCConfiguration, RTCPeerConnection, RTCSessionDescription
    from aiortc.contrib.media import MediaBlackhole
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    origin = f"http://127.0.0.1:{port}"
    conn = await websocket_connect(
        HTTPRequest(f"ws://127.0.0.1:{port}/ws/control", headers={"Origin": origin}),
        subprotocols=["operator", "token." + TOKEN],
    )
    pc = RTCPeerConnection(RTCConfiguration(iceServers=[]))
    pc.addTransceiver("video", direction="recvonly")
    pc.addTransceiver("audio", direction="recvonly")
    sink = MediaBlackhole()
    pc.on("track", sink.addTrack)
    await pc.setLocalDescription(await pc.createOffer())
    conn.write_message(json.dumps({"type": "call", "sdp": pc.localDescription.sdp}))
    while (msg := json.loads(await conn.read_message()))["type"] != "call_answer":
        if msg["type"] == "call_error":
            raise RuntimeError(msg["message"])
    await pc.setRemoteDescription(RTCSessionDescription(msg["sdp"], "answer"))
    await sink.start()
    await asyncio.sleep(seconds)
    stats = await pc.getStats()
    counts[index] += sum(
        getattr(s, "bytesReceived", 0) for s in stats.values() if s.type == "inbound-rtp"
    )
    await sink.stop()
    await pc.close()
    conn.close()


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


def run_clients(client, count: int, port: int, seconds: float) -> list[int]:  # noqa: ANN001
    """``count`` clients (``_viewer`` or ``_caller``) at once; the bytes each received.

    The clients stand for the operators' machines. They run in a thread of their own at
    CLIENT_NICE, and every thread they start (aiortc's decoders, the loop's executor)
    inherits it: they take the CPU the robot leaves idle, not the detector's."""
    counts = [0] * count

    async def run() -> None:
        await asyncio.gather(*(client(port, seconds, counts, i) for i in range(count)))

    def niced() -> None:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), CLIENT_NICE)
        asyncio.run(run())

    worker = threading.Thread(target=niced, name="bench-clients")
    worker.start()
    worker.join()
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


def _phase(
    cam: Camera,
    node: subprocess.Popen,
    station: subprocess.Popen,
    clients: tuple[str, int],
    port: int,
    seconds: float,  # noqa: ANN001
) -> tuple[tuple[float, float, float], list[int]]:
    """(detector fps, its CPU ms per frame, the station's, this process's), bytes per client."""
    me = psutil.Process()
    cpu0 = (cpu_s(node), cpu_s(station), sum(me.cpu_times()[:2]))
    t0 = time.monotonic()
    with cam._lock:
        n0 = len(cam.answers)
    kind, _ = clients
    counts = []
    if kind == "jpeg":
        counts = run_clients(_viewer, CLIENTS, port, seconds)
    elif kind == "call":
        counts = run_clients(_caller, CALL_CLIENTS, port, seconds)
    else:
        time.sleep(seconds)
    t1 = time.monotonic()
    with cam._lock:
        frames = len(cam.answers) - n0
    return (
        frames / (t1 - t0),
        1e3 * (cpu_s(node) - cpu0[0]) / max(frames, 1),
        1e3 * (cpu_s(station) - cpu0[1]) / max(frames, 1),
        1e3 * (sum(me.cpu_times()[:2]) - cpu0[2]) / max(frames, 1),
    ), counts


def _browser_video(driver, port: int, seconds: float, jpeg: bool) -> tuple[np.ndarray, int]:  # noqa: ANN001
    """(stamp -> display latencies ms, bytes/s the call received) of one page, by JPEG
    (bytes not counted: the JPEG clients of the phases count them) or in a call."""
    from operator_station.browser import page_url

    driver.get("about:blank")
    driver.get(page_url(port, TOKEN) + ("&video=jpeg" if jpeg else ""))
    if jpeg:
        wait_for(lambda: driver.execute_script("return window.operator.frames") > 10, 30)
        driver.execute_script("window.operator.latencies = []")
    else:
        wait_for(lambda: driver.execute_script("return window.operator.transport") == "webrtc", 30)
        driver.execute_script(READ_CODE_JS)
    bytes0 = 0 if jpeg else _call_bytes(driver)
    time.sleep(seconds)
    rate = 0 if jpeg else (_call_bytes(driver) - bytes0) / seconds
    lat = driver.execute_script(
        "return window.operator.latencies" if jpeg else "return window.bench.lat"
    )
    return np.asarray(lat, float), round(rate)


def _call_bytes(driver) -> int:  # noqa: ANN001
    """Bytes the page's call has received (RTP, video and sound)."""
    return int(
        driver.execute_async_script(
            """const done = arguments[0];
            window.operator.pc.getStats().then((r) => {
              let n = 0;
              r.forEach((s) => { if (s.type === "inbound-rtp") n += s.bytesReceived; });
              done(n);
            });"""
        )
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--echoes", type=int, default=5, help="sound round trips to time (5)")
    ap.add_argument("--rate", type=float, default=30.0, help="camera frames per second (30)")
    ap.add_argument("--screenshot", type=Path, help="save the page as PNG here")
    args = ap.parse_args()
    jpegs = load_jpegs([])
    phases: dict[str, list[tuple[float, ...]]] = {"none": [], "jpeg": [], "call": []}
    counts: dict[str, list[int]] = {"jpeg": [], "call": []}
    with tempfile.TemporaryDirectory(prefix="operator-bench-") as tmp:
        ros = RosEnv(Path(tmp))
        try:
            import rospy
            from operator_station.browser import fake_media_args, headless_chromium
            from operator_station.tones import write_tone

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
                "_audio_in:=echo",
                "_audio_out:=",
            )
            wait_for(lambda: "serving on" in ros.log("operator_station"), 30)
            rospy.init_node("operator_bench", anonymous=True, disable_signals=True)
            cam = Camera(jpegs, args.rate)
            wait_for(lambda: cam.answers, 60)
            time.sleep(3.0)  # warm-up
            for _ in range(args.rounds):
                for kind, n in (("none", 0), ("jpeg", CLIENTS), ("call", CALL_CLIENTS)):
                    result, got = _phase(cam, node, station, (kind, n), port, args.seconds)
                    phases[kind].append(result)
                    if kind != "none":
                        counts[kind] += got
            tone = write_tone(Path(tmp) / "tone.wav", TONE_HZ, 30.0)
            driver = headless_chromium(*fake_media_args(tone))
            # The page's echo canceller would cancel the very tone that comes back.
            driver.execute_cdp_cmd(
                "Page.addScriptToEvaluateOnNewDocument", {"source": NO_ECHO_CANCELLER_JS}
            )
            try:
                tb = time.monotonic()
                lat_jpeg, _ = _browser_video(driver, port, args.seconds, jpeg=True)
                fps_browser = cam.fps(tb, time.monotonic())
                lat_rtc, rtc_page_bps = _browser_video(driver, port, args.seconds, jpeg=False)
                if args.screenshot:
                    save_screenshot(driver.get_screenshot_as_png(), args.screenshot)
                wait_for(lambda: driver.execute_script("return !!window.operator.analyser"), 10)
                driver.set_script_timeout(30 + 12 * args.echoes)
                echoes = np.asarray(driver.execute_async_script(ECHO_JS, args.echoes), float)
            finally:
                driver.quit()
            cam.stop()
        finally:
            ros.close()
    med = {k: [float(np.median([p[i] for p in v])) for i in range(4)] for k, v in phases.items()}
    fps0, node_ms0, _, own_ms0 = med["none"]

    def cost(kind: str) -> dict:
        fps, node_ms, station_ms, own_ms = med[kind]
        per_client = [c / args.seconds for c in counts[kind]]
        return {
            "detector_fps": round(fps, 2),
            "detector_cost_pct": round(100.0 * (1.0 - fps / fps0), 1),
            "detector_cpu_ms_per_frame": round(node_ms, 2),
            "detector_cpu_cost_pct": round(100.0 * (node_ms / node_ms0 - 1.0), 1),
            "station_cpu_ms_per_frame": round(station_ms, 2),
            "clients_cpu_ms_per_frame": round(own_ms - own_ms0, 2),
            "bytes_per_s_per_client": round(float(np.mean(per_client))),
            "bytes_per_s_per_client_min": round(float(np.min(per_client))),
        }

    result = {
        "detector_fps_0_clients": round(fps0, 2),
        "detector_cpu_ms_per_frame_0_clients": round(node_ms0, 2),
        f"jpeg_{CLIENTS}_clients": cost("jpeg"),
        f"call_{CALL_CLIENTS}_clients": cost("call"),
        "rounds": args.rounds,
        "load_average_1min": round(psutil.getloadavg()[0], 1),
        "jpeg_latency_p50_ms": round(float(np.median(lat_jpeg)), 1),
        "jpeg_latency_p95_ms": round(float(np.percentile(lat_jpeg, 95)), 1),
        "jpeg_frames_per_s": round(lat_jpeg.size / args.seconds, 1),
        "webrtc_latency_p50_ms": round(float(np.median(lat_rtc)), 1),
        "webrtc_latency_p95_ms": round(float(np.percentile(lat_rtc, 95)), 1),
        "webrtc_frames_per_s": round(lat_rtc.size / args.seconds, 1),
        "webrtc_page_bytes_per_s": rtc_page_bps,
        "audio_round_trip_ms": [round(float(e)) for e in echoes],
        "audio_round_trip_p50_ms": round(float(np.median(echoes))),
        "detector_fps_with_browser": round(fps_browser, 2),
        "camera_rate_hz": args.rate,
        "seconds": args.seconds,
    }
    j, c = result[f"jpeg_{CLIENTS}_clients"], result[f"call_{CALL_CLIENTS}_clients"]
    print(
        f"detector {fps0:.1f} fps with no client, {j['detector_fps']:.1f} with {CLIENTS} JPEG "
        f"clients ({j['detector_cost_pct']:+.1f} %), {c['detector_fps']:.1f} with "
        f"{CALL_CLIENTS} calls ({c['detector_cost_pct']:+.1f} %); CPU per frame "
        f"{node_ms0:.1f} / {j['detector_cpu_ms_per_frame']:.1f} / "
        f"{c['detector_cpu_ms_per_frame']:.1f} ms; per client JPEG "
        f"{j['bytes_per_s_per_client'] / 1e3:.0f} kB/s, call "
        f"{c['bytes_per_s_per_client'] / 1e3:.0f} kB/s; stamp -> display median JPEG "
        f"{result['jpeg_latency_p50_ms']:.0f} ms, WebRTC {result['webrtc_latency_p50_ms']:.0f} ms; "
        f"sound round trip median {result['audio_round_trip_p50_ms']} ms"
    )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The operator's side of test_operator_remote.py and test_operator_nat.py: run inside the
operator's namespace.

    ip netns exec station python tests/ros/remote_page.py URL --mic WAV [--talk-s 3]
        [--mute] [--estop] [--drive-close] [--latency-s 5]

Opens URL in headless chromium (its fake camera, WAV as its microphone; a self-made
certificate accepted as the operator accepts it once), waits for the call, and prints one
JSON object: what the page saw (secure context, microphone status and the reason shown,
the call's state and set-up time, its candidate pair and bytes per second, video frames and
their stamp -> display latency (a camera that draws its stamps: scripts/stamped_camera.py),
the robot's tone, muted or not), the robot's /api/state as this page fetched it, how soon
the robot's /cmd_vel was zero after the e-stop button and after the page went away while
driving, and the browser's console errors. With --relay it instead relays
TCP from LISTEN to TARGET (the far end of an SSH tunnel) until killed.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import json
import os
import signal
import ssl
import statistics
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import parse_qs, urlsplit
from urllib.request import Request, urlopen

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
from stamped_camera import READ_CODE_JS  # noqa: E402

SOUND_JS = """const a = window.operator.analyser;
if (!a) return [0, 0];
const bins = new Uint8Array(a.frequencyBinCount);
a.getByteFrequencyData(bins);
let best = 0;
for (let i = 1; i < bins.length; i++) if (bins[i] > bins[best]) best = i;
return [best * window.operator.audioRate / a.fftSize, bins[best]];"""

STATE_JS = """const done = arguments[arguments.length - 1];
const token = new URLSearchParams(location.hash.slice(1)).get("token");
fetch("/api/state", {headers: {Authorization: "Bearer " + token}})
  .then((r) => r.json()).then(done, (e) => done({error: String(e)}));"""


PAIR_JS = """const done = arguments[arguments.length - 1];
const pc = window.operator.pc;
if (!pc) { done(null); return; }
pc.getStats().then((stats) => {
  let pair = null;
  stats.forEach((r) => {
    if (r.type === "transport" && r.selectedCandidatePairId) {
      pair = stats.get(r.selectedCandidatePairId);
    }
  });
  if (!pair) stats.forEach((r) => { if (r.type === "candidate-pair" && r.nominated) pair = r; });
  if (!pair) { done(null); return; }
  const local = stats.get(pair.localCandidateId), remote = stats.get(pair.remoteCandidateId);
  done({local: local.candidateType, local_protocol: local.relayProtocol || local.protocol,
        remote: remote.candidateType, bytes_received: pair.bytesReceived,
        rtt_s: pair.currentRoundTripTime});
}, (e) => done({error: String(e)}));"""


CANDIDATES_JS = """const pc = window.operator.pc;
const lines = (d) => (d ? d.sdp.split("\\r\\n").filter((l) => l.startsWith("a=candidate")) : []);
if (!pc || !pc.remoteDescription) return null;
return {page: lines(pc.localDescription), robot: lines(pc.remoteDescription)};"""


ROBOT_TONE_HZ, PAGE_TONE_HZ = 440.0, 880.0  # the robot's microphone's, the page's
STOP_WITHIN_S = 0.5  # /cmd_vel zero after the e-stop, or after a driving page went away
PROBE_TIMEOUT_S = 180.0  # one page's whole probe, chromium's start to its quit


def call_has_video_and_the_robot_s_sound(seen: dict) -> None:
    """The page was in a WebRTC call, played its video and heard the robot's tone."""
    assert seen["transport"] == "webrtc" and seen["call"] == "connected", seen
    assert seen["rtc_frames_2s"] >= 5
    freq_hz, level = seen["robot_sound"]
    assert level >= 100 and abs(freq_hz - ROBOT_TONE_HZ) <= 15, seen["robot_sound"]


def robot_heard_the_page(speaker) -> None:  # noqa: ANN001 (a Path)
    """The robot's speaker WAV holds at least 1.5 s of sound, mostly the page's tone."""
    from operator_station.tones import loud_part, read_wav, tone_share

    recorded = _wait(lambda: speaker.exists() and read_wav(speaker), 10)
    assert recorded, f"{speaker}: nothing recorded"
    samples, rate_hz = recorded
    loud, _ = loud_part(samples, rate_hz)
    assert loud.size >= 1.5 * rate_hz, f"{loud.size / rate_hz:.1f} s of sound recorded"
    assert tone_share(loud, rate_hz, PAGE_TONE_HZ) >= 0.5


def latency_read(seen: dict) -> str:
    """--latency-s read the stamps drawn in the frames back; what it measured, as a line."""
    lat = seen["latency_ms"]
    assert lat["n"] >= 1, lat  # how many depends on the machine: 4-24 in 5 s on VM-E
    return (
        f"stamp -> display {lat['p50']:.0f} ms median, {lat['p95']:.0f} ms p95 ({lat['n']} frames)"
    )


def muted_stopped_and_closed_in_time(seen: dict) -> None:
    """--mute silenced the robot; --estop and --drive-close zeroed /cmd_vel in time."""
    assert seen["muted_sound"][1] == 0, seen["muted_sound"]
    assert seen["moving_before_estop"], "the follower never drove, so the e-stop stopped nothing"
    # Zero, with the e-stop latched (a zero of the follower's own is not the e-stop's).
    assert seen["estop_stop_s"] is not None and seen["estop_stop_s"] <= STOP_WITHIN_S, seen
    assert seen["driving"], "the arrow key did not drive"
    assert seen["tab_close_stop_s"] is not None and seen["tab_close_stop_s"] <= STOP_WITHIN_S


def page_in(host, url: str, mic, *args: str) -> dict:  # noqa: ANN001 (a twohosts.Host, a Path)
    """What this probe, run inside ``host``'s namespace with ``mic`` as the page's
    microphone, saw at ``url`` (the JSON it prints)."""
    argv = [sys.executable, __file__, url, "--mic", str(mic), *args]
    # A session of its own: on a timeout its chromium goes too, not only the probe.
    proc = subprocess.Popen(
        host.argv(argv),
        env=host.env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        over = f"the page probe ran over {PROBE_TIMEOUT_S:g} s"
        raise AssertionError(f"{over}: {err[-3000:]}") from None
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def start_stamped_camera(host) -> None:  # noqa: ANN001 (a twohosts.Host)
    """walk.bag's frames at 15 Hz in ``host``'s namespace, each with its stamp drawn in (the
    call's stamp -> display latency is read from it: scripts/stamped_camera.py)."""
    root = Path(__file__).resolve().parents[2]
    camera, bag = root / "scripts" / "stamped_camera.py", root / "bags" / "walk.bag"
    host.spawn("camera", [sys.executable, str(camera), "--rate", "15", str(bag)])
    if not _wait(lambda: "PUBLISHING" in host.log("camera"), 30):
        raise RuntimeError(f"the stamped camera did not start: {host.log('camera')[-2000:]}")


def _wait(check, timeout_s: float, period_s: float = 0.1):  # noqa: ANN001, ANN202
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(period_s)
    return None


def served_fingerprint(url: str) -> str | None:
    """SHA-256 of the certificate the server at ``url`` presents (None over http)."""
    parts = urlsplit(url)
    if parts.scheme != "https":
        return None
    pem = ssl.get_server_certificate((parts.hostname, parts.port or 443), timeout=10)
    digest = hashlib.sha256(ssl.PEM_cert_to_DER_cert(pem)).digest()
    return ":".join(f"{b:02X}" for b in digest)


def robot_state(url: str) -> dict:
    """The robot's /api/state, fetched the way the page fetches it (its token; the self-made
    certificate accepted, as the operator accepted it once)."""
    parts = urlsplit(url)
    token = parse_qs(parts.fragment)["token"][0]
    request = Request(
        f"{parts.scheme}://{parts.netloc}/api/state", headers={"Authorization": f"Bearer {token}"}
    )
    context = ssl._create_unverified_context() if parts.scheme == "https" else None
    with urlopen(request, timeout=5, context=context) as reply:  # noqa: S310 (the test's URL)
        return json.loads(reply.read())


def _still(state: dict) -> bool:
    return state["cmd"]["linear_mps"] == 0.0 and state["cmd"]["angular_rps"] == 0.0


def stopped_after_s(
    url: str, since_s: float, estop: bool = False, timeout_s: float = 5.0
) -> float | None:
    """How long after ``since_s`` (time.monotonic) the robot's /cmd_vel, as its station hears
    it, was zero, with its e-stop latched if ``estop`` (None: not within ``timeout_s``)."""

    def stopped() -> bool:
        state = robot_state(url)
        return _still(state) and (state["estop"] or not estop)

    done = _wait(stopped, timeout_s, period_s=0.01)
    return round(time.monotonic() - since_s, 3) if done else None


def probe(args: argparse.Namespace) -> dict:
    from operator_station.browser import fake_media_args, headless_chromium
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    driver = headless_chromium(*fake_media_args(args.mic), "--ignore-certificate-errors")
    driver.set_script_timeout(10)
    js = driver.execute_script
    out: dict = {"server_cert_sha256": served_fingerprint(args.url)}
    try:
        start = time.monotonic()
        driver.get(args.url)
        _wait(lambda: js("return window.operator.state"), 20)
        seen_candidates: dict = {}

        def connected() -> bool:
            # The offer's and the answer's candidates, while the call still exists.
            seen_candidates.update(js(CANDIDATES_JS) or {})
            return js("return window.operator.transport") == "webrtc"

        in_call = _wait(connected, args.call_s)
        out["call_setup_s"] = round(time.monotonic() - start, 2) if in_call else None
        out["transport"] = js("return window.operator.transport")
        out["call"] = js("return window.operator.call")
        out["secure"] = js("return window.isSecureContext")
        _wait(lambda: js("return window.operator.mic") != "unknown", 5)
        out["mic"] = js("return window.operator.mic")
        out["talk_disabled"] = js("return document.getElementById('talk').disabled")
        out["mic_reason_shown"] = js("return document.getElementById('micwhy').textContent")
        frames = js("return window.operator.rtcFrames")
        jpeg = js("return window.operator.frames")
        pair = driver.execute_async_script(PAIR_JS) if in_call else None
        time.sleep(2.0)
        out["rtc_frames_2s"] = js("return window.operator.rtcFrames") - frames
        later = driver.execute_async_script(PAIR_JS) if in_call else None
        if pair and later and "bytes_received" in pair:
            later["bytes_per_s"] = (later["bytes_received"] - pair["bytes_received"]) / 2.0
        out["pair"] = later
        out["jpeg_frames_2s"] = js("return window.operator.frames") - jpeg
        if args.latency_s > 0 and in_call:
            # The robot's camera draws each frame's stamp (scripts/stamped_camera.py), and
            # the two namespaces share one clock: stamp -> displayed, ms.
            js(READ_CODE_JS)
            time.sleep(args.latency_s)
            lat = js("return window.bench.lat")
            out["latency_ms"] = {
                "n": len(lat),
                "p50": statistics.median(lat) if lat else None,
                "p95": sorted(lat)[int(0.95 * (len(lat) - 1))] if lat else None,
            }
        heard = _wait(lambda: (s := js(SOUND_JS))[1] >= args.loud and s, 10)
        out["robot_sound"] = heard or js(SOUND_JS)
        if args.talk_s > 0:
            ActionChains(driver).click_and_hold(driver.find_element("id", "talk")).perform()
            time.sleep(args.talk_s)
            ActionChains(driver).release().perform()
        if args.mute:
            driver.find_element("id", "mute").click()
            time.sleep(1.0)
            out["muted_sound"] = js(SOUND_JS)
            driver.find_element("id", "mute").click()
        if args.estop:
            # While the follower drives: the e-stop button, then how soon /cmd_vel is zero.
            out["moving_before_estop"] = bool(_wait(lambda: not _still(robot_state(args.url)), 20))
            driver.find_element("id", "estop").click()
            out["estop_stop_s"] = stopped_after_s(args.url, time.monotonic(), estop=True)
            driver.find_element("id", "resume").click()
        out["candidates"] = seen_candidates
        out["api_state"] = driver.execute_async_script(STATE_JS)
        out["console_errors"] = [
            e["message"] for e in driver.get_log("browser") if e.get("level") == "SEVERE"
        ]
        if args.drive_close:
            # Driving (an arrow key held), the page goes away: how soon /cmd_vel is zero.
            driver.find_element("id", "resume").click()
            ActionChains(driver).key_down(Keys.ARROW_UP).perform()
            out["driving"] = bool(
                _wait(lambda: robot_state(args.url)["cmd"]["linear_mps"] > 0.0, 5)
                and robot_state(args.url)["mode"] == "manual"
            )
        driver.get("about:blank")  # the tab goes: the call hangs up, the robot's recording ends
        if args.drive_close:
            out["tab_close_stop_s"] = stopped_after_s(args.url, time.monotonic())
        time.sleep(1.0)
    finally:
        driver.quit()
    return out


async def relay(listen: str, target: str) -> None:
    host, port = listen.rsplit(":", 1)
    to_host, to_port = target.rsplit(":", 1)

    async def pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while data := await reader.read(65536):
                writer.write(data)
                await writer.drain()
        except (ConnectionError, OSError):
            pass
        finally:
            writer.close()

    async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_reader, up_writer = await asyncio.open_connection(to_host, int(to_port))
        except OSError:
            writer.close()
            return
        await asyncio.gather(pipe(reader, up_writer), pipe(up_reader, writer))

    server = await asyncio.start_server(client, host, int(port))
    print("RELAYING", flush=True)
    async with server:
        await server.serve_forever()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url", nargs="?")
    parser.add_argument("--mic", help="the page's microphone: a WAV file")
    parser.add_argument("--talk-s", type=float, default=0.0, help="hold 'Hold to talk' this long")
    parser.add_argument("--call-s", type=float, default=20.0, help="wait this long for the call")
    parser.add_argument("--loud", type=int, default=100, help="analyser level of a heard tone")
    parser.add_argument("--mute", action="store_true", help="mute the robot for 1 s")
    parser.add_argument(
        "--latency-s", type=float, default=0.0, help="read the video's stamp codes this long"
    )
    parser.add_argument("--estop", action="store_true", help="press the e-stop while following")
    parser.add_argument(
        "--drive-close", action="store_true", help="drive with an arrow key, then close the page"
    )
    parser.add_argument("--relay", nargs=2, metavar=("LISTEN", "TARGET"))
    args = parser.parse_args()
    if args.relay:
        asyncio.run(relay(*args.relay))
        return 0
    print(json.dumps(probe(args)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The operator station's ROS-free parts: requests, track picking, teleop dead-man, the
station's effects, parameters, and the web server's token and request checks (a real
tornado server on a free port, no ROS)."""

from __future__ import annotations

import asyncio
import json
import os
import threading
import time

import cv2
import numpy as np
import pytest
import tornado.testing
import tornado.websocket
from aiortc import RTCConfiguration, RTCPeerConnection, RTCSessionDescription
from operator_station import params
from operator_station.call.media import LatestFrame
from operator_station.call.session import WORKER_NICE, CallConfig, CallLoop, Calls
from operator_station.commands import RequestError, parse, pick_track
from operator_station.station import Station, Telemetry
from operator_station.teleop import Teleop
from operator_station.video import LatestJpeg, pack
from operator_station.web import Hub, make_app
from tornado.httpclient import HTTPClientError, HTTPRequest

TOKEN = "unit-token-0123456789"


class Published:
    """Collects what the station would publish (its outputs are ROS publishers in the node)."""

    def __init__(self) -> None:
        self.log: list[tuple] = []

    def estop(self, engaged: bool) -> None:
        self.log.append(("estop", engaged))

    def mode(self, mode: str) -> None:
        self.log.append(("mode", mode))

    def select(self, track_id: int) -> None:
        self.log.append(("select", track_id))

    def release(self) -> None:
        self.log.append(("release",))

    def manual(self, linear_mps: float, angular_rps: float) -> None:
        self.log.append(("manual", linear_mps, angular_rps))


def make_station() -> tuple[Station, Published]:
    out = Published()
    return Station(out, Teleop(0.3, 0.8, 0.3), Telemetry(0.5)), out


@pytest.mark.parametrize(
    "text",
    [
        "",
        "not json",
        "[]",
        '{"kind": "drive"}',
        '{"type": "drive", "linear": 1.5, "angular": 0}',
        '{"type": "drive", "linear": true, "angular": 0}',
        '{"type": "drive", "linear": NaN, "angular": 0}',
        '{"type": "drive", "linear": 0}',
        '{"type": "mode", "mode": "autopilot"}',
        '{"type": "click", "x": -1, "y": 3}',
        '{"type": "select", "id": 2.5}',
        '{"type": "select", "id": -1}',
        '{"type": "teleport"}',
        '{"type": "drive", "pad": "' + "x" * 600 + '"}',
    ],
)
def test_malformed_requests_are_refused_with_4xx(text: str) -> None:
    with pytest.raises(RequestError) as err:
        parse(text)
    assert 400 <= err.value.status < 500


def test_good_requests_parse() -> None:
    assert parse('{"type": "drive", "linear": 1, "angular": -0.5}').angular == -0.5
    assert parse('{"type": "mode", "mode": "manual"}').mode == "manual"
    assert parse('{"type": "click", "x": 10, "y": 20.5}').y_px == 20.5
    assert parse('{"type": "select", "id": 7}').track_id == 7
    assert parse('{"type": "estop"}').kind == "estop"


def test_pick_track_takes_the_smallest_box_under_the_point() -> None:
    people = [
        {"box": [0, 0, 400, 400], "track_id": 1},
        {"box": [100, 100, 50, 80], "track_id": 2},
        {"box": [500, 0, 50, 50]},  # untracked: never picked
        {"box": "bad", "track_id": 9},
    ]
    assert pick_track(people, 120, 150) == 2
    assert pick_track(people, 10, 10) == 1
    assert pick_track(people, 520, 20) is None
    assert pick_track([], 1, 1) is None


def test_teleop_caps_speeds_and_drops_to_zero_without_fresh_keys() -> None:
    tele = Teleop(0.3, 0.8, 0.3)
    tele.hold(1.0, -1.0, now_s=0.0)
    assert tele.command(0.1) == (0.3, -0.8)
    assert tele.command(0.31) == (0.0, 0.0)  # the page went quiet: dead-man
    tele.hold(5.0, 0.5, now_s=1.0)  # clipped to the limits
    assert tele.command(1.0) == (0.3, 0.4)
    # tick(): the command while moving, one zero when it ends, then quiet.
    assert tele.tick(1.1) == (0.3, 0.4)
    tele.release()
    assert tele.tick(1.15) == (0.0, 0.0)
    assert tele.tick(1.2) is None


def test_station_drive_takes_manual_mode_and_estop_latches() -> None:
    st, out = make_station()
    st.apply(parse('{"type": "drive", "linear": 1, "angular": 0}'), 0.0)
    assert st.mode == "manual" and ("mode", "manual") in out.log
    st.tick(0.05)
    assert out.log[-1] == ("manual", 0.3, 0.0)
    st.apply(parse('{"type": "estop"}'), 0.1)
    st.tick(0.15)
    assert out.log[-2:] == [("estop", True), ("manual", 0.0, 0.0)]
    with pytest.raises(RequestError) as err:
        st.apply(parse('{"type": "drive", "linear": 1, "angular": 0}'), 0.2)
    assert err.value.status == 409
    assert st.state(0.2)["mode"] == "stopped"
    st.apply(parse('{"type": "resume"}'), 0.3)
    assert out.log[-1] == ("estop", False) and st.state(0.3)["mode"] == "manual"


def test_station_page_left_stops_driving_at_once() -> None:
    st, out = make_station()
    st.apply(parse('{"type": "drive", "linear": 0, "angular": 1}'), 0.0)
    st.tick(0.01)
    st.page_left(0.015)  # no tick needed: the zero goes out at once
    assert out.log[-1] == ("manual", 0.0, 0.0)


def test_station_click_selects_the_person_under_it_and_follows() -> None:
    st, out = make_station()
    st.apply(parse('{"type": "mode", "mode": "manual"}'), 0.0)
    st.telemetry.set_people([{"box": [100, 50, 80, 300], "track_id": 4}])
    with pytest.raises(RequestError) as err:
        st.apply(parse('{"type": "click", "x": 10, "y": 10}'), 0.1)
    assert err.value.status == 404
    st.apply(parse('{"type": "click", "x": 140, "y": 200}'), 0.2)
    assert ("select", 4) in out.log and st.mode == "follow"


def test_telemetry_reports_link_fps_and_ignores_replayed_stamps() -> None:
    tel = Telemetry(0.5)
    for i in range(10):
        tel.frame(10.0 + i * 0.1, 0.03)
    tel.speed(0.1, 0.2, 10.9)
    snap = tel.snapshot(11.0)
    assert snap["link_up"] and snap["detector"]["fps"] == pytest.approx(10.0, rel=0.01)
    assert snap["detector"]["latency_ms"] == pytest.approx(30.0)
    assert not tel.snapshot(11.5)["link_up"]
    tel.frame(11.0, 3e7)  # a bag's stamps from years ago: no latency
    assert tel.snapshot(11.0)["detector"]["latency_ms"] is None


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("port", 70000),
        ("jpeg_quality", 0),
        ("max_fps", -1),
        ("manual_max_linear_mps", 2.0),
        ("manual_timeout_s", 0.9),
        ("command_rate_hz", 2.0),
        ("token", "short"),
        ("host", ""),
        ("max_fps", "fast"),
        ("call_max_fps", 0),
        ("webrtc", "yes"),
        ("ice_servers", "stun:example.org"),
        ("ice_servers", ["http://example.org"]),
        ("ice_servers", [{"urls": "turn:example.org", "password": "x"}]),
        ("audio_in", "/no/such/tone.wav"),
        ("audio_out", 3),
        ("max_calls", 0),
    ],
)
def test_bad_parameters_are_named(name: str, value: object) -> None:
    with pytest.raises(params.ConfigError, match=name):
        params.validate({name: value})


def test_default_parameters_are_valid_and_loopback() -> None:
    cfg = params.validate({})
    assert cfg.loopback and cfg.token == ""
    assert not params.validate({"host": "0.0.0.0"}).loopback
    with pytest.raises(params.ConfigError, match="unknown"):
        params.validate({"hots": "x"})
    # No STUN or TURN server unless one is configured: host candidates only.
    assert cfg.call.enabled and cfg.call.ice_servers == ()
    assert (cfg.call.audio_in, cfg.call.audio_out) == ("default", "default")
    turn = {"urls": "turn:turn.example.org:3478", "username": "u", "credential": "c"}
    servers = params.validate({"ice_servers": ["stun:stun.example.org", turn]}).call.ice_servers
    assert servers == ({"urls": ["stun:stun.example.org"]}, {**turn, "urls": [turn["urls"]]})


def test_latest_jpeg_keeps_only_the_newest_and_rate_limits() -> None:
    video = LatestJpeg(quality=70, max_fps=10.0)
    img = np.full((48, 64, 3), 128, np.uint8)
    assert video.due(0.0)
    first = video.put(img, 111, 0.0)
    assert not video.due(0.05)
    assert video.due(0.1)
    second = video.put(img, 222, 0.1)
    assert video.latest() is second and second.seq == first.seq + 1
    blob = pack(second)
    assert int.from_bytes(blob[:8], "big") == 222
    assert cv2.imdecode(np.frombuffer(blob[12:], np.uint8), cv2.IMREAD_COLOR).shape == (48, 64, 3)


class _Server(tornado.testing.AsyncHTTPTestCase):
    """The station's web server (web.Hub) on a free port, with no ROS."""

    webrtc = False

    def get_app(self):  # noqa: ANN201
        self.station, self.out = make_station()
        self.video = LatestJpeg(70, 15.0)
        self.viewers: list[int] = []
        self.warnings: list[str] = []
        # As the node runs them: on a loop of their own, in a niced thread.
        self.calls = CallLoop(
            lambda frames: Calls(
                CallConfig(self.webrtc, (), "", "", 2), frames, lambda n: None, self.warnings.append
            ),
            2,
        )
        self.frames = self.calls.frames
        self.hub = Hub(self.station, self.video, TOKEN, 10.0, 15.0, self.viewers.append, self.calls)
        return make_app(self.hub)

    def tearDown(self) -> None:
        super().tearDown()
        self.calls.stop()

    def _ws(self, path: str, protocols: list[str], origin: str | None = None):  # noqa: ANN202
        headers = {"Origin": origin or self.get_url("")}
        url = self.get_url(path).replace("http", "ws", 1)
        return tornado.websocket.websocket_connect(
            HTTPRequest(url, headers=headers), subprotocols=protocols
        )


class TestWebServer(_Server):
    def test_page_is_public_but_data_needs_the_token(self) -> None:
        assert self.fetch("/").code == 200
        assert b"app.js" in self.fetch("/").body
        assert self.fetch("/static/app.js").code == 200
        for path in ("/api/state", "/snapshot.jpg"):
            assert self.fetch(path).code == 401
            assert self.fetch(path, headers={"Authorization": "Bearer " + TOKEN[:-1]}).code == 401
            assert self.fetch(path, headers={"Cookie": "token=" + TOKEN}).code == 401
        ok = self.fetch("/api/state", headers={"Authorization": "Bearer " + TOKEN})
        assert ok.code == 200 and json.loads(ok.body)["mode"] == "follow"
        # Authorised but no frame yet.
        assert self.fetch("/snapshot.jpg", headers={"Authorization": "Bearer " + TOKEN}).code == 503
        assert self.fetch("/nothing-here").code == 404

    @tornado.testing.gen_test
    async def test_websockets_need_the_token_and_our_origin(self) -> None:
        for protocols, origin, code in (
            (["operator"], None, 401),
            (["operator", "token.wrong-wrong-wrong"], None, 401),
            (["operator", "token." + TOKEN], "http://evil.example", 403),
        ):
            with pytest.raises(HTTPClientError) as err:
                await self._ws("/ws/control", protocols, origin)
            assert err.value.code == code
        assert self.out.log == []

    @tornado.testing.gen_test
    async def test_control_socket_acts_and_refuses_malformed_requests(self) -> None:
        conn = await self._ws("/ws/control", ["operator", "token." + TOKEN])
        first = json.loads(await conn.read_message())
        assert first["type"] == "state"
        assert first["call_config"] == {"enabled": False, "ice_servers": []}
        conn.write_message('{"type": "call", "sdp": "v=0"}')  # WebRTC is off: refused
        assert json.loads(await conn.read_message())["type"] == "call_error"
        conn.write_message('{"type": "drive", "linear": 9, "angular": 0}')
        reply = json.loads(await conn.read_message())
        assert reply == {"type": "error", "status": 400, "message": reply["message"]}
        assert self.out.log == []
        conn.write_message('{"type": "estop"}')
        assert json.loads(await conn.read_message()) == {"type": "ok", "request": "estop"}
        assert self.out.log == [("estop", True)]
        conn.close()

    @tornado.testing.gen_test
    async def test_video_socket_sends_the_newest_frame_after_each_ack(self) -> None:
        conn = await self._ws("/ws/video", ["operator", "token." + TOKEN])
        img = np.zeros((32, 32, 3), np.uint8)
        self.video.put(img, 1, 0.0)
        self.hub.frame_ready()
        first = await conn.read_message()
        assert int.from_bytes(first[:8], "big") == 1
        # Three frames while the page has not acked: only the newest is sent after the ack.
        for stamp in (2, 3, 4):
            self.video.put(img, stamp, float(stamp))
            self.hub.frame_ready()
        conn.write_message("ack")
        nxt = await conn.read_message()
        assert int.from_bytes(nxt[:8], "big") == 4
        assert self.viewers[0] == 1
        conn.close()


class TestCallSignalling(_Server):
    """A real aiortc peer (as the page would be) calls over the control socket."""

    webrtc = True

    @tornado.testing.gen_test(timeout=30)
    async def test_an_offer_gets_an_answer_and_video_flows_and_hangup_ends_it(self) -> None:
        conn = await self._ws("/ws/control", ["operator", "token." + TOKEN])
        assert json.loads(await conn.read_message())["call_config"]["enabled"] is True
        page = RTCPeerConnection(RTCConfiguration(iceServers=[]))
        page.addTransceiver("video", direction="recvonly")
        got: list = []
        page.on("track", lambda track: got.append(track))
        await page.setLocalDescription(await page.createOffer())
        conn.write_message(json.dumps({"type": "call", "sdp": page.localDescription.sdp}))
        while (answer := json.loads(await conn.read_message()))["type"] != "call_answer":
            pass
        await page.setRemoteDescription(RTCSessionDescription(answer["sdp"], "answer"))
        # The robot's answer offers only host candidates: no server was asked.
        candidates = [x for x in answer["sdp"].splitlines() if x.startswith("a=candidate")]
        assert candidates and all(" typ host" in x for x in candidates)
        for i in range(200):
            self.frames.put(np.full((96, 128, 3), i % 255, np.uint8))
            await asyncio.sleep(0.02)
            if got and page.connectionState == "connected":
                break
        frame = await asyncio.wait_for(got[0].recv(), 10)
        assert (frame.width, frame.height) == (128, 96)
        assert self.calls.stats()["peers"] == 1
        assert self.out.log == []  # the call is no command
        # The call's packets and encoders run below the station's loop (nice 0), which
        # keeps the commands.
        niced = {
            t.name: os.getpriority(os.PRIO_PROCESS, t.native_id)
            for t in threading.enumerate()
            if t.name == "calls" or t.name.startswith("call-worker")
        }
        assert len(niced) == 3 and set(niced.values()) == {WORKER_NICE}, niced
        assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == 0
        conn.write_message('{"type": "hangup"}')
        for _ in range(100):
            if self.calls.stats()["peers"] == 0:
                break
            await asyncio.sleep(0.05)
        assert self.calls.stats()["peers"] == 0
        await page.close()
        conn.close()


def test_a_missing_sound_card_is_one_line_and_the_calls_go_on() -> None:
    from aiortc import AudioStreamTrack

    async def run() -> tuple[list[str], list[str]]:
        warnings: list[str] = []
        frames = LatestFrame(asyncio.get_running_loop())
        cfg = CallConfig(True, (), "no-such-card", "no-such-card", 2)
        calls = Calls(cfg, frames, lambda n: None, warnings.append)
        states = []
        for key in ("first page", "second page"):
            page = RTCPeerConnection(RTCConfiguration(iceServers=[]))
            page.addTransceiver("video", direction="recvonly")
            page.addTrack(AudioStreamTrack())  # the page speaks (silence)
            await page.setLocalDescription(await page.createOffer())
            answer = await calls.offer(key, page.localDescription.sdp)
            await page.setRemoteDescription(RTCSessionDescription(answer, "answer"))
            for _ in range(200):
                frames.put(np.zeros((48, 64, 3), np.uint8))
                await asyncio.sleep(0.02)
                if page.connectionState == "connected" and len(warnings) >= 2:
                    break
            states.append(page.connectionState)
            await page.close()
        await calls.close_all()
        return warnings, states

    warnings, states = asyncio.run(run())
    assert states == ["connected", "connected"]
    assert len(warnings) == 2, warnings  # one line per device, not one per call
    assert any("~audio_in 'no-such-card'" in w for w in warnings), warnings
    assert any("~audio_out 'no-such-card'" in w for w in warnings), warnings


def test_calls_share_one_encoder_and_each_page_decodes_from_a_keyframe() -> None:
    async def run() -> tuple[list[tuple[int, int]], int, int, int]:
        frames = LatestFrame(asyncio.get_running_loop())
        calls = Calls(CallConfig(True, (), "", "", 3), frames, lambda n: None, lambda s: None)
        pages, tracks = [], []
        for key in ("first page", "second page"):
            page = RTCPeerConnection(RTCConfiguration(iceServers=[]))
            page.addTransceiver("video", direction="recvonly")
            page.on("track", tracks.append)
            await page.setLocalDescription(await page.createOffer())
            answer = await calls.offer(key, page.localDescription.sdp)
            await page.setRemoteDescription(RTCSessionDescription(answer, "answer"))
            pages.append(page)
        fed = 0
        for i in range(400):
            frames.put(np.full((96, 128, 3), (i * 7) % 255, np.uint8))
            fed += 1
            await asyncio.sleep(0.02)
            if i > 30 and all(p.connectionState == "connected" for p in pages):
                break
        feeder = asyncio.ensure_future(_feed(frames))
        # The second page joined while the first was being sent to: it still decodes.
        sizes = []
        for track in tracks:
            frame = await asyncio.wait_for(track.recv(), 10)
            sizes.append((frame.width, frame.height))
        feeder.cancel()
        fed += 50  # at most, from the feeder
        encoded = calls.video.encoded
        await calls.close_all()
        for page in pages:
            await page.close()
        await asyncio.sleep(0.3)
        after = calls.video.encoded
        for _ in range(10):
            frames.put(np.zeros((96, 128, 3), np.uint8))
            await asyncio.sleep(0.02)
        return sizes, encoded, fed, calls.video.encoded - after

    sizes, encoded, fed, encoded_after_close = asyncio.run(run())
    assert sizes == [(128, 96), (128, 96)]
    # One encoder for both calls: never more frames encoded than frames fed.
    assert 0 < encoded <= fed
    assert encoded_after_close == 0  # nobody calls: nothing is encoded


async def _feed(frames: LatestFrame) -> None:
    for i in range(50):
        frames.put(np.full((96, 128, 3), (i * 11) % 255, np.uint8))
        await asyncio.sleep(0.02)


def test_the_call_video_is_encoded_at_most_call_max_fps_a_second() -> None:
    """Frames come at the detector's rate; the calls' encoder takes at most ~call_max_fps
    of them, whatever comes in."""

    async def run() -> tuple[int, int, float]:
        frames = LatestFrame(asyncio.get_running_loop())
        cfg = CallConfig(True, (), "", "", 2, max_fps=10.0)
        calls = Calls(cfg, frames, lambda n: None, lambda s: None)
        page = RTCPeerConnection(RTCConfiguration(iceServers=[]))
        page.addTransceiver("video", direction="recvonly")
        await page.setLocalDescription(await page.createOffer())
        answer = await calls.offer("page", page.localDescription.sdp)
        await page.setRemoteDescription(RTCSessionDescription(answer, "answer"))
        for i in range(400):  # until the call has started encoding
            frames.put(np.full((96, 128, 3), i % 255, np.uint8))
            await asyncio.sleep(0.02)
            if calls.video.encoded:
                break
        start, t0 = calls.video.encoded, time.monotonic()
        fed = 0
        while time.monotonic() - t0 < 2.0:  # 50 frames/s in
            frames.put(np.full((96, 128, 3), fed % 255, np.uint8))
            fed += 1
            await asyncio.sleep(0.02)
        elapsed = time.monotonic() - t0
        encoded = calls.video.encoded - start
        await calls.close_all()
        await page.close()
        return encoded, fed, elapsed

    encoded, fed, elapsed = asyncio.run(run())
    # At most one frame per 0.9 / max_fps s, plus a keyframe a page may ask for.
    assert 0 < encoded <= elapsed * 10.0 / 0.9 + 3 and encoded < fed / 2, (encoded, fed)

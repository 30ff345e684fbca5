"""The routes of the operator page (tornado; no rospy here).

* ``/`` and ``/static/...``: the page itself (plain files, no data, no secret).
* ``/api/state`` (JSON) and ``/snapshot.jpg``: need ``Authorization: Bearer TOKEN``.
* ``/ws/control`` and ``/ws/video``: WebSockets (the control socket also carries the
  call's signalling, call/session.py); the browser sends the token as the
  subprotocol ``token.TOKEN`` (next to ``operator``) in the upgrade request, so a request
  without it gets a plain 401 before any WebSocket exists. The Origin must be this
  server's own (tornado's same-origin check), so another site's page cannot connect.

The token is never put in a cookie: a cross-site request carries no credential.
"""

from __future__ import annotations

import hmac
import json
import logging
import time
from collections.abc import Callable

import tornado.web
import tornado.websocket
from tornado.ioloop import IOLoop, PeriodicCallback

from .call.session import CallError, CallLoop, Calls
from .commands import RequestError, parse
from .params import STATIC_DIR
from .station import Station
from .video import LatestJpeg, pack

SUBPROTOCOL = "operator"
TOKEN_PREFIX = "token."
CALL_MESSAGES = ("call", "hangup")
# What a page says of its microphone ({"type": "mic", "status": ...}): on, or why not.
MIC_STATES = ("on", "microphone needs https", "no microphone", "refused")
MAX_CALL_MESSAGE_BYTES = 32 * 1024  # an offer's SDP with its candidates is a few kB
log = logging.getLogger("operator_station")


class Hub:
    """What the handlers share: the station, the video, the connected sockets."""

    def __init__(
        self,
        station: Station,
        video: LatestJpeg,
        token: str,
        state_rate_hz: float,
        max_fps: float,
        on_video_clients: Callable[[int], None],
        calls: Calls | CallLoop,
    ) -> None:
        self.station = station
        self.video = video
        self.token = token
        self.state_period_s = 1.0 / state_rate_hz
        self.max_fps = max_fps
        self.on_video_clients = on_video_clients
        self.calls = calls
        self.control: set[ControlSocket] = set()
        self.viewers: set[VideoSocket] = set()
        self.microphones: dict[ControlSocket, str] = {}  # what each page said of its mic
        self.refused = 0

    def token_ok(self, candidate: str) -> bool:
        return hmac.compare_digest(candidate.encode(), self.token.encode())

    def state(self) -> dict:
        out = self.station.state(time.monotonic())
        out["pages"] = len(self.control)
        out["call"] = self.calls.stats()
        out["page_microphones"] = sorted(self.microphones.values())
        return out

    def broadcast_state(self) -> None:
        if not self.control:
            return
        text = json.dumps(self.state())
        for sock in list(self.control):
            sock.send(text)

    def frame_ready(self) -> None:
        """A new JPEG is there (called on the IOLoop): offer it to every viewer."""
        for viewer in list(self.viewers):
            viewer.offer()


def _authorized(handler: tornado.web.RequestHandler, hub: Hub) -> bool:
    header = handler.request.headers.get("Authorization", "")
    if header.startswith("Bearer ") and hub.token_ok(header[len("Bearer ") :].strip()):
        return True
    protocols = handler.request.headers.get("Sec-WebSocket-Protocol", "")
    for proto in (p.strip() for p in protocols.split(",")):
        if proto.startswith(TOKEN_PREFIX) and hub.token_ok(proto[len(TOKEN_PREFIX) :]):
            return True
    return False


class _Guarded:
    """Refuses every request without the token with 401, before anything runs."""

    hub: Hub

    def initialize(self, hub: Hub) -> None:
        self.hub = hub

    def prepare(self) -> None:
        if not _authorized(self, self.hub):  # type: ignore[arg-type]
            self.hub.refused += 1
            raise tornado.web.HTTPError(401, "access token missing or wrong")

    def set_default_headers(self) -> None:
        self.set_header("Cache-Control", "no-store")  # type: ignore[attr-defined]


class StateHandler(_Guarded, tornado.web.RequestHandler):
    def get(self) -> None:
        self.write(self.hub.state())


class SnapshotHandler(_Guarded, tornado.web.RequestHandler):
    def get(self) -> None:
        frame = self.hub.video.latest()
        if frame is None:
            raise tornado.web.HTTPError(503, "no frame yet")
        self.set_header("Content-Type", "image/jpeg")
        self.set_header("X-Frame-Stamp-Ns", str(frame.stamp_ns))
        self.write(frame.jpeg)


class _Socket(_Guarded, tornado.websocket.WebSocketHandler):
    def select_subprotocol(self, subprotocols: list[str]) -> str | None:
        return SUBPROTOCOL if SUBPROTOCOL in subprotocols else None

    def send(self, message: str | bytes, binary: bool = False) -> bool:
        try:
            self.write_message(message, binary=binary)
        except tornado.websocket.WebSocketClosedError:
            return False
        return True


def _call_message(message: str | bytes) -> dict | None:
    """The signalling message in ``message``, or None if it is a command (commands.py)."""
    if len(message) > MAX_CALL_MESSAGE_BYTES:
        return None  # commands.parse refuses it as too long
    try:
        obj = json.loads(message)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    return obj if isinstance(obj, dict) and obj.get("type") in (*CALL_MESSAGES, "mic") else None


class ControlSocket(_Socket):
    def open(self) -> None:
        self.hub.control.add(self)
        first = self.hub.state()
        first["call_config"] = self.hub.calls.page_config()  # how to place a call, once
        self.send(json.dumps(first))

    def on_message(self, message: str | bytes) -> None:
        signal = _call_message(message)
        if signal is not None and signal["type"] == "mic":
            self._microphone(signal.get("status"))
            return
        if signal is not None:
            # The call's signalling: never a command, never a dead-man's repeat.
            IOLoop.current().spawn_callback(self._signal, signal)
            return
        try:
            req = parse(message)
            self.hub.station.apply(req, time.monotonic())
        except RequestError as exc:
            self.send(json.dumps({"type": "error", "status": exc.status, "message": str(exc)}))
            return
        if req.kind != "drive":  # drive repeats at 20 Hz; its answer is the state
            self.send(json.dumps({"type": "ok", "request": req.kind}))
            self.hub.broadcast_state()

    def _microphone(self, status: object) -> None:
        if status not in MIC_STATES:
            self.send(json.dumps({"type": "error", "status": 400, "message": "bad mic status"}))
            return
        if self.hub.microphones.get(self) != status:
            log.info("operator_station: a page's microphone: %s", status)
        self.hub.microphones[self] = str(status)
        self.hub.broadcast_state()

    async def _signal(self, msg: dict) -> None:
        if msg["type"] == "hangup":
            await self.hub.calls.hangup(self)
            return
        sdp = msg.get("sdp")
        if not isinstance(sdp, str):
            self.send(json.dumps({"type": "call_error", "message": "bad call message"}))
            return
        try:
            answer = await self.hub.calls.offer(self, sdp)
        except CallError as exc:
            self.send(json.dumps({"type": "call_error", "message": str(exc)}))
            return
        if self.ws_connection is None:  # the page left while the answer was made
            await self.hub.calls.page_left(self)
            return
        self.send(json.dumps({"type": "call_answer", "sdp": answer}))

    def on_close(self) -> None:
        self.hub.control.discard(self)
        self.hub.microphones.pop(self, None)
        # Robot-side dead-man, fast path: a closed page drives nothing from now on.
        self.hub.station.page_left(time.monotonic())
        IOLoop.current().spawn_callback(self.hub.calls.page_left, self)


class VideoSocket(_Socket):
    """One frame in flight per viewer: the next goes only after the page acks the last,
    and it is always the newest; at most ``fps`` (query, <= max_fps) a second."""

    def open(self) -> None:
        try:
            fps = float(self.get_argument("fps", str(self.hub.max_fps)))
        except ValueError:
            fps = -1.0
        if not 0.0 < fps <= self.hub.max_fps:
            self.close(4400, f"fps must be in (0, {self.hub.max_fps:g}]")
            return
        self.period_s = 1.0 / fps
        self.in_flight = False
        self.sent_seq = 0
        self.sent_s = -1e9
        self.timer: object | None = None
        self.hub.viewers.add(self)
        self.hub.on_video_clients(len(self.hub.viewers))
        self.offer()

    def on_message(self, message: str | bytes) -> None:
        if message == "ack":
            self.in_flight = False
            self.offer()

    def offer(self) -> None:
        frame = self.hub.video.latest()
        if self.in_flight or self.timer is not None or frame is None or frame.seq == self.sent_seq:
            return
        wait_s = self.sent_s + self.period_s - time.monotonic()
        if wait_s > 0:
            self.timer = IOLoop.current().call_later(wait_s, self._timer_fired)
            return
        if self.send(pack(frame), binary=True):
            self.in_flight = True
            self.sent_seq = frame.seq
            self.sent_s = time.monotonic()

    def _timer_fired(self) -> None:
        self.timer = None
        self.offer()

    def on_close(self) -> None:
        if self in self.hub.viewers:
            self.hub.viewers.discard(self)
            self.hub.on_video_clients(len(self.hub.viewers))


def make_app(hub: Hub) -> tornado.web.Application:
    static = str(STATIC_DIR)
    return tornado.web.Application(
        [
            (
                r"/()",
                tornado.web.StaticFileHandler,
                {"path": static, "default_filename": "index.html"},
            ),
            (r"/static/(.*)", tornado.web.StaticFileHandler, {"path": static}),
            (r"/api/state", StateHandler, {"hub": hub}),
            (r"/snapshot\.jpg", SnapshotHandler, {"hub": hub}),
            (r"/ws/control", ControlSocket, {"hub": hub}),
            (r"/ws/video", VideoSocket, {"hub": hub}),
        ],
        websocket_max_message_size=MAX_CALL_MESSAGE_BYTES,
        websocket_ping_interval=2.0,
        websocket_ping_timeout=4.0,
    )


def start_state_push(hub: Hub) -> PeriodicCallback:
    timer = PeriodicCallback(hub.broadcast_state, hub.state_period_s * 1e3)
    timer.start()
    return timer

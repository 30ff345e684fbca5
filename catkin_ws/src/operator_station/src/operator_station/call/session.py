"""The telepresence call's sessions: one WebRTC peer per page, on the robot (aiortc,
asyncio, ROS-free); what they carry is media.py's.

Signalling rides the page's authenticated control WebSocket (web.py): the page sends
``{"type": "call", "sdp": OFFER}``, the robot answers ``{"type": "call_answer", "sdp": ...}``
(aiortc gathers every candidate before answering: no trickle), ``{"type": "hangup"}``
ends it.

The call is not a control path: nothing here reaches the station, and no message of it
refreshes a dead-man.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import gc
import os
import threading
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from pathlib import Path

import av
from aiortc import (
    MediaStreamTrack,
    RTCConfiguration,
    RTCIceServer,
    RTCPeerConnection,
    RTCSessionDescription,
)
from aiortc.contrib.media import MediaPlayer, MediaRelay

from .media import (
    VP8_ONLY,
    EncodedTrack,
    LatestFrame,
    Once,
    SharedVideo,
    Speaker,
    is_file,
    open_microphone,
)

WORKER_NICE = 10  # the calls below the detector and the station's own loop (nice 0); not 19: a
# thread that holds the GIL and waits for the CPU would hold up that loop too
# ``~audio_in: echo``: the robot sends back what it hears from the page (a sound check for
# the operator; the benchmark's round trip).
ECHO = "echo"
# Per-socket ceiling on offers: a page that floods offers is refused, not served.
MIN_OFFER_INTERVAL_S = 1.0
LATE_COLLECT_S = (1.0, 3.0)  # after a hangup: once the jobs in flight are done


def _yield_cpu() -> None:
    # Linux nices threads one by one: the encoders give way to the detector, navbot and
    # this node's own loop (commands, dead-man) whenever the CPU is short.
    os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), WORKER_NICE)


def start_workers(loop: asyncio.AbstractEventLoop, workers: int) -> None:
    """Gives ``loop`` a default executor of ``workers`` threads, all started now, niced.

    aiortc encodes every video and audio frame in the loop's default executor. A fixed
    pool bounds what the calls can take from the detector's CPU, and a call adds no
    thread that outlives it (a lazily grown pool would keep the threads it grew)."""
    pool = concurrent.futures.ThreadPoolExecutor(
        workers, thread_name_prefix="call-worker", initializer=_yield_cpu
    )
    started = threading.Barrier(workers + 1)
    for _ in range(workers):
        pool.submit(started.wait)
    started.wait()
    loop.set_default_executor(pool)


class CallError(RuntimeError):
    """A call request that is refused; the message goes back to the page."""


@dataclass(frozen=True)
class CallConfig:
    """What ``~webrtc``, ``~ice_servers``, ``~audio_in``, ``~audio_out``, ``~max_calls`` and
    ``~call_max_fps`` (the video's highest rate) say."""

    enabled: bool
    ice_servers: tuple[dict, ...]  # each {"urls": [...], "username"?, "credential"?}
    audio_in: str  # ALSA device name, a file path (starts with / or .), "echo", "" for none
    audio_out: str
    max_calls: int
    max_fps: float = 30.0


class Call:
    """One page's peer connection and what it opened; close() releases all of it."""

    def __init__(self, pc: RTCPeerConnection) -> None:
        self.pc = pc
        self.microphone: MediaStreamTrack | None = None  # this call's share of the robot's
        self.video: EncodedTrack | None = None
        self.tasks: set[asyncio.Task] = set()
        self.closed = False

    async def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.video is not None:
            self.video.stop()
        if self.microphone is not None:
            self.microphone.stop()
        await self.pc.close()  # stops the receivers: the speaker's loop ends
        for task in list(self.tasks):
            task.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)


class Calls:
    """Every call on the robot, keyed by the page's control socket."""

    def __init__(
        self,
        cfg: CallConfig,
        frames: LatestFrame,
        on_count: Callable[[int], None],
        warn: Callable[[str], None],
    ) -> None:
        self.cfg = cfg
        self.video = SharedVideo(frames, cfg.max_fps)
        self.on_count = on_count  # the number of calls, each time it changes
        self._calls: dict[object, Call] = {}
        self._last_offer_s: dict[object, float] = {}
        self._say = Once(warn)
        self.speaker = Speaker(cfg.audio_out, self._say)
        self._microphone: MediaPlayer | None = None  # one capture for all the calls
        self._microphone_relay = MediaRelay()
        self.refused = 0
        self._closing = 0  # calls hung up whose connection and files are not closed yet

    @property
    def count(self) -> int:
        return len(self._calls)

    def page_config(self) -> dict:
        """What the page needs to place a call (in the first state its control socket gets)."""
        return {
            "enabled": self.cfg.enabled,
            "ice_servers": list(self.cfg.ice_servers),
        }

    def stats(self) -> dict:
        """``peers``: the peer connections not closed yet, the calls' and those closing."""
        peers = self.count + self._closing
        return {"enabled": self.cfg.enabled, "peers": peers, "refused": self.refused}

    async def offer(self, key: object, sdp: str) -> str:
        """The answer SDP for the page ``key``'s offer; replaces its earlier call."""
        now_s = time.monotonic()
        if not self.cfg.enabled:
            raise CallError("WebRTC is off on this robot (~webrtc)")
        if now_s - self._last_offer_s.get(key, -1e9) < MIN_OFFER_INTERVAL_S:
            self.refused += 1
            raise CallError("offers too frequent")
        self._last_offer_s[key] = now_s
        await self.hangup(key)
        if self.count >= self.cfg.max_calls:
            self.refused += 1
            raise CallError(f"{self.cfg.max_calls} calls already (~max_calls)")
        servers = [RTCIceServer(**s) for s in self.cfg.ice_servers]
        pc = RTCPeerConnection(RTCConfiguration(iceServers=servers))
        call = Call(pc)
        self._calls[key] = call
        self.on_count(self.count)

        relay = MediaRelay()

        @pc.on("track")
        def on_track(track: MediaStreamTrack) -> None:
            if track.kind != "audio":
                return
            if self.cfg.audio_in == ECHO:
                # Runs inside setRemoteDescription, so the echo is in the answer.
                pc.addTrack(relay.subscribe(track))
                track = relay.subscribe(track)
            self._spawn(call, self.speaker.play(call, track))

        @pc.on("connectionstatechange")
        async def on_state() -> None:
            if pc.connectionState in ("failed", "closed") and self._calls.get(key) is call:
                await self.hangup(key)

        try:
            await pc.setRemoteDescription(RTCSessionDescription(sdp=sdp, type="offer"))
            call.video = self.video.subscribe()
            call.video.sender = pc.addTrack(call.video)
            # The packets are VP8 whatever the page prefers, and a page's picture-loss
            # report asks the shared encoder, not this sender, for a keyframe.
            for transceiver in pc.getTransceivers():
                if transceiver.sender is call.video.sender:
                    transceiver.setCodecPreferences(VP8_ONLY)
            call.video.sender._send_keyframe = self.video.request_keyframe  # type: ignore[method-assign]
            if self.cfg.audio_in and self.cfg.audio_in != ECHO:
                call.microphone = self._microphone_share()
                if call.microphone is not None:
                    pc.addTrack(call.microphone)
            await pc.setLocalDescription(await pc.createAnswer())
        except (ValueError, av.FFmpegError) as exc:
            await self.hangup(key)
            raise CallError(f"bad offer: {exc}") from None
        return pc.localDescription.sdp

    def _microphone_share(self) -> MediaStreamTrack | None:
        """The robot's microphone for one more call: opened by the first, shared after."""
        if self._microphone is None:
            self._microphone = open_microphone(self.cfg.audio_in, self._say)
        if self._microphone is None or self._microphone.audio is None:
            self._microphone = None
            return None
        return self._microphone_relay.subscribe(self._microphone.audio)

    def _microphone_unused(self) -> None:
        if self._microphone is not None and not any(c.microphone for c in self._calls.values()):
            if self._microphone.audio is not None:
                self._microphone.audio.stop()  # joins its reader thread and closes its file
            self._microphone = None

    def _spawn(self, call: Call, coro: object) -> None:
        task = asyncio.ensure_future(coro)  # type: ignore[arg-type]
        call.tasks.add(task)
        task.add_done_callback(call.tasks.discard)

    async def hangup(self, key: object) -> None:
        """Ends the call of page ``key`` (no-op without one)."""
        call = self._calls.pop(key, None)
        if call is None:
            return
        self.on_count(self.count)
        self._closing += 1
        try:
            await call.close()
        finally:
            self._closing -= 1
            self._microphone_unused()
        # A closed connection's encoders and decoders sit in reference cycles, each with
        # its codec's native threads: collected now, not at some later collection. A frame
        # still being encoded in the executor holds its encoder until that job ends, so
        # collect again once any such job is done.
        gc.collect()
        loop = asyncio.get_running_loop()
        for delay_s in LATE_COLLECT_S:
            loop.call_later(delay_s, gc.collect)

    async def page_left(self, key: object) -> None:
        self._last_offer_s.pop(key, None)
        await self.hangup(key)

    async def close_all(self) -> None:
        for key in list(self._calls):
            await self.hangup(key)


class CallLoop:
    """The calls on an event loop of their own, in a thread at WORKER_NICE.

    Everything a call does per packet (aiortc's RTP, SRTP and ICE, in Python) and every
    thread it starts (the encoders' pool, aiortc's decoders, the microphone's reader)
    then runs below the detector and below the station's own loop, which keeps the
    commands, the e-stop and the dead-man: a busy call delays neither. The station's loop
    awaits offer/hangup here as it would on Calls."""

    def __init__(self, make: Callable[[LatestFrame], Calls], workers: int) -> None:
        self.loop = asyncio.new_event_loop()
        self.frames = LatestFrame(self.loop)  # put from any thread, read on this loop
        made: concurrent.futures.Future[Calls] = concurrent.futures.Future()

        def run() -> None:
            _yield_cpu()  # before anything starts a thread: they all inherit it
            asyncio.set_event_loop(self.loop)
            start_workers(self.loop, workers)
            made.set_result(make(self.frames))
            self.loop.run_forever()
            self.loop.run_until_complete(self.loop.shutdown_default_executor())
            self.loop.close()

        self._thread = threading.Thread(target=run, name="calls", daemon=True)
        self._thread.start()
        self.calls = made.result(10.0)

    async def _there(self, coro: Coroutine) -> object:
        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(coro, self.loop))

    async def offer(self, key: object, sdp: str) -> str:
        return await self._there(self.calls.offer(key, sdp))  # type: ignore[return-value]

    async def hangup(self, key: object) -> None:
        await self._there(self.calls.hangup(key))

    async def page_left(self, key: object) -> None:
        await self._there(self.calls.page_left(key))

    async def close_all(self) -> None:
        await self._there(self.calls.close_all())

    def page_config(self) -> dict:
        return self.calls.page_config()

    def stats(self) -> dict:
        return self.calls.stats()

    @property
    def count(self) -> int:
        return self.calls.count

    def stop(self) -> None:
        """Ends the loop (after close_all) and joins its threads."""
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5.0)


def check_ice_server(entry: object, name: str, error: type[Exception]) -> dict:
    """One ``~ice_servers`` entry as RTCIceServer's keywords; ``error`` names a bad one."""
    if isinstance(entry, str):
        entry = {"urls": entry}
    if not isinstance(entry, dict) or "urls" not in entry:
        raise error(f'{name}: each entry is a URL or {{"urls": ..., "username", "credential"}}')
    extra = set(entry) - {"urls", "username", "credential"}
    if extra:
        raise error(f"{name}: unknown key(s) {sorted(extra)}")
    urls = [entry["urls"]] if isinstance(entry["urls"], str) else entry["urls"]
    if not urls or not all(
        isinstance(u, str) and u.startswith(("stun:", "turn:", "turns:")) for u in urls
    ):
        raise error(f"{name}: urls must be stun:, turn: or turns: URLs, got {entry['urls']!r}")
    out: dict = {"urls": list(urls)}
    for key in ("username", "credential"):
        if key in entry:
            if not isinstance(entry[key], str):
                raise error(f"{name}: {key} must be a string")
            out[key] = entry[key]
    return out


def check_device(name: str, value: object, error: type[Exception], must_exist: bool) -> str:
    """An ALSA device name or a file path ("" = none); a missing input file is an error."""
    if value is None:
        return ""
    if not isinstance(value, str):
        raise error(f"{name} must be an ALSA device name or a file path, got {value!r}")
    if is_file(value) and must_exist and not Path(value).is_file():
        raise error(f"{name}: no file {value}")
    return value

"""The telepresence call: one WebRTC peer per page, on the robot (aiortc, asyncio, ROS-free).

Signalling rides the page's authenticated control WebSocket (web.py): the page sends
``{"type": "call", "sdp": OFFER}``, the robot answers ``{"type": "call_answer", "sdp": ...}``
(aiortc gathers every candidate before answering: no trickle), ``{"type": "hangup"}``
ends it. The call carries

* video, robot -> page: the newest annotated frame, each frame once, as it comes
  (the camera's rate); aiortc's VP8 encoder follows the page's bandwidth estimate (REMB);
* audio, robot -> page: ``audio_in`` (an ALSA capture device, or a sound file played in
  a loop, which is how the tests give the robot a microphone);
* audio, page -> robot: to ``audio_out`` (an ALSA playback device, or a WAV file written
  afresh by each call). The robot has one speaker: the first call that sends sound has it,
  the others' sound is read and dropped.

The call is not a control path: nothing here reaches the station, and no message of it
refreshes a dead-man. A sound device that cannot open gives one log line per device and
reason, and the call goes on without that sound.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import fractions
import gc
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import av
import numpy as np
from aiortc import (
    MediaStreamTrack,
    RTCConfiguration,
    RTCIceServer,
    RTCPeerConnection,
    RTCSessionDescription,
)
from aiortc.contrib.media import MediaPlayer, MediaRelay
from aiortc.mediastreams import MediaStreamError

VIDEO_CLOCK_HZ = 90_000  # RTP's video clock
VIDEO_TIME_BASE = fractions.Fraction(1, VIDEO_CLOCK_HZ)
SPEAKER_RATE_HZ = 48_000
ALSA = "alsa"
WORKER_NICE = 10  # the encoders' priority below the node's (nice 0)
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
    """What ``~webrtc``, ``~ice_servers``, ``~audio_in``, ``~audio_out``, ``~max_calls`` say."""

    enabled: bool
    ice_servers: tuple[dict, ...]  # each {"urls": [...], "username"?, "credential"?}
    audio_in: str  # ALSA device name, a file path (starts with / or .), "echo", "" for none
    audio_out: str
    max_calls: int


def is_file(device: str) -> bool:
    """``~audio_in`` / ``~audio_out`` name a file (a path) rather than an ALSA device."""
    return device.startswith(("/", "."))


class LatestFrame:
    """The newest annotated frame for the calls: put from any thread, awaited on the loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._lock = threading.Lock()
        self._frame: tuple[int, np.ndarray] | None = None  # (seq, HxWx3 BGR)
        self._changed = asyncio.Event()

    def put(self, bgr: np.ndarray) -> None:
        with self._lock:
            seq = 1 if self._frame is None else self._frame[0] + 1
            self._frame = (seq, bgr)
        self._loop.call_soon_threadsafe(self._changed.set)

    def newest(self) -> tuple[int, np.ndarray] | None:
        with self._lock:
            return self._frame

    async def after(self, seq: int) -> tuple[int, np.ndarray]:
        """The first frame newer than ``seq`` (waits for it)."""
        while True:
            frame = self.newest()
            if frame is not None and frame[0] > seq:
                return frame
            self._changed.clear()
            frame = self.newest()
            if frame is not None and frame[0] > seq:
                return frame
            await self._changed.wait()


class AnnotatedTrack(MediaStreamTrack):
    """The annotated view as a video track: every new frame once, stamped by arrival."""

    kind = "video"

    def __init__(self, frames: LatestFrame) -> None:
        super().__init__()
        self._frames = frames
        self._seq = 0
        self._t0_s: float | None = None

    async def recv(self) -> av.VideoFrame:
        if self.readyState != "live":
            raise MediaStreamError
        self._seq, bgr = await self._frames.after(self._seq)
        now_s = time.monotonic()
        if self._t0_s is None:
            self._t0_s = now_s
        frame = av.VideoFrame.from_ndarray(bgr, format="bgr24")
        frame.pts = int((now_s - self._t0_s) * VIDEO_CLOCK_HZ)
        frame.time_base = VIDEO_TIME_BASE
        return frame


class _Once:
    """Logs each (device, reason) once: a missing card is one line, not one per call."""

    def __init__(self, warn: Callable[[str], None]) -> None:
        self._warn = warn
        self._said: set[str] = set()

    def __call__(self, text: str) -> None:
        if text not in self._said and len(self._said) < 64:
            self._said.add(text)
            self._warn(f"operator_station: {text}")


def _open_microphone(device: str, say: _Once) -> MediaPlayer | None:
    try:
        if is_file(device):
            return MediaPlayer(device, loop=True)
        return MediaPlayer(device, format=ALSA, options={"channels": "1"})
    except (av.FFmpegError, OSError, ValueError) as exc:
        say(f"~audio_in {device!r} cannot be opened ({exc}): the call goes on without it")
        return None


class Speaker:
    """Writes one call's received audio to ``audio_out`` (a WAV file or an ALSA device)."""

    def __init__(self, device: str, say: _Once) -> None:
        self.device = device
        self._say = say
        self.owner: object | None = None

    async def play(self, owner: object, track: MediaStreamTrack) -> None:
        """Consumes ``track`` until it ends; writes it if the speaker is free and opens."""
        container = None
        if self.owner is None and self.device:
            try:
                if is_file(self.device):
                    container = av.open(self.device, mode="w")
                else:
                    container = av.open(self.device, format=ALSA, mode="w")
                stream = container.add_stream("pcm_s16le", rate=SPEAKER_RATE_HZ, layout="mono")
                self.owner = owner
            except (av.FFmpegError, OSError, ValueError) as exc:
                self._say(f"~audio_out {self.device!r} cannot be opened ({exc}): no sound")
                container = None
        try:
            while True:
                frame = await track.recv()
                if container is None:
                    continue
                try:
                    for packet in stream.encode(frame):
                        container.mux(packet)
                except (av.FFmpegError, OSError, ValueError) as exc:
                    self._say(f"~audio_out {self.device!r} failed ({exc}): no sound")
                    container.close()
                    container = None
        except MediaStreamError:
            pass  # the call ended
        finally:
            if container is not None:
                try:
                    for packet in stream.encode(None):
                        container.mux(packet)
                except (av.FFmpegError, OSError, ValueError):
                    pass  # a device gone at the end: nothing left to save
                container.close()
            if self.owner is owner:
                self.owner = None


class Call:
    """One page's peer connection and what it opened; close() releases all of it."""

    def __init__(self, pc: RTCPeerConnection) -> None:
        self.pc = pc
        self.microphone: MediaPlayer | None = None
        self.tasks: set[asyncio.Task] = set()
        self.closed = False

    async def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.microphone is not None and self.microphone.audio is not None:
            self.microphone.audio.stop()  # joins its reader thread and closes its file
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
        self.frames = frames
        self.on_count = on_count  # the number of calls, each time it changes
        self._calls: dict[object, Call] = {}
        self._last_offer_s: dict[object, float] = {}
        self._say = _Once(warn)
        self.speaker = Speaker(cfg.audio_out, self._say)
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
            pc.addTrack(AnnotatedTrack(self.frames))
            if self.cfg.audio_in and self.cfg.audio_in != ECHO:
                call.microphone = _open_microphone(self.cfg.audio_in, self._say)
                if call.microphone is not None and call.microphone.audio is not None:
                    pc.addTrack(call.microphone.audio)
            await pc.setLocalDescription(await pc.createAnswer())
        except (ValueError, av.FFmpegError) as exc:
            await self.hangup(key)
            raise CallError(f"bad offer: {exc}") from None
        return pc.localDescription.sdp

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

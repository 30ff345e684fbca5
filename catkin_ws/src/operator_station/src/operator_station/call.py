"""The telepresence call: one WebRTC peer per page, on the robot (aiortc, asyncio, ROS-free).

Signalling rides the page's authenticated control WebSocket (web.py): the page sends
``{"type": "call", "sdp": OFFER}``, the robot answers ``{"type": "call_answer", "sdp": ...}``
(aiortc gathers every candidate before answering: no trickle), ``{"type": "hangup"}``
ends it. The call carries

* video, robot -> page: the newest annotated frame, each frame once, as it comes
  (the camera's rate), VP8, encoded once for all the calls (SharedVideo) at the lowest
  bandwidth estimate (REMB) any page sends;
* audio, robot -> page: ``audio_in`` (an ALSA capture device, or a sound file played in
  a loop, which is how the tests give the robot a microphone), opened once and shared
  by the calls;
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
import math
import os
import threading
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from pathlib import Path

import av
import cv2
import numpy as np
from aiortc import (
    MediaStreamTrack,
    RTCConfiguration,
    RTCIceServer,
    RTCPeerConnection,
    RTCRtpSender,
    RTCSessionDescription,
)
from aiortc.contrib.media import MediaPlayer, MediaRelay
from aiortc.mediastreams import MediaStreamError

VIDEO_CLOCK_HZ = 90_000  # RTP's video clock
VIDEO_TIME_BASE = fractions.Fraction(1, VIDEO_CLOCK_HZ)
SPEAKER_RATE_HZ = 48_000
ALSA = "alsa"
WORKER_NICE = 10  # the calls below the detector and the station's own loop (nice 0); not 19: a
# thread that holds the GIL and waits for the CPU would hold up that loop too
# ``~audio_in: echo``: the robot sends back what it hears from the page (a sound check for
# the operator; the benchmark's round trip).
ECHO = "echo"
# Per-socket ceiling on offers: a page that floods offers is refused, not served.
MIN_OFFER_INTERVAL_S = 1.0
LATE_COLLECT_S = (1.0, 3.0)  # after a hangup: once the jobs in flight are done
DEFAULT_BITRATE = 500_000  # b/s, until the page's estimate comes (aiortc's own default)
MAX_QUEUED_FRAMES = 30  # a call further behind than this is restarted from a keyframe
VP8_ONLY = [
    codec
    for codec in RTCRtpSender.getCapabilities("video").codecs
    if codec.mimeType in ("video/VP8", "video/rtx")
]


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


def _vp8(width: int, height: int, bitrate: int) -> av.video.codeccontext.VideoCodecContext:
    """A realtime VP8 encoder at ``bitrate`` (CBR), as aiortc's own, on one thread."""
    codec = av.CodecContext.create("libvpx", "w")
    codec.width, codec.height = width, height
    codec.pix_fmt = "yuv420p"
    codec.bit_rate = bitrate
    codec.gop_size = 3000  # a keyframe only when a page asks for one
    codec.qmin, codec.qmax = 2, 56
    codec.thread_count = 1
    codec.options = {
        "bufsize": str(bitrate),
        # libvpx's fastest realtime speed: the encoder shares two cores with the detector.
        "cpu-used": "-16",
        "deadline": "realtime",
        "lag-in-frames": "0",
        "minrate": str(bitrate),  # minrate = maxrate = bit_rate: constant bitrate
        "maxrate": str(bitrate),
        "noise-sensitivity": "4",
        "overshoot-pct": "15",
        "partitions": "0",
        "static-thresh": "1",
        "undershoot-pct": "100",
    }
    return codec


def _sender_bitrate(sender: RTCRtpSender | None) -> int:
    """The bitrate the page last asked of ``sender`` (REMB), or aiortc's default.

    aiortc 1.17 (pinned) keeps it on the sender's packetizer, which it also uses for
    pre-encoded packets: the one place the page's estimate lands."""
    packetizer = getattr(sender, "_RTCRtpSender__encoder", None)
    return int(getattr(packetizer, "target_bitrate", DEFAULT_BITRATE))


class SharedVideo:
    """The annotated view encoded once for every call.

    Each new frame, at most ``max_fps`` a second (the camera's rate by default; a lower one
    spares the encoder, every call's packets and every page's decoder), is encoded once (in
    the loop's niced executor), and every call's track sends the same packets: a call adds
    packetizing, not an encoder. The bitrate is the lowest any page asks for (REMB), so the
    slowest link sets it; a page that joins or loses a picture (PLI/FIR) gets a keyframe."""

    def __init__(self, frames: LatestFrame, max_fps: float = 30.0) -> None:
        self._frames = frames
        # A frame this soon after the last one encoded waits for the next: 0.9 of the
        # period, so that 30 frames/s in give 15 out, not every third one.
        self.min_period_s = 0.9 / max_fps
        self._tracks: set[EncodedTrack] = set()
        self._task: asyncio.Task | None = None
        self._codec: av.video.codeccontext.VideoCodecContext | None = None
        self._codec_lock = threading.Lock()  # the codec is used in the executor's threads
        self._generation = 0  # bumped when the last call leaves: late jobs then do nothing
        self._keyframe = False
        self.encoded = 0  # frames encoded, for all the calls together

    def subscribe(self) -> EncodedTrack:
        """A track for one call; it joins the encoder when its sender first asks for a frame."""
        return EncodedTrack(self)

    def join(self, track: EncodedTrack) -> None:
        self._tracks.add(track)
        self._keyframe = True
        if self._task is None:
            self._task = asyncio.ensure_future(self._run())

    def leave(self, track: EncodedTrack) -> None:
        self._tracks.discard(track)
        if self._tracks or self._task is None:
            return
        self._task.cancel()
        self._task = None
        self._generation += 1
        asyncio.get_running_loop().run_in_executor(None, self._drop_codec)

    def request_keyframe(self) -> None:
        self._keyframe = True

    def bitrate(self) -> int:
        return min((_sender_bitrate(t.sender) for t in self._tracks), default=DEFAULT_BITRATE)

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        generation = self._generation
        seq, t0_s, last_s = 0, time.monotonic(), -math.inf
        while True:
            seq, bgr = await self._frames.after(seq)
            now_s = time.monotonic()
            if now_s - last_s < self.min_period_s and not self._keyframe:
                continue
            last_s = now_s
            pts = int((now_s - t0_s) * VIDEO_CLOCK_HZ)
            keyframe, self._keyframe = self._keyframe, False
            packets = await loop.run_in_executor(
                None, self._encode, bgr, pts, keyframe, self.bitrate(), generation
            )
            for track in list(self._tracks):
                for packet in packets:
                    track.put(packet)

    def _encode(
        self, bgr: np.ndarray, pts: int, keyframe: bool, bitrate: int, generation: int
    ) -> list[av.Packet]:
        with self._codec_lock:
            if generation != self._generation:
                return []  # the calls it was for have all left
            bgr = bgr[: bgr.shape[0] // 2 * 2, : bgr.shape[1] // 2 * 2]  # 4:2:0 wants even sides
            height, width = bgr.shape[:2]
            codec = self._codec
            if codec is not None and (
                (codec.width, codec.height) != (width, height)
                or abs(bitrate - codec.bit_rate) > 0.1 * codec.bit_rate
            ):
                codec = None  # a new size or bitrate: a new encoder, which starts on a keyframe
            if codec is None:
                codec = self._codec = _vp8(width, height, bitrate)
            yuv = cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_I420)  # half the time of swscale's
            frame = av.VideoFrame.from_ndarray(yuv, format="yuv420p")
            frame.pts = pts
            frame.time_base = VIDEO_TIME_BASE
            if keyframe:
                frame.pict_type = av.video.frame.PictureType.I
            packets = codec.encode(frame)
            for packet in packets:
                packet.pts = pts
                packet.time_base = VIDEO_TIME_BASE
            self.encoded += 1
            return packets

    def _drop_codec(self) -> None:
        with self._codec_lock:
            self._codec = None


class EncodedTrack(MediaStreamTrack):
    """One call's view of the shared video: its queue of encoded frames, from a keyframe."""

    kind = "video"

    def __init__(self, video: SharedVideo) -> None:
        super().__init__()
        self._video = video
        self._queue: asyncio.Queue[av.Packet] = asyncio.Queue()
        self._joined = False
        self._started = False  # a keyframe is queued: what follows can be decoded
        self.sender: RTCRtpSender | None = None

    def put(self, packet: av.Packet) -> None:
        if self._queue.qsize() >= MAX_QUEUED_FRAMES:
            # This call's link does not keep up: drop what it has not sent, and start it
            # again from a keyframe rather than let it fall further behind.
            while not self._queue.empty():
                self._queue.get_nowait()
            self._started = False
            self._video.request_keyframe()
        if not self._started and not packet.is_keyframe:
            return
        self._started = True
        self._queue.put_nowait(packet)

    async def recv(self) -> av.Packet:
        if self.readyState != "live":
            raise MediaStreamError
        if not self._joined:
            self._joined = True
            self._video.join(self)
        return await self._queue.get()

    def stop(self) -> None:
        if self._joined:
            self._joined = False
            self._video.leave(self)
        super().stop()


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
        self._say = _Once(warn)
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
            self._microphone = _open_microphone(self.cfg.audio_in, self._say)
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

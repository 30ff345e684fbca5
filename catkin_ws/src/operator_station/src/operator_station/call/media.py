"""The call's media (aiortc, ROS-free): the robot's video encoded once for every call, the
robot's microphone shared by the calls, and its one speaker.

* video, robot -> page: the newest annotated frame, each frame once, as it comes
  (the camera's rate), VP8, encoded once for all the calls (SharedVideo) at the lowest
  bandwidth estimate (REMB) any page sends;
* audio, robot -> page: ``audio_in`` (an ALSA capture device, or a sound file played in
  a loop, which is how the tests give the robot a microphone), opened once and shared
  by the calls;
* audio, page -> robot: to ``audio_out`` (an ALSA playback device, or a WAV file written
  afresh by each call). The robot has one speaker: the first call that sends sound has it,
  the others' sound is read and dropped.

A sound device that cannot open gives one log line per device and reason, and the call goes
on without that sound.
"""

from __future__ import annotations

import asyncio
import fractions
import math
import threading
import time
from collections.abc import Callable

import av
import cv2
import numpy as np
from aiortc import (
    MediaStreamTrack,
    RTCRtpSender,
)
from aiortc.contrib.media import MediaPlayer
from aiortc.mediastreams import MediaStreamError

VIDEO_CLOCK_HZ = 90_000  # RTP's video clock
VIDEO_TIME_BASE = fractions.Fraction(1, VIDEO_CLOCK_HZ)
SPEAKER_RATE_HZ = 48_000
ALSA = "alsa"
DEFAULT_BITRATE = 500_000  # b/s, until the page's estimate comes (aiortc's own default)
MAX_QUEUED_FRAMES = 30  # a call further behind than this is restarted from a keyframe
VP8_ONLY = [
    codec
    for codec in RTCRtpSender.getCapabilities("video").codecs
    if codec.mimeType in ("video/VP8", "video/rtx")
]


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


class Once:
    """Logs each (device, reason) once: a missing card is one line, not one per call."""

    def __init__(self, warn: Callable[[str], None]) -> None:
        self._warn = warn
        self._said: set[str] = set()

    def __call__(self, text: str) -> None:
        if text not in self._said and len(self._said) < 64:
            self._said.add(text)
            self._warn(f"operator_station: {text}")


def open_microphone(device: str, say: Once) -> MediaPlayer | None:
    try:
        if is_file(device):
            return MediaPlayer(device, loop=True)
        return MediaPlayer(device, format=ALSA, options={"channels": "1"})
    except (av.FFmpegError, OSError, ValueError) as exc:
        say(f"~audio_in {device!r} cannot be opened ({exc}): the call goes on without it")
        return None


class Speaker:
    """Writes one call's received audio to ``audio_out`` (a WAV file or an ALSA device)."""

    def __init__(self, device: str, say: Once) -> None:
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

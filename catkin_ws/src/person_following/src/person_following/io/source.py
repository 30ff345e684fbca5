"""Frames from a camera, a device path or a video file, in a thread of their own.

Shared by the ``camera`` node (the robot's camera as CompressedImage, for a
follower on another host) and ``people_and_distance _camera:=...``. No rospy.

A camera that is unplugged (or never there), a device that vanishes, or a video
file that ends is reported in one line and retried (a file is played again from
its start, so it stands in for a camera that never ends); meanwhile no frames
arrive, and the consumers' stale-frame timers keep the robot stopped.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

RETRY_PERIOD_S = 1.0
CONFIG_DIR = Path(__file__).resolve().parents[3] / "config"
CAMERA_DEFAULTS_FILE = CONFIG_DIR / "camera.yaml"
MIN_SIZE_PX, MAX_SIZE_PX = 16, 4096
MAX_RATE_HZ = 120.0


class SourceError(ValueError):
    """The camera parameter is unusable."""


def parse_source(spec: str, name: str = "camera") -> int | str:
    """'0' -> camera index 0; a path or URL stays a string. ``name`` is the parameter's."""
    spec = str(spec).strip()
    if spec.isdigit():
        return int(spec)
    if spec.startswith("/dev/") or Path(spec).exists():
        return spec
    raise SourceError(
        f"parameter ~{name}: {spec!r} is neither a camera index, "
        "a device path nor an existing video file"
    )


@dataclass(frozen=True)
class CameraConfig:
    """The camera node's private parameters (documented in config/camera.yaml)."""

    device: str
    width_px: int
    height_px: int
    rate_hz: float
    jpeg_quality: int
    topic: str
    frame_id: str
    camera_info_url: str  # "" = no CameraInfo


def camera_defaults(path: Path = CAMERA_DEFAULTS_FILE) -> dict[str, Any]:
    """The documented defaults of the camera node."""
    return yaml.safe_load(path.read_text())


def _int(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
        raise SourceError(f"parameter ~{name} must be an integer, got {value!r}")
    if not low <= value <= high:
        raise SourceError(f"parameter ~{name} must be in [{low}, {high}], got {value!r}")
    return int(value)


def camera_config(given: dict[str, Any]) -> CameraConfig:
    """``given`` (parameter name -> value) over the defaults, checked.

    Raises SourceError naming the first bad or unknown parameter.
    """
    base = camera_defaults()
    unknown = sorted(set(given) - set(base))
    if unknown:
        raise SourceError(f"unknown parameter(s): {', '.join('~' + u for u in unknown)}")
    p = {**base, **given}
    device = str(p["device"]).strip()
    if not device:
        raise SourceError("parameter ~device must be set (0, /dev/video0 or a video file)")
    parse_source(device, "device")  # names the parameter if it cannot be a source
    rate = p["rate_hz"]
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not math.isfinite(rate):
        raise SourceError(f"parameter ~rate_hz must be a number, got {rate!r}")
    if not 0 < rate <= MAX_RATE_HZ:
        raise SourceError(f"parameter ~rate_hz must be in (0, {MAX_RATE_HZ:g}], got {rate!r}")
    for name in ("topic", "frame_id"):
        if not isinstance(p[name], str) or not p[name].strip():
            raise SourceError(f"parameter ~{name} must be a non-empty string, got {p[name]!r}")
    if not p["topic"].rstrip("/").endswith("/compressed"):
        raise SourceError(
            f"parameter ~topic must end in /compressed (CompressedImage), got {p['topic']!r}"
        )
    return CameraConfig(
        device=device,
        width_px=_int("width_px", p["width_px"], MIN_SIZE_PX, MAX_SIZE_PX),
        height_px=_int("height_px", p["height_px"], MIN_SIZE_PX, MAX_SIZE_PX),
        rate_hz=float(rate),
        jpeg_quality=_int("jpeg_quality", p["jpeg_quality"], 1, 100),
        topic=p["topic"],
        frame_id=p["frame_id"],
        camera_info_url=str(p["camera_info_url"]).strip(),
    )


def fit(frame: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """``frame`` at width_px x height_px (a camera may ignore the size asked for)."""
    if frame.shape[1] == width_px and frame.shape[0] == height_px:
        return frame
    return cv2.resize(frame, (width_px, height_px), interpolation=cv2.INTER_AREA)


def write_video(frames: Iterable[np.ndarray], out: Path, fps: float = 15.0) -> Path:
    """BGR frames (all of one size) as an MJPG AVI at ``out``: a camera's stand-in.

    Raises SourceError if there is no frame or OpenCV cannot write ``out``.
    """
    writer = None
    for frame in frames:
        if writer is None:
            h, w = frame.shape[:2]
            writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
            if not writer.isOpened():
                raise SourceError(f"cannot write a video to {out}")
        writer.write(frame)
    if writer is None:
        raise SourceError(f"no frames to write to {out}")
    writer.release()
    return out


class CameraSource:
    """Calls ``on_frame(bgr)`` for every frame read, from a daemon thread.

    ``rate_hz`` > 0 caps the frames delivered (a file is played at that rate, a
    camera's extra frames are read and dropped, so the newest is sent, never a
    backlog); 0 plays a file at its own rate and delivers every camera frame.
    ``repeat_file`` plays a video file again when it ends, else the source stops.
    """

    def __init__(
        self,
        spec: str,
        width_px: int,
        height_px: int,
        on_frame: Callable[[np.ndarray], None],
        log: Callable[[str], None] = print,
        rate_hz: float = 0.0,
        repeat_file: bool = False,
        param_name: str = "camera",
    ) -> None:
        self.source = parse_source(spec, param_name)
        self.size = (width_px, height_px)
        self.on_frame = on_frame
        self.log = log
        self.rate_hz = rate_hz
        self.repeat_file = repeat_file
        self.is_file = isinstance(self.source, str) and not self.source.startswith("/dev/")
        self.frames = 0
        self._outage_reported = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _open(self) -> cv2.VideoCapture | None:
        cap = cv2.VideoCapture(self.source)
        if not cap.isOpened():
            cap.release()
            return None
        if not self.is_file:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.size[0])
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.size[1])
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # newest frame, not a backlog
            if self.rate_hz:
                cap.set(cv2.CAP_PROP_FPS, self.rate_hz)
        return cap

    def _period_s(self, cap: cv2.VideoCapture) -> float:
        if self.rate_hz:
            return 1.0 / self.rate_hz
        if self.is_file:  # play a file at its own rate, as a camera would deliver it
            return 1.0 / (cap.get(cv2.CAP_PROP_FPS) or 30.0)
        return 0.0

    def _outage(self, why: str) -> None:
        """One log line per outage (cleared by the next frame delivered)."""
        if not self._outage_reported:
            self.log(
                f"camera {self.source!r} {why}; retrying every {RETRY_PERIOD_S:.0f} s "
                "(robot stays stopped)"
            )
            self._outage_reported = True

    def _run(self) -> None:
        announced = False
        while not self._stop.is_set():
            cap = self._open()
            if cap is None:
                self._outage("not available")
                self._stop.wait(RETRY_PERIOD_S)
                continue
            if not announced:  # a file played again, or a camera back, is announced once
                self.log(f"camera {self.source!r} opened")
                announced = True
            ended = self._stream(cap)
            cap.release()
            if not ended:
                continue
            if self.is_file and not self.repeat_file:
                self.log(f"camera {self.source!r}: end of video")
                return
            if self.is_file:
                self.log(f"camera {self.source!r}: end of video, playing it again")
            else:
                announced = self._outage_reported  # announce it again once it delivers
                self._outage("read failed (unplugged?)")
                self._stop.wait(RETRY_PERIOD_S)

    def _stream(self, cap: cv2.VideoCapture) -> bool:
        """Deliver frames until a read fails (True) or stop() (False)."""
        period_s = self._period_s(cap)
        next_s = time.monotonic()
        while not self._stop.is_set():
            ok, frame = cap.read()
            if not ok or frame is None:
                return True
            now_s = time.monotonic()
            if not self.is_file and period_s and now_s < next_s:
                continue  # a camera faster than rate_hz: drop, the next read is newer
            self.frames += 1
            self._outage_reported = False
            self.on_frame(frame)
            next_s = max(next_s + period_s, now_s) if period_s else now_s
            if self.is_file and period_s:
                self._stop.wait(max(0.0, next_s - time.monotonic()))
        return False

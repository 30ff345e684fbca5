"""Frames from a camera, a device path or a video file, in a thread of their own.

A camera that is unplugged (or never there) is reported once and retried;
meanwhile no frames arrive, and the node's stale-frame timer keeps the robot
stopped.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

RETRY_PERIOD_S = 1.0


class SourceError(ValueError):
    """The camera parameter is unusable."""


def parse_source(spec: str) -> int | str:
    """'0' -> camera index 0; a path or URL stays a string."""
    spec = str(spec).strip()
    if spec.isdigit():
        return int(spec)
    if spec.startswith("/dev/") or Path(spec).exists():
        return spec
    raise SourceError(
        f"parameter ~camera: {spec!r} is neither a camera index, "
        "a device path nor an existing video file"
    )


class CameraSource:
    """Calls ``on_frame(bgr)`` for every frame read, from a daemon thread."""

    def __init__(
        self,
        spec: str,
        width_px: int,
        height_px: int,
        on_frame: Callable[[np.ndarray], None],
        log: Callable[[str], None] = print,
    ) -> None:
        self.source = parse_source(spec)
        self.size = (width_px, height_px)
        self.on_frame = on_frame
        self.log = log
        self.is_file = isinstance(self.source, str) and not self.source.startswith("/dev/")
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
        return cap

    def _run(self) -> None:
        reported = False
        while not self._stop.is_set():
            cap = self._open()
            if cap is None:
                if not reported:
                    self.log(
                        f"camera {self.source!r} not available; retrying every "
                        f"{RETRY_PERIOD_S:.0f} s (robot stays stopped)"
                    )
                    reported = True
                self._stop.wait(RETRY_PERIOD_S)
                continue
            self.log(f"camera {self.source!r} opened")
            reported = False
            period_s = 1.0 / (cap.get(cv2.CAP_PROP_FPS) or 30.0) if self.is_file else 0.0
            while not self._stop.is_set():
                t0 = time.monotonic()
                ok, frame = cap.read()
                if not ok or frame is None:
                    self.log(
                        f"camera {self.source!r}: "
                        + ("end of video" if self.is_file else "read failed (unplugged?)")
                    )
                    break
                self.on_frame(frame)
                if period_s:  # play a file at its own rate, as a camera would deliver it
                    self._stop.wait(max(0.0, period_s - (time.monotonic() - t0)))
            cap.release()
            if self.is_file:
                return

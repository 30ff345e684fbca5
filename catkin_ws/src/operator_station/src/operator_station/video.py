"""The newest annotated frame as JPEG, shared by every client (ROS-free).

The ROS callback offers each raw frame; at most ``max_fps`` of them are encoded (once,
whatever the number of clients), and only the newest is kept: a client that is slow
gets fewer frames, never older ones, and never holds anything up.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class JpegFrame:
    seq: int
    stamp_ns: int  # the camera frame's stamp
    jpeg: bytes


class LatestJpeg:
    def __init__(self, quality: int, max_fps: float) -> None:
        self.quality = quality
        self.min_period_s = 1.0 / max_fps
        self._lock = threading.Lock()
        self._frame: JpegFrame | None = None
        self._last_encode_s = -1e9
        self.encoded = 0
        self.skipped = 0

    def due(self, now_s: float) -> bool:
        """Whether a frame offered now would be encoded (callers may skip decoding)."""
        if now_s - self._last_encode_s >= self.min_period_s:
            return True
        self.skipped += 1
        return False

    def put(self, bgr: np.ndarray, stamp_ns: int, now_s: float) -> JpegFrame | None:
        """Encode ``bgr`` (HxWx3 uint8) as the newest frame; None if the encoder failed."""
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if not ok:
            return None
        with self._lock:
            seq = 1 if self._frame is None else self._frame.seq + 1
            self._frame = JpegFrame(seq, stamp_ns, buf.tobytes())
            self._last_encode_s = now_s
            self.encoded += 1
            return self._frame

    def latest(self) -> JpegFrame | None:
        with self._lock:
            return self._frame


def pack(frame: JpegFrame) -> bytes:
    """The video WebSocket's binary message: stamp (ns, 8 bytes big-endian), seq (4), JPEG."""
    return (
        frame.stamp_ns.to_bytes(8, "big") + (frame.seq & 0xFFFFFFFF).to_bytes(4, "big") + frame.jpeg
    )

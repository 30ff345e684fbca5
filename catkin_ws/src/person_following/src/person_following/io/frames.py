"""Decoding camera frames from ROS message fields, without cv_bridge.

cv_bridge drags in Debian's OpenCV and breaks with numpy 2; sensor_msgs/Image
is a strided byte buffer and CompressedImage is what cv2.imdecode reads.
"""

from __future__ import annotations

import cv2
import numpy as np

_CHANNELS = {"bgr8": 3, "rgb8": 3, "mono8": 1, "bgra8": 4, "rgba8": 4}


class FrameError(ValueError):
    """A frame that cannot be decoded; the message says why."""


def decode_raw(encoding: str, width: int, height: int, step: int, data: bytes) -> np.ndarray:
    """sensor_msgs/Image fields -> HxWx3 BGR uint8. Supports bgr8, rgb8, mono8, bgra8, rgba8."""
    channels = _CHANNELS.get(encoding)
    if channels is None:
        raise FrameError(
            f"unsupported image encoding {encoding!r} (use one of {', '.join(sorted(_CHANNELS))})"
        )
    if width <= 0 or height <= 0:
        raise FrameError(f"empty image ({width}x{height})")
    if step < width * channels:
        raise FrameError(f"image step {step} is smaller than width*channels {width * channels}")
    if len(data) < step * height:
        raise FrameError(f"image data truncated: {len(data)} bytes, need {step * height}")
    rows = np.frombuffer(data, np.uint8, count=step * height).reshape(height, step)
    pixels = rows[:, : width * channels].reshape(height, width, channels)
    if encoding == "bgr8":
        return pixels.copy()
    code = {
        "rgb8": cv2.COLOR_RGB2BGR,
        "mono8": cv2.COLOR_GRAY2BGR,
        "bgra8": cv2.COLOR_BGRA2BGR,
        "rgba8": cv2.COLOR_RGBA2BGR,
    }[encoding]
    return cv2.cvtColor(pixels, code)


def decode_compressed(data: bytes) -> np.ndarray:
    """sensor_msgs/CompressedImage data (JPEG/PNG) -> HxWx3 BGR uint8."""
    if not data:
        raise FrameError("empty compressed image")
    frame = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if frame is None:
        raise FrameError(f"compressed image could not be decoded ({len(data)} bytes)")
    return frame


def check_size(frame: np.ndarray, width_px: int, height_px: int, calibrated: str) -> None:
    """FrameError unless ``frame`` is ``width_px`` x ``height_px``, the size ``calibrated``
    (what measured the lens, named as the user set it) was made at: its focal length and
    principal point are in that size's pixels."""
    h, w = frame.shape[:2]
    if (w, h) != (width_px, height_px):
        raise FrameError(
            f"the frame is {w}x{h} px, {calibrated} is {width_px}x{height_px}: calibrate the "
            "camera at the size it streams, or set the camera to that size"
        )


def encode_jpeg(frame: np.ndarray, quality: int) -> bytes:
    """HxWx3 BGR uint8 -> JPEG bytes at ``quality`` (1..100), for sensor_msgs/CompressedImage."""
    ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise FrameError(f"frame of shape {frame.shape} could not be JPEG-encoded")
    return jpeg.tobytes()

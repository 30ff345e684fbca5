"""Frames as the node receives them, from image files, folders and bags: for the measuring tools.

bench, quality and the detector comparison read their frames here, so each sees
the same bytes (a camera's JPEG, or a bag's message) that people_and_distance decodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from person_following.io.bagio import read_images
from person_following.io.frames import decode_compressed, decode_raw

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
JPEG_QUALITY = 90  # frames rebuilt from image files are re-encoded like a webcam's MJPEG


class FrameSetError(RuntimeError):
    """Frames that cannot be read; the message says which."""


@dataclass(frozen=True)
class EncodedFrame:
    """A frame as it arrives at the node: a CompressedImage's bytes or an Image's fields."""

    source: str
    data: bytes
    encoding: str = ""  # "" = compressed (JPEG/PNG); else sensor_msgs/Image encoding
    width: int = 0
    height: int = 0
    step: int = 0
    truth: dict | None = None  # the bag's /ground_truth for it (None for image files)

    def decode(self) -> np.ndarray:
        if not self.encoding:
            return decode_compressed(self.data)
        return decode_raw(self.encoding, self.width, self.height, self.step, self.data)


def _image_file(path: Path) -> EncodedFrame:
    data = path.read_bytes()
    if path.suffix.lower() not in (".jpg", ".jpeg"):
        # A camera topic carries JPEG; keep decode cost comparable to one.
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise FrameSetError(f"{path}: not a readable image")
        data = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1].tobytes()
    return EncodedFrame(str(path), data)


def read_bag(path: Path, topic: str = "") -> list[EncodedFrame]:
    """Image and CompressedImage messages of a ROS1 bag, in bag order (rosbags, no ROS);
    every image topic unless ``topic`` names one."""
    out: list[EncodedFrame] = []
    for im in read_images(path, topic, every_topic=not topic):
        name = f"{path.name}:{im.topic}#{len(out)}"
        m = im.msg
        if im.compressed:
            out.append(EncodedFrame(name, bytes(m.data), truth=im.truth))
        else:
            out.append(
                EncodedFrame(
                    name, bytes(m.data), m.encoding, m.width, m.height, m.step, truth=im.truth
                )
            )
    return out


def load_frames(paths: list[str], topic: str = "") -> list[EncodedFrame]:
    """Frames from image files, directories of them, and .bag files, in the order given."""
    frames: list[EncodedFrame] = []
    for name in paths:
        path = Path(name)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            frames += [_image_file(p) for p in files]
            frames += [f for p in sorted(path.glob("*.bag")) for f in read_bag(p, topic)]
        elif path.suffix == ".bag":
            frames += read_bag(path, topic)
        elif path.is_file():
            frames.append(_image_file(path))
        else:
            raise FrameSetError(f"{name}: no such file or directory")
    if not frames:
        raise FrameSetError("no frames found in " + " ".join(paths))
    return frames

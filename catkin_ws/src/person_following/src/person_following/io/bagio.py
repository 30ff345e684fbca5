"""Reading camera frames and ground truth out of ROS1 bags, without ROS (rosbags library).

Used by the benchmark, the experiments report and the tracking evaluation,
so every offline tool sees a bag exactly as the node does on replay.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from person_following.io.frames import FrameError, decode_compressed, decode_raw

CAMERA_TOPIC = "/camera/image_raw/compressed"
TRUTH_TOPIC = "/ground_truth"


IMAGE_TYPES = ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")


@dataclass
class BagImage:
    """One image message as recorded (not decoded); ``truth`` is its /ground_truth JSON."""

    stamp_ns: int
    topic: str
    msg: object  # sensor_msgs CompressedImage or Image, as rosbags deserializes it
    truth: dict | None

    @property
    def compressed(self) -> bool:
        return hasattr(self.msg, "format")

    def decode(self) -> np.ndarray:
        """HxWx3 BGR uint8; raises FrameError for an undecodable frame."""
        m = self.msg
        if self.compressed:
            return decode_compressed(bytes(m.data))
        return decode_raw(m.encoding, m.width, m.height, m.step, bytes(m.data))


@dataclass
class BagFrame:
    """One camera frame; ``truth`` is the bag's /ground_truth JSON for it, if any."""

    stamp_ns: int
    frame_bgr: np.ndarray
    truth: dict | None


def read_images(path: Path, topic: str = "", every_topic: bool = False) -> Iterator[BagImage]:
    """The image messages of ``path`` in bag order, each paired with its ground truth by stamp.

    ``topic`` names the image topic; "" picks the camera (CAMERA_TOPIC, else the first
    image topic), or, with ``every_topic``, takes every image topic. Raises FrameError for
    a bag without the image topic asked for (with ``every_topic``: yields nothing).
    """
    with AnyReader([Path(path)]) as reader:
        cams = [
            c
            for c in reader.connections
            if c.msgtype in IMAGE_TYPES and (not topic or c.topic == topic)
        ]
        if not cams and not every_topic:
            raise FrameError(f"{path}: no camera topic ({topic or 'any image'})")
        if cams and not every_topic:
            cams = [next((c for c in cams if c.topic == CAMERA_TOPIC), cams[0])]
        truths: dict[int, dict] = {}
        truth_conns = [c for c in reader.connections if c.topic == TRUTH_TOPIC]
        # rosbags reads every connection when given none: a bag without ground truth
        # (any robot recording) must not have its images parsed as JSON.
        for conn, _, raw in reader.messages(connections=truth_conns) if truth_conns else ():
            data = json.loads(reader.deserialize(raw, conn.msgtype).data)
            truths[int(data["stamp_ns"])] = data
        if not cams:
            return
        for conn, _, raw in reader.messages(connections=cams):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            yield BagImage(stamp_ns, conn.topic, msg, truths.get(stamp_ns))


def read_frames(path: Path, camera_topic: str = "") -> Iterator[BagFrame]:
    """The camera's frames of ``path``, decoded, in order, with their ground truth.

    ``camera_topic`` "" picks CAMERA_TOPIC, else the first CompressedImage or Image topic.
    Raises FrameError for a bag without a camera topic.
    """
    for image in read_images(path, camera_topic):
        yield BagFrame(image.stamp_ns, image.decode(), image.truth)

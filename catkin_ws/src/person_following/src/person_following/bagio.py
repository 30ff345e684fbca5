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

from .frames import FrameError, decode_compressed, decode_raw

CAMERA_TOPIC = "/camera/image_raw/compressed"
TRUTH_TOPIC = "/ground_truth"


@dataclass
class BagFrame:
    """One camera frame; ``truth`` is the bag's /ground_truth JSON for it, if any."""

    stamp_ns: int
    frame_bgr: np.ndarray
    truth: dict | None


def _decode(msg: object) -> np.ndarray:
    if hasattr(msg, "format"):
        return decode_compressed(bytes(msg.data))
    return decode_raw(msg.encoding, msg.width, msg.height, msg.step, bytes(msg.data))


def read_frames(path: Path, camera_topic: str = "") -> Iterator[BagFrame]:
    """Frames of ``path`` in order, each paired with its ground truth by stamp.

    ``camera_topic`` "" picks the first CompressedImage or Image topic.
    Raises FrameError for a bag without a camera topic.
    """
    with AnyReader([Path(path)]) as reader:
        cams = [
            c
            for c in reader.connections
            if c.msgtype in ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")
            and (not camera_topic or c.topic == camera_topic)
        ]
        if not cams:
            raise FrameError(f"{path}: no camera topic ({camera_topic or 'any image'})")
        cam = next((c for c in cams if c.topic == CAMERA_TOPIC), cams[0])
        truths: dict[int, dict] = {}
        truth_conns = [c for c in reader.connections if c.topic == TRUTH_TOPIC]
        for conn, _, raw in reader.messages(connections=truth_conns):
            data = json.loads(reader.deserialize(raw, conn.msgtype).data)
            truths[int(data["stamp_ns"])] = data
        for conn, _, raw in reader.messages(connections=[cam]):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            yield BagFrame(stamp_ns, _decode(msg), truths.get(stamp_ns))

"""The camera node: the robot's camera as sensor_msgs/CompressedImage (JPEG), ROS glue only.

``rosrun person_following camera _device:=/dev/video0`` (parameters: config/camera.yaml).
Detection can then run on another host (README "Two machines"). Each frame is stamped
with this host's clock when it is read, so the robot can later judge the age of a
command computed from it on that same clock. The capture itself is ``source.py``'s,
shared with ``people_and_distance _camera:=...``, which republishes through
``JpegPublisher`` as well.
"""

from __future__ import annotations

import time

import numpy as np
import rospy
from robot_common import masterwatch
from robot_common.ratelog import RateLimitedLog
from robot_common.rosparams import private_params
from sensor_msgs.msg import CameraInfo, CompressedImage

from person_following.io import camera_info
from person_following.io.frames import FrameError, encode_jpeg
from person_following.io.source import (
    CameraSource,
    SourceError,
    camera_config,
    camera_defaults,
    fit,
)

NODE_NAME = "camera"


class JpegPublisher:
    """Publishes BGR frames as JPEG CompressedImage on ``topic``, and ``info`` (if any) as
    CameraInfo beside each (camera_info.topic_beside), with the frame's stamp and frame_id."""

    def __init__(
        self,
        topic: str,
        quality: int,
        frame_id: str = "camera_optical_frame",
        info: CameraInfo | None = None,
    ) -> None:
        self.quality = quality
        self.frame_id = frame_id
        # queue_size 1: a slow subscriber (or a link that is down) gets the newest frame
        # when it is back, not a backlog of old ones.
        self.pub = rospy.Publisher(topic, CompressedImage, queue_size=1)
        self.info = info
        self.info_pub = (
            rospy.Publisher(camera_info.topic_beside(topic), CameraInfo, queue_size=1)
            if info is not None
            else None
        )
        self.bytes_sent = 0
        self.faults = RateLimitedLog(rospy.logwarn)

    def has_subscribers(self) -> bool:
        return self.pub.get_num_connections() > 0

    def publish(self, frame: np.ndarray, stamp: rospy.Time) -> None:
        """Encode and publish; a frame that cannot be encoded is logged and skipped."""
        try:
            data = encode_jpeg(frame, self.quality)
        except FrameError as exc:
            self.faults("jpeg_encode", f"camera: frame skipped: {exc}")
            return
        msg = CompressedImage(format="jpeg", data=data)
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        self.pub.publish(msg)
        self.bytes_sent += len(data)
        if self.info_pub is not None:
            self.info.header = msg.header
            self.info_pub.publish(self.info)


def read_config():  # noqa: ANN201 - source.CameraConfig
    """Private parameters over config/camera.yaml, checked (SourceError names a bad one)."""
    return camera_config(private_params(nested=camera_defaults()))


def main() -> int:
    rospy.init_node(NODE_NAME)
    try:
        cfg = read_config()
        info = camera_info.load(cfg.camera_info_url) if cfg.camera_info_url else None
        if info is not None and (info.width, info.height) != (cfg.width_px, cfg.height_px):
            raise SourceError(
                f"parameter ~camera_info_url: {cfg.camera_info_url} is for "
                f"{info.width}x{info.height} images, ~width_px/~height_px are "
                f"{cfg.width_px}x{cfg.height_px}"
            )
    except (SourceError, camera_info.CameraInfoError) as exc:
        rospy.logfatal("camera: %s", exc)
        return 2
    rospy.loginfo("camera: parameters %s", cfg)
    out = JpegPublisher(cfg.topic, cfg.jpeg_quality, cfg.frame_id, info)

    def on_frame(frame: np.ndarray) -> None:
        stamp = rospy.Time.now()  # when it was read, on this host's clock
        out.publish(fit(frame, cfg.width_px, cfg.height_px), stamp)

    source = CameraSource(
        cfg.device,
        cfg.width_px,
        cfg.height_px,
        on_frame=on_frame,
        log=lambda text: rospy.logwarn("camera: %s", text),
        rate_hz=cfg.rate_hz,
        repeat_file=True,
        param_name="device",
    )
    source.start()
    rospy.on_shutdown(source.stop)
    # After a roscore restart the new master knows no publisher of ours: re-executed, the
    # node registers afresh (the follower holds the robot stopped meanwhile: no frames).
    masterwatch.supervise(
        rospy.get_name(),
        before_restart=source.stop,
        log=lambda text: rospy.logwarn("camera: %s", text),
    )
    t0 = time.monotonic()
    while not rospy.is_shutdown():
        rospy.sleep(1.0)
    elapsed_s = max(time.monotonic() - t0, 1e-6)
    rospy.loginfo(
        "camera: stopped (%d frames, %.0f bytes/s)", source.frames, out.bytes_sent / elapsed_s
    )
    return 0

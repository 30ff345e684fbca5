"""The camera node under a real roscore: a video file as the camera, a missing device,
a bad parameter."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rospy
from conftest import wait_for
from person_following.io.frames import decode_compressed
from person_following.io.source import write_video
from rostools import Recorder
from sensor_msgs.msg import CompressedImage

pytestmark = pytest.mark.ros
TOPIC = "/camera/image_raw/compressed"


def test_video_file_is_published_as_stamped_jpeg_at_rate_and_loops(ros, tmp_path):
    grey = (np.full((240, 320, 3), 20 * i, np.uint8) for i in range(10))
    video = write_video(grey, tmp_path / "v.avi", 30.0)
    images = Recorder(TOPIC, CompressedImage)
    try:
        proc = ros.rosrun(
            "camera",
            "person_following",
            "camera",
            f"_device:={video}",
            "_rate_hz:=20",
            "_width_px:=160",
            "_height_px:=120",
            "_jpeg_quality:=50",
        )
        wait_for(lambda: images.msgs, 30)
        t0 = time.monotonic()
        time.sleep(2.0)
        got = images.since(t0)
        assert 25 <= len(got) <= 45, len(got)  # 20 Hz for 2 s, with room for load
        msg = got[-1]
        assert msg.format == "jpeg" and msg.header.frame_id == "camera_optical_frame"
        assert abs((rospy.Time.now() - msg.header.stamp).to_sec()) < 1.0  # this host's clock
        frame = decode_compressed(bytes(msg.data))
        assert frame.shape == (120, 160, 3)
        stamps = [m.header.stamp.to_sec() for m in got]
        assert all(np.diff(stamps) > 0)
        assert proc.poll() is None
        log = ros.log("camera")
        assert "end of video, playing it again" in log and "Traceback" not in log
    finally:
        images.close()


def test_missing_device_is_logged_once_and_retried(ros):
    proc = ros.rosrun("camera", "person_following", "camera", "_device:=/dev/video99")
    wait_for(lambda: "not available; retrying" in ros.log("camera"), 30)
    time.sleep(2.5)  # two more retries: still one line, still running
    log = ros.log("camera")
    assert log.count("not available") == 1 and "Traceback" not in log
    assert proc.poll() is None


@pytest.mark.parametrize(
    ("arg", "name"),
    [("_jpeg_quality:=0", "~jpeg_quality"), ("_rate_hz:=-5", "~rate_hz"), ("_devic:=0", "~devic")],
)
def test_bad_parameter_stops_the_node_naming_it(ros, arg, name):
    proc = ros.rosrun("camera_bad", "person_following", "camera", arg)
    assert proc.wait(30) != 0
    log = ros.log("camera_bad")
    assert name in log and "Traceback" not in log

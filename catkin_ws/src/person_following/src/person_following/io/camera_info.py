"""The camera's intrinsics from the camera_info YAML that ``cameracalibrator.py`` writes.

Read by camera_calibration_parsers (the parser ROS camera drivers use), checked here so that
a missing, unreadable or degenerate file gives one error naming it. No rospy.
"""

from __future__ import annotations

import math
from pathlib import Path

import camera_calibration_parsers
from sensor_msgs.msg import CameraInfo

FILE_SCHEME = "file://"
CAMERA_INFO = "camera_info"


class CameraInfoError(ValueError):
    """The camera_info file is unusable; the message names the parameter and the file."""


def url_path(url: str) -> Path:
    """The file of a ``~camera_info_url``: ``file:///path`` or a plain path."""
    return Path(url[len(FILE_SCHEME) :] if url.startswith(FILE_SCHEME) else url)


def load(url: str, param: str = "camera_info_url") -> CameraInfo:
    """The CameraInfo of ``url``; CameraInfoError (naming ``~param`` and the file) if the
    file is missing or unreadable, is not a camera_info YAML, or has no focal length."""
    path = url_path(url)
    where = f"parameter ~{param}: {path}"
    try:
        path.read_bytes()
    except OSError as exc:
        raise CameraInfoError(f"{where}: cannot read it ({exc.strerror or exc})") from None
    parsed = camera_calibration_parsers.readCalibration(str(path))
    if parsed is None:
        raise CameraInfoError(
            f"{where}: not a camera_info YAML (as cameracalibrator.py writes; "
            "camera_calibration_parsers cannot parse it)"
        )
    info = parsed[1]
    fx, fy = info.K[0], info.K[4]
    if not all(math.isfinite(v) and v > 0 for v in (fx, fy)):
        raise CameraInfoError(f"{where}: camera_matrix has no focal length (fx={fx}, fy={fy})")
    if info.width <= 0 or info.height <= 0:
        raise CameraInfoError(f"{where}: image_width/image_height must be > 0")
    return info


def focal_length_px(info: CameraInfo) -> float:
    """The horizontal focal length (px) that Eq. 5 divides box widths by: K's fx."""
    return float(info.K[0])


def topic_beside(image_topic: str) -> str:
    """Where an image topic's CameraInfo goes (image_transport's rule):
    /camera/image_raw/compressed -> /camera/camera_info."""
    base = image_topic.rstrip("/")
    if base.endswith("/compressed"):
        base = base[: -len("/compressed")]
    parent = base.rsplit("/", 1)[0] if "/" in base else ""
    return f"{parent}/{CAMERA_INFO}"

"""The shared frame source and the camera node's ROS-free parts: parameters, JPEG, lateness."""

from __future__ import annotations

import itertools
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from person_following.io.frames import decode_compressed, encode_jpeg
from person_following.io.source import (
    CameraSource,
    SourceError,
    camera_config,
    camera_defaults,
    fit,
    write_video,
)
from person_following.io.staleness import FrameDelay


def video(path: Path, frames: int, size: tuple[int, int] = (64, 48)) -> Path:
    """A test video whose frame i is uniformly grey i*10 (so a replay is recognisable)."""
    grey = (np.full((size[1], size[0], 3), i * 10 % 250, np.uint8) for i in range(frames))
    return write_video(grey, path, 30.0)


def test_defaults_are_valid_and_documented(tmp_path):
    cfg = camera_config({"device": str(video(tmp_path / "v.avi", 3))})
    assert (cfg.width_px, cfg.height_px, cfg.rate_hz) == (640, 480, 15.0)
    assert cfg.jpeg_quality == camera_defaults()["jpeg_quality"]
    assert cfg.topic == "/camera/image_raw/compressed"


@pytest.mark.parametrize(
    ("given", "name"),
    [
        ({"device": "/no/such/file.avi"}, "~device"),
        ({"device": ""}, "~device"),
        ({"device": "0", "rate_hz": 0}, "~rate_hz"),
        ({"device": "0", "rate_hz": "fast"}, "~rate_hz"),
        ({"device": "0", "rate_hz": float("nan")}, "~rate_hz"),
        ({"device": "0", "jpeg_quality": 101}, "~jpeg_quality"),
        ({"device": "0", "jpeg_quality": 80.5}, "~jpeg_quality"),
        ({"device": "0", "width_px": 8}, "~width_px"),
        ({"device": "0", "height_px": True}, "~height_px"),
        ({"device": "0", "topic": "/camera/image_raw"}, "~topic"),
        ({"device": "0", "frame_id": ""}, "~frame_id"),
        ({"device": "0", "qualty": 80}, "~qualty"),
    ],
)
def test_bad_parameter_is_named(given, name):
    with pytest.raises(SourceError, match=name.replace("~", "~")):
        camera_config(given)


def test_jpeg_round_trip_and_fit():
    frame = np.zeros((480, 640, 3), np.uint8)
    cv2.rectangle(frame, (100, 100), (300, 400), (0, 0, 255), -1)
    small = encode_jpeg(frame, 20)
    big = encode_jpeg(frame, 95)
    assert len(small) < len(big)
    back = decode_compressed(big)
    assert back.shape == frame.shape and abs(int(back[200, 200, 2]) - 255) < 8
    assert fit(frame, 320, 240).shape == (240, 320, 3)
    assert fit(frame, 640, 480) is frame


class Collect:
    def __init__(self) -> None:
        self.frames: list[tuple[float, np.ndarray]] = []
        self.logs: list[str] = []
        self.lock = threading.Lock()

    def frame(self, f: np.ndarray) -> None:
        with self.lock:
            self.frames.append((time.monotonic(), f))

    def log(self, text: str) -> None:
        self.logs.append(text)


def test_video_file_plays_at_rate_hz_and_again_when_it_ends(tmp_path):
    path = video(tmp_path / "v.avi", 5)
    got = Collect()
    src = CameraSource(str(path), 64, 48, got.frame, got.log, rate_hz=20.0, repeat_file=True)
    src.start()
    try:
        time.sleep(1.0)
    finally:
        src.stop()
    times = [t for t, _ in got.frames]
    assert 14 <= len(times) <= 24  # 20 Hz for 1 s, with room for a loaded machine
    assert min(b - a for a, b in itertools.pairwise(times)) > 0.02  # paced, not a burst
    values = [int(f[0, 0, 0]) for _, f in got.frames[:7]]
    assert values[5] == values[0]  # the sixth frame is the first one again
    assert sum("end of video, playing it again" in line for line in got.logs) >= 2
    assert sum("opened" in line for line in got.logs) == 1


def test_video_file_without_repeat_stops_at_its_end(tmp_path):
    path = video(tmp_path / "v.avi", 3)
    got = Collect()
    src = CameraSource(str(path), 64, 48, got.frame, got.log, rate_hz=100.0)
    src.start()
    src._thread.join(3.0)
    assert not src._thread.is_alive() and len(got.frames) == 3
    assert got.logs[-1].endswith("end of video")


def test_missing_device_is_reported_once_and_retried(monkeypatch):
    import person_following.io.source as source

    monkeypatch.setattr(source, "RETRY_PERIOD_S", 0.05)
    opened = []
    real_open = CameraSource._open

    def counting_open(self):  # noqa: ANN001, ANN202
        opened.append(time.monotonic())
        return real_open(self)

    monkeypatch.setattr(CameraSource, "_open", counting_open)
    got = Collect()
    src = CameraSource("/dev/video99", 64, 48, got.frame, got.log)
    src.start()
    time.sleep(0.5)
    src.stop()
    assert len(opened) >= 3  # retried
    assert len(got.logs) == 1 and "not available; retrying" in got.logs[0]
    assert not got.frames


def test_frame_delay_ignores_clock_offset_and_catches_a_burst():
    delay = FrameDelay(window=64)
    offset_s = -37.5  # the station's clock 37.5 s behind the robot's
    period_s = 1 / 15
    t = 1000.0
    for i in range(30):  # steady stream: 20-30 ms transit
        stamp = t + i * period_s
        excess = delay.excess_s(stamp, stamp + offset_s + 0.02 + 0.01 * (i % 2))
        assert excess is not None and excess <= 0.011
    # A 3 s outage: frames held in TCP buffers arrive together just after it.
    last = t + 29 * period_s
    arrival = last + 3.0 + offset_s
    burst = [delay.excess_s(last + k * period_s, arrival + 0.001 * k) for k in range(1, 6)]
    assert all(e is not None and e > 2.5 for e in burst)
    fresh = last + 3.0 + 0.1
    assert delay.excess_s(fresh, fresh + offset_s + 0.02) <= 0.011
    assert delay.excess_s(0.0, 5.0) is None  # unstamped: cannot be judged


def test_frame_delay_forgets_a_stepped_clock_after_its_window():
    delay = FrameDelay(window=8)
    for i in range(8):
        delay.excess_s(100.0 + i, 100.02 + i)
    # The robot's clock is stepped back 5 s: every frame looks 5 s late ...
    late = [delay.excess_s(100.0 + i - 5.0, 100.02 + i) for i in range(8, 15)]
    assert all(e > 4.9 for e in late)
    # ... until the window holds only frames stamped by the new clock.
    assert delay.excess_s(100.0 + 16 - 5.0, 100.02 + 16) < 0.01
    with pytest.raises(ValueError):
        FrameDelay(window=0)


def test_write_video_needs_frames(tmp_path):
    with pytest.raises(SourceError, match="no frames"):
        write_video([], tmp_path / "empty.avi")


class FlakyCamera:
    """Stands in for /dev/video0 (no V4L device here): 3 frames, then unplugged for two
    opens, then back."""

    opens = 0

    def __init__(self, _source: object) -> None:
        FlakyCamera.opens += 1
        self.n = 0
        self.present = FlakyCamera.opens not in (2, 3)

    def isOpened(self) -> bool:  # noqa: N802 - cv2's name
        return self.present

    def set(self, *_: object) -> bool:
        return True

    def read(self) -> tuple[bool, np.ndarray | None]:
        self.n += 1
        if FlakyCamera.opens == 1 and self.n > 3:
            return False, None  # pulled out while streaming
        time.sleep(0.005)
        return True, np.zeros((48, 64, 3), np.uint8)

    def release(self) -> None:
        pass


def test_a_camera_that_vanishes_is_reported_once_and_comes_back(monkeypatch):
    import person_following.io.source as source

    monkeypatch.setattr(source, "RETRY_PERIOD_S", 0.05)
    monkeypatch.setattr(source.cv2, "VideoCapture", FlakyCamera)
    FlakyCamera.opens = 0
    got = Collect()
    src = CameraSource("/dev/video0", 64, 48, got.frame, got.log)
    src.start()
    wait_until = time.monotonic() + 3.0
    while len(got.frames) < 10 and time.monotonic() < wait_until:
        time.sleep(0.02)
    src.stop()
    assert len(got.frames) >= 10  # 3 before, the rest after it came back
    outage = [line for line in got.logs if "retrying" in line]
    assert len(outage) == 1 and "read failed (unplugged?)" in outage[0]
    assert [line for line in got.logs if line.endswith("opened")] == [
        "camera '/dev/video0' opened"
    ] * 2

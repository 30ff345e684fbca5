"""Decoding of sensor_msgs/Image and CompressedImage payloads, and their failures."""

import cv2
import numpy as np
import pytest
from person_following.io.frames import FrameError, decode_compressed, decode_raw

RNG = np.random.default_rng(0)
BGR = RNG.integers(0, 255, (4, 5, 3), dtype=np.uint8)


def test_bgr8_with_row_padding():
    padded = np.zeros((4, 5 * 3 + 3), np.uint8)
    padded[:, :15] = BGR.reshape(4, 15)
    assert np.array_equal(decode_raw("bgr8", 5, 4, 18, padded.tobytes()), BGR)


def test_rgb8_and_mono8():
    rgb = BGR[:, :, ::-1].copy()
    assert np.array_equal(decode_raw("rgb8", 5, 4, 15, rgb.tobytes()), BGR)
    mono = BGR[:, :, 0].copy()
    out = decode_raw("mono8", 5, 4, 5, mono.tobytes())
    assert out.shape == (4, 5, 3) and np.array_equal(out[:, :, 2], mono)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("yuv422", 5, 4, 10, b"\0" * 40), "unsupported image encoding"),
        (("bgr8", 5, 4, 15, b"\0" * 59), "truncated"),
        (("bgr8", 0, 0, 0, b""), "empty"),
        (("bgr8", 5, 4, 10, b"\0" * 60), "step"),
    ],
)
def test_bad_raw_frames(args, match):
    with pytest.raises(FrameError, match=match):
        decode_raw(*args)


def test_compressed_round_trip_and_garbage():
    ok, jpeg = cv2.imencode(".png", BGR)
    assert ok and np.array_equal(decode_compressed(jpeg.tobytes()), BGR)
    with pytest.raises(FrameError, match="could not be decoded"):
        decode_compressed(jpeg.tobytes()[:20])
    with pytest.raises(FrameError, match="empty"):
        decode_compressed(b"")

"""bench runs the node's per-frame work and ends with well-formed JSON (timing is not tested)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from person_following.io import bagio
from person_following.tools import bench, framesets

PHOTO = Path("/usr/share/darknet/data/person.jpg")
KEYS = {"fps", "p50_ms", "p95_ms", "rss_mb", "frames", "backend", "input"}


def _last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


def write_bag(path: Path, frames: list[np.ndarray]) -> None:
    """A ROS1 bag with the frames as CompressedImage and as raw Image (rosbags, no ROS)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    compressed = store.types["sensor_msgs/msg/CompressedImage"]
    image = store.types["sensor_msgs/msg/Image"]
    header = store.types["std_msgs/msg/Header"]
    stamp = store.types["builtin_interfaces/msg/Time"]
    with Writer(path) as writer:
        c1 = writer.add_connection(
            "/camera/image_raw/compressed", compressed.__msgtype__, typestore=store
        )
        c2 = writer.add_connection("/camera/image_raw", image.__msgtype__, typestore=store)
        for i, frame in enumerate(frames):
            hdr = header(seq=i, stamp=stamp(sec=100 + i, nanosec=0), frame_id="camera")
            jpeg = cv2.imencode(".jpg", frame)[1].reshape(-1)
            msg = compressed(header=hdr, format="jpeg", data=jpeg)
            writer.write(c1, (100 + i) * 10**9, store.serialize_ros1(msg, compressed.__msgtype__))
            h, w = frame.shape[:2]
            raw = image(hdr, h, w, "bgr8", 0, w * 3, frame.reshape(-1))
            writer.write(c2, (100 + i) * 10**9 + 1, store.serialize_ros1(raw, image.__msgtype__))


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    out = np.zeros((480, 640, 3), np.uint8)
    out[28:452] = cv2.imread(str(PHOTO))
    return out


def test_project_run_prints_stages_and_json(capsys):
    assert bench.main([str(PHOTO), "--warmup", "1", "--min-frames", "3"]) == 0
    out = capsys.readouterr().out
    result = _last_json(out)
    assert KEYS <= result.keys() and result["frames"] == 3 and result["input"] == "640x424"
    assert result["fps"] > 0 and result["p95_ms"] >= result["p50_ms"] > 0 and result["rss_mb"] > 0
    for stage in ("decode", "detect", "annotate", "total"):
        assert f"  {stage} " in out


def test_paper_run_and_parameters(capsys):
    assert bench.main([str(PHOTO), "--paper", "--warmup", "0", "--min-frames", "2"]) == 0
    assert _last_json(capsys.readouterr().out)["backend"].startswith("paper:")
    argv = [str(PHOTO), "_detector:=yolo", "_backend:=opencv", "--no-annotate"]
    argv += ["--warmup", "0", "--min-frames", "2"]
    assert bench.main(argv) == 0
    out = capsys.readouterr().out
    assert _last_json(out)["backend"].startswith("opencv-dnn") and "annotate" not in out


def test_bag_with_compressed_and_raw_frames(tmp_path, frame, capsys):
    write_bag(tmp_path / "t.bag", [frame, np.roll(frame, 100, axis=1)])
    frames = framesets.load_frames([str(tmp_path / "t.bag")])
    assert len(frames) == 4 and {bool(f.encoding) for f in frames} == {True, False}
    assert all(f.decode().shape == (480, 640, 3) for f in frames)
    assert len(framesets.load_frames([str(tmp_path / "t.bag")], "/camera/image_raw")) == 2
    # No /ground_truth in a robot's own recording: frames come without truth.
    camera = list(bagio.read_frames(tmp_path / "t.bag"))
    assert len(camera) == 2 and all(f.truth is None for f in camera)
    assert bench.main([str(tmp_path / "t.bag"), "--warmup", "0", "--min-frames", "1"]) == 0
    result = _last_json(capsys.readouterr().out)
    assert result["frames"] == 4 and result["input"] == "640x480"


def test_compare_reports_both_and_the_ratio(tmp_path, frame, capsys):
    cv2.imwrite(str(tmp_path / "a.png"), frame)  # a directory of frames, PNG re-encoded as JPEG
    assert bench.main([str(tmp_path), "--compare", "--warmup", "0", "--min-frames", "2"]) == 0
    out = capsys.readouterr().out
    result = _last_json(out)
    assert KEYS <= result.keys() and {"paper_fps", "paper_p95_ms", "speedup"} <= result.keys()
    assert "== paper" in out and "== project" in out and "x\n" in out


def test_quality_json(tmp_path, frame, capsys):
    write_bag(tmp_path / "t.bag", [frame])
    assert bench.main([str(tmp_path / "t.bag"), "--quality"]) == 0
    rows = _last_json(capsys.readouterr().out)["quality"]
    assert len(rows) == 4 and all(r["frames"] == 2 for r in rows)
    stretch = rows[0]
    assert stretch["missed"] == stretch["extra"] == 0 and stretch["no_worse"]


@pytest.mark.parametrize("argv", [["/nonexistent.jpg"], [str(PHOTO), "_bakend:=x"]])
def test_bad_input_is_one_line_and_exit_2(argv, capsys):
    assert bench.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("bench: ") and "Traceback" not in err


def test_rosrun_bench_executable():
    proc = subprocess.run(
        ["rosrun", "person_following", "bench", str(PHOTO), "--warmup", "0", "--min-frames", "1"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert KEYS <= _last_json(proc.stdout).keys()

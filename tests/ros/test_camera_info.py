"""camera_info: Debian's checkerboard calibrator, the camera node's CameraInfo, and the
follower ranging with the focal length the calibrator wrote.

The checkerboard photos are rendered with OpenCV through a known pinhole camera (a board
of 8x6 inner corners seen from several poses), packed as the tarball cameracalibrator.py
saves, and calibrated by the camera_calibration library itself (ros-camera-calibration's
MonoCalibrator.do_tarfile_calibration, as tarfile_calibration.py runs it). It runs under
Debian's /usr/bin/python3: its cv_bridge is built against Debian's numpy 1.x, not the venv's.
"""

from __future__ import annotations

import io
import subprocess
import tarfile
from pathlib import Path

import cv2
import numpy as np
import pytest
import rospy
import yaml
from conftest import wait_for
from geometry_msgs.msg import Twist
from person_following.msg import People
from rostools import Recorder
from sensor_msgs.msg import CameraInfo, CompressedImage
from test_people_and_distance import frame_with_person_at, image_msg
from test_ros_interfaces import start_follower

pytestmark = pytest.mark.ros

TRUE_F_PX = 520.0
SIZE = (640, 480)
COLS, ROWS, SQUARE_M = 8, 6, 0.04  # inner corners, and the square's side
SSDLITE_CALIBRATION = (
    Path(__file__).resolve().parents[2]
    / "catkin_ws/src/person_following/config/calibration_ssdlite.yaml"
)
CALIBRATE = """
import sys
from camera_calibration.calibrator import ChessboardInfo, MonoCalibrator
board = ChessboardInfo(n_cols={cols}, n_rows={rows}, dim={dim})
cal = MonoCalibrator([board], name="test_camera")
cal.do_tarfile_calibration(sys.argv[1])
open(sys.argv[2], "w").write(cal.yaml())
"""


def board_image(px_per_square: int = 60) -> np.ndarray:
    """A white-bordered checkerboard with COLS x ROWS inner corners."""
    squares = np.indices((ROWS + 1, COLS + 1)).sum(axis=0) % 2
    board = np.kron(squares, np.ones((px_per_square, px_per_square))).astype(np.uint8) * 255
    return cv2.copyMakeBorder(board, *(px_per_square,) * 4, cv2.BORDER_CONSTANT, value=255)


def render(board: np.ndarray, rvec: tuple, distance_m: float, shift_m: tuple) -> np.ndarray:
    """The board seen by the TRUE_F_PX pinhole camera, its centre at ``distance_m``."""
    k = np.array([[TRUE_F_PX, 0, SIZE[0] / 2], [0, TRUE_F_PX, SIZE[1] / 2], [0, 0, 1]])
    px_per_m = (board.shape[1] - 2 * 60) / ((COLS + 1) * SQUARE_M)
    h, w = board.shape
    # Board pixels -> metres on the board plane, centred.
    to_m = np.array([[1 / px_per_m, 0, -w / 2 / px_per_m], [0, 1 / px_per_m, -h / 2 / px_per_m]])
    to_m = np.vstack([to_m, [0, 0, 1]])
    r, _ = cv2.Rodrigues(np.array(rvec, float))
    t = np.array([shift_m[0], shift_m[1], distance_m])
    homography = k @ np.column_stack([r[:, 0], r[:, 1], t]) @ to_m
    gray = cv2.warpPerspective(board, homography, SIZE, borderValue=140)
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)


def checkerboard_tar(path: Path) -> int:
    board = board_image()
    poses = [
        ((a, b, c), d, (x, y))
        for a, b, c, d, x, y in [
            (0.0, 0.0, 0.0, 0.55, 0.0, 0.0),
            (0.35, 0.0, 0.0, 0.6, 0.05, 0.0),
            (-0.35, 0.1, 0.0, 0.6, -0.05, 0.02),
            (0.0, 0.4, 0.1, 0.55, 0.0, -0.03),
            (0.1, -0.4, -0.1, 0.65, 0.04, 0.03),
            (0.25, 0.25, 0.2, 0.7, -0.08, -0.05),
            (-0.25, -0.3, 0.0, 0.5, 0.06, 0.04),
            (0.2, -0.2, 0.3, 0.8, 0.1, 0.06),
            (-0.2, 0.3, -0.25, 0.75, -0.1, -0.06),
            (0.0, 0.0, 0.5, 0.45, 0.0, 0.0),
        ]
    ]
    with tarfile.open(path, "w:gz") as tar:
        for i, (rvec, d, shift) in enumerate(poses):
            ok, png = cv2.imencode(".png", render(board, rvec, d, shift))
            assert ok
            info = tarfile.TarInfo(f"left-{i:04d}.png")
            info.size = len(png)
            tar.addfile(info, io.BytesIO(png.tobytes()))
    return len(poses)


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory) -> Path:
    """The camera_info YAML that Debian's calibrator wrote for the rendered board photos."""
    folder = tmp_path_factory.mktemp("calibration")
    tar = folder / "calibrationdata.tar.gz"
    checkerboard_tar(tar)
    out = folder / "ost.yaml"
    script = CALIBRATE.format(cols=COLS, rows=ROWS, dim=SQUARE_M)
    run = subprocess.run(
        ["/usr/bin/python3", "-c", script, str(tar), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return out


def test_the_checkerboard_calibrator_finds_the_rendered_focal_length(calibrated):
    info = yaml.safe_load(calibrated.read_text())
    fx = info["camera_matrix"]["data"][0]
    print(f"calibrated fx {fx:.1f} px (rendered with {TRUE_F_PX:.0f})")
    assert (info["image_width"], info["image_height"]) == SIZE
    assert fx == pytest.approx(TRUE_F_PX, rel=0.02)


def test_the_camera_node_publishes_camera_info_beside_its_frames(ros, calibrated, tmp_path):
    video = tmp_path / "cam.avi"
    from person_following.io.source import write_video

    write_video([frame_with_person_at(320)] * 10, video)
    info = Recorder("/camera/camera_info", CameraInfo)
    images = Recorder("/camera/image_raw/compressed", CompressedImage)
    try:
        ros.rosrun(
            "camera",
            "person_following",
            "camera",
            f"_device:={video}",
            f"_camera_info_url:=file://{calibrated}",
        )
        wait_for(lambda: len(info.since(0)) > 3 and len(images.since(0)) > 3, 30)
        stamps = {m.header.stamp for m in images.since(0)}
        got = info.since(0)[-2]
        assert got.header.stamp in stamps and got.header.frame_id == "camera_optical_frame"
        assert got.K[0] == pytest.approx(
            yaml.safe_load(calibrated.read_text())["camera_matrix"]["data"][0]
        )
    finally:
        info.close()
        images.close()


def test_the_follower_ranges_her_feet_row_with_the_calibrated_lens(ros, calibrated):
    k = yaml.safe_load(calibrated.read_text())["camera_matrix"]["data"]
    fx, fy, cy = k[0], k[4], k[5]
    width_m = yaml.safe_load(SSDLITE_CALIBRATION.read_text())["person_width_m"]
    raw = start_follower(ros, f"_camera_info_url:={calibrated}", "_silhouette_width:=false")
    people = Recorder("/people_and_distance/people", People)
    try:
        wait_for(lambda: people.sub.get_num_connections() > 0, 20)
        for _ in range(8):
            raw.publish(image_msg(frame_with_person_at(320), rospy.Time.now()))
            rospy.sleep(0.3)
        msg = wait_for(lambda: [m for m in people.since(0) if m.people], 20)[-1]
        person = msg.people[0]
        eq5_m = width_m * fx / person.box_tlwh[2]
        # Her feet are in view: the lens's fy and cy and the default mount (1.4 m, level)
        # range her feet row (within a box's bottom's few px of the mask's).
        feet_row = person.box_tlwh[1] + person.box_tlwh[3]
        ground_m = 1.4 * fy / (feet_row - cy)
        print(
            f"f {fx:.1f} px: Eq. 5 {eq5_m:.3f} m, ground {ground_m:.3f} m, "
            f"the node {person.distance_m:.3f} m by {person.range_cue}"
        )
        assert person.range_cue in ("ground", "learned_width")
        assert person.distance_m == pytest.approx(ground_m, rel=0.05)
        assert f"f={fx:.1f} px (camera_info {calibrated})" in ros.log("people_and_distance")
    finally:
        people.close()
        raw.unregister()


@pytest.mark.parametrize("kind", ["missing", "unreadable", "not_yaml", "zero_focal"])
def test_a_bad_camera_info_stops_the_node_naming_the_file(ros, calibrated, tmp_path, kind):
    path = tmp_path / f"{kind}.yaml"
    if kind == "unreadable":
        path.mkdir()  # reading a directory fails, also for root
    elif kind == "not_yaml":
        path.write_text("image_width: [640\n")
    elif kind == "zero_focal":
        info = yaml.safe_load(calibrated.read_text())
        info["camera_matrix"]["data"][0] = 0.0
        path.write_text(yaml.safe_dump(info))
    cmd = Recorder("/cmd_vel", Twist)
    try:
        for name, pkg_node in (("follower_bad", "people_and_distance"), ("camera_bad", "camera")):
            proc = ros.rosrun(name, "person_following", pkg_node, f"_camera_info_url:={path}")
            assert proc.wait(60) == 2, ros.log(name)[-2000:]
            log = ros.log(name)
            fatal = [line for line in log.splitlines() if "FATAL" in line]
            assert len(fatal) == 1 and str(path) in fatal[0], log[-2000:]
            assert "Traceback" not in log
        stops = cmd.since(0)
        assert stops and all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in stops)
    finally:
        cmd.close()


def test_frames_of_another_size_than_the_camera_info_stop_the_robot_naming_it(ros, calibrated):
    """A camera streaming 1280x720 where camera_info was calibrated at 640x480: its focal
    length and principal row are in the wrong pixels, so nothing is ranged by them."""
    raw = start_follower(ros, f"_camera_info_url:={calibrated}")
    cmd = Recorder("/cmd_vel", Twist)
    people = Recorder("/people_and_distance/people", People)
    try:
        wait_for(lambda: cmd.sub.get_num_connections() > 0, 20)
        big = cv2.resize(frame_with_person_at(320), (1280, 720))
        for _ in range(5):
            raw.publish(image_msg(big, rospy.Time.now()))
            rospy.sleep(0.3)
        log = wait_for(
            lambda: "1280x720" in ros.log("people_and_distance") and ros.log("people_and_distance"),
            20,
        )
        assert "~camera_info_url" in log and "640x480" in log and "Traceback" not in log
        stops = cmd.since(0)
        assert stops and all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in stops)
        assert not [m for m in people.since(0) if m.people]  # nobody ranged by it
    finally:
        cmd.close()
        people.close()
        raw.unregister()

"""The simulator's background: a wall panorama seen from the robot's pose (sim/backdrop.py)."""

import math

import cv2
import numpy as np
import pytest
from navbot.odometry import Pose2D
from person_following.sim.backdrop import Panorama
from person_following.sim.config import DEFAULT_BACKGROUND
from person_following.sim.scene import Camera, SceneError

CAMERA = Camera(focal_length_px=450.0, width_px=640, height_px=480, height_m=1.4)


@pytest.fixture(scope="module")
def panorama() -> Panorama:
    return Panorama(cv2.imread(str(DEFAULT_BACKGROUND)), CAMERA)


def _shift_px(a: np.ndarray, b: np.ndarray) -> float:
    """Horizontal shift (px) that best maps a's middle rows onto b's."""
    ga = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY)[200:280].astype(np.float32)
    gb = cv2.cvtColor(b, cv2.COLOR_BGR2GRAY)[200:280].astype(np.float32)
    (dx, _), _ = cv2.phaseCorrelate(ga, gb)
    return dx


def test_turning_left_pans_the_background_right_by_f_times_the_angle(panorama):
    start = panorama.view(Pose2D(0.0, 0.0, 0.0))
    turned = panorama.view(Pose2D(0.0, 0.0, 0.1))
    assert _shift_px(start, turned) == pytest.approx(450.0 * 0.1, abs=6.0)
    # Turning does not change the scale (same place).
    assert start.shape == turned.shape == (480, 640, 3)


def test_driving_toward_the_wall_makes_it_grow(panorama):
    start = panorama.view(Pose2D(0.0, 0.0, 0.0))
    nearer = panorama.view(Pose2D(5.0, 0.0, 0.0))  # the wall is 10 m away, now 5 m
    # The middle column is the same point; the rows around the horizon spread out 2x.
    g0 = cv2.cvtColor(start, cv2.COLOR_BGR2GRAY).astype(np.float32)
    g1 = cv2.cvtColor(nearer, cv2.COLOR_BGR2GRAY).astype(np.float32)
    zoomed = cv2.resize(g0[120:360, 160:480], (640, 480))
    assert np.abs(zoomed - g1).mean() < np.abs(g0 - g1).mean()


def test_every_pose_gives_a_full_frame_and_equal_poses_equal_frames(panorama):
    for k in range(8):
        pose = Pose2D(3.0 * math.cos(k), 2.0 * math.sin(k), k * 0.9)
        image = panorama.view(pose)
        assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    assert np.array_equal(panorama.view(Pose2D(1, 2, 3)), panorama.view(Pose2D(1, 2, 3)))


def test_bad_panoramas_are_refused():
    photo = cv2.imread(str(DEFAULT_BACKGROUND))
    with pytest.raises(SceneError, match="even"):
        Panorama(photo, CAMERA, tiles=3)
    with pytest.raises(SceneError, match="radius_m"):
        Panorama(photo, CAMERA, radius_m=0.0)

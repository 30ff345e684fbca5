"""Debian's rviz with rviz/person_following.rviz, under Xvfb, on the running chain.

The chain is the robot's: the simulated Mega and navbot, the camera node playing the frames
of bags/demo.bag as a video (stamped now, as a live camera's, so that TF has them), and
people_and_distance. rviz must subscribe to every topic the config names, and
its window is saved as docs/rviz.png (software OpenGL; no window manager).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import numpy as np
import pytest
import rosgraph
from conftest import ROOT, wait_for
from person_following.io.bagio import read_frames
from person_following.io.source import write_video
from person_following.msg import People
from rostools import MegaSim, Recorder

pytestmark = pytest.mark.ros

CONFIG = ROOT / "catkin_ws/src/person_following/rviz/person_following.rviz"
SCREENSHOT = ROOT / "docs/rviz.png"
TOPICS = (
    "/tf",
    "/tf_static",
    "/odom",
    "/people_and_distance/markers",
    "/people_and_distance/target",
    "/people_and_distance/annotated",
)
SCREEN = "1280x720x24"


@pytest.fixture
def xvfb():
    if not shutil.which("Xvfb") or not shutil.which("rviz"):
        pytest.skip("Xvfb or rviz not installed (scripts/apt-packages.txt)")
    read, write = os.pipe()
    # -displayfd: Xvfb picks a free display and writes its number (other runs may hold :77).
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", SCREEN, "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as stream:
        display = ":" + stream.readline().strip()
    try:
        yield display
    finally:
        proc.terminate()
        proc.wait(10)


def rviz_subscriptions() -> set[str]:
    _, subs, _ = rosgraph.Master("/pytest").getSystemState()
    return {topic for topic, nodes in subs if any(n.startswith("/rviz") for n in nodes)}


def test_rviz_shows_the_chain(ros, xvfb):
    from PIL import ImageGrab

    link = ros.tmp / "ttyMEGA"
    MegaSim(ros, "mega_sim", link)
    ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    video = write_video(
        (f.frame_bgr for f in read_frames(ROOT / "bags/demo.bag")), ros.tmp / "demo.avi"
    )
    ros.rosrun("camera", "person_following", "camera", f"_device:={video}")
    ros.rosrun("people_and_distance", "person_following", "people_and_distance")
    people = Recorder("/people_and_distance/people", People)
    env = dict(ros.env, DISPLAY=xvfb, LIBGL_ALWAYS_SOFTWARE="1")
    rviz = subprocess.Popen(
        ["rviz", "-d", str(CONFIG)],
        env=env,
        stdout=open(ros.tmp / "rviz.log", "wb"),  # noqa: SIM115 - closed at exit
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    ros.procs.append(("rviz", rviz))
    got = wait_for(lambda: set(TOPICS) <= rviz_subscriptions() and rviz_subscriptions(), 90, 0.5)
    print("rviz subscribes:", sorted(got))
    # The follower is up (its model loads in seconds) and has locked on the target.
    wait_for(lambda: any(p.is_target for m in people.since(0) for p in m.people), 120, 0.5)
    time.sleep(6.0)  # the robot drives after her, the trail grows
    assert rviz.poll() is None, ros.log("rviz")[-3000:]
    shot = ImageGrab.grab(xdisplay=xvfb)
    SCREENSHOT.parent.mkdir(exist_ok=True)
    people.close()
    shot.save(SCREENSHOT)
    pixels = np.asarray(shot.convert("RGB"), dtype=np.float32)
    print(f"screenshot {shot.size}, pixel std {pixels.std():.1f}, saved {SCREENSHOT}")
    assert shot.size == (1280, 720)
    assert pixels.std() > 20, "the window looks blank"

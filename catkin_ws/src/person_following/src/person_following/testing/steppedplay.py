"""`rosbag play` stepped one message at a time, so that a replay answers every frame whatever
the machine's speed.

Playing a bag at a fixed rate asks the node to keep up, and a loaded (or CPU-throttled) CI
machine drops frames at any rate chosen in advance. Here the real `rosbag play --pause` runs with
a pty on its stdin and is sent its own step key ('s': one message) until each camera frame is
out; then it waits until the node under test has answered that frame (or a timeout: the node's
failure to answer, which the caller's own counts then show). The stamps and the
order of the messages are the bag's; only the wall-clock gaps between them change.
"""

from __future__ import annotations

import contextlib
import os
import pty
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

from rosbags.highlevel import AnyReader

from person_following.io.bagio import CAMERA_TOPIC, read_images
from person_following.testing.rosproc import wait_for

CONNECT_S = 2.0
"""After rosbag play advertised its topics: time for the subscriptions to connect."""
STEP_WAIT_S = 1.0
"""How long a step's message may take to arrive before the next step."""
PROMPT = b"to step"
"""rosbag play's "Hit space to toggle paused, or 's' to step." (once it reads its keys)."""


def frame_stamps(bag: Path, camera_topic: str = CAMERA_TOPIC) -> tuple[list[int], list[str]]:
    """The header stamps (ns) of ``bag``'s frames on ``camera_topic`` in play order, and the
    bag's other topics."""
    stamps = [image.stamp_ns for image in read_images(bag, camera_topic)]
    with AnyReader([Path(bag)]) as reader:
        others = sorted({c.topic for c in reader.connections} - {camera_topic})
    return stamps, others


def play_stepped(
    bag: Path,
    env: dict[str, str],
    answered: Callable[[int], bool],
    camera_topic: str = CAMERA_TOPIC,
    frame_timeout_s: float = 30.0,
    min_frame_period_s: float = 0.0,
) -> None:
    """Play ``bag`` through, stepping until each frame of ``camera_topic`` is out (as this
    process's own subscriber sees it), then waiting until ``answered(stamp_ns)`` or
    ``frame_timeout_s`` (an unanswered frame shows in the caller's own counts).
    ``min_frame_period_s``: the least wall time from one frame to the next (a fast node must
    not run the frames through faster than wheels can follow them). Needs rospy initialised
    in this process."""
    import rospy
    from sensor_msgs.msg import CompressedImage, Image

    stamps, others = frame_stamps(bag, camera_topic)
    out: set[int] = set()
    arrived = [0]  # messages of any of the bag's topics seen here

    def on_frame(msg) -> None:  # noqa: ANN001
        out.add(msg.header.stamp.to_nsec())
        arrived[0] += 1

    def on_other(_msg) -> None:  # noqa: ANN001
        arrived[0] += 1

    image_cls = CompressedImage if camera_topic.endswith("/compressed") else Image
    subs = [rospy.Subscriber(camera_topic, image_cls, on_frame, queue_size=50)]
    subs += [rospy.Subscriber(t, rospy.AnyMsg, on_other, queue_size=50) for t in others]
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        ["rosbag", "play", "--pause", str(bag)],
        env=env,
        stdin=slave,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    os.close(slave)
    prompted = threading.Event()
    tail = bytearray()

    def drain() -> None:  # its status line is rewritten all along: read it, keep the end
        assert proc.stdout is not None
        while chunk := proc.stdout.read1(4096):
            tail.extend(chunk)
            if PROMPT in tail:
                prompted.set()
            del tail[:-2000]

    def step_until(done: Callable[[], bool], timeout_s: float) -> bool:
        """A step at a time, each once the one before brought a message here (or after
        STEP_WAIT_S: a step can go unread, a message can come late), until ``done()`` or the
        player ends."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if proc.poll() is not None or time.monotonic() > deadline:
                return False
            before = arrived[0]
            os.write(master, b"s")
            settle = time.monotonic() + STEP_WAIT_S
            while arrived[0] == before and not done() and time.monotonic() < settle:
                time.sleep(0.002)
        return True

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        if not prompted.wait(60.0):
            raise AssertionError(f"rosbag play {bag} never got to its prompt: {bytes(tail)!r}")
        # The node's and this process's subscriptions connect to the player's topics.
        time.sleep(CONNECT_S)
        next_frame_s = 0.0
        for stamp in stamps:
            time.sleep(max(0.0, next_frame_s - time.monotonic()))
            next_frame_s = time.monotonic() + min_frame_period_s
            if not step_until(lambda s=stamp: s in out, 60.0):
                raise AssertionError(f"rosbag play {bag} never sent frame {stamp}: {bytes(tail)!r}")
            with contextlib.suppress(AssertionError):
                wait_for(lambda s=stamp: answered(s), frame_timeout_s, period_s=0.005)
        step_until(lambda: proc.poll() is not None, 60.0)  # the messages after the last frame
        if proc.poll() != 0:
            raise AssertionError(f"rosbag play {bag} exited {proc.poll()}: {bytes(tail)!r}")
    finally:
        for sub in subs:
            sub.unregister()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
        reader.join(timeout=5.0)

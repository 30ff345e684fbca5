#!/usr/bin/env python3
"""A camera whose frames carry their stamp, for measuring stamp -> display latency.

    source scripts/env.sh && python scripts/stamped_camera.py [--rate 15] [FRAMES...]

Publishes a bag's frames (bags/walk.bag by default; latency.load_jpegs) on
/camera/image_raw/compressed with header.stamp = now, as a camera driver does, each with its
stamp (ms mod 2**STAMP_BITS) drawn bottom left as white and black blocks, and below them its
complement. A page reads the code back at each video frame it presents (READ_CODE_JS, into
``window.bench.lat``, ms): the latency from the stamp to the display, where the page's and
the robot's clocks are one (one machine, or network namespaces of one). Used by
operator_bench.py, and run by itself on the robot's side of the remote call tests.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from latency import TOPIC, load_jpegs  # noqa: E402 - the frames latency.py publishes

# The stamp code in each camera frame, bottom left: STAMP_BITS blocks of CODE_PX, the stamp
# (ms mod 2**STAMP_BITS) in one row and its complement in the row below; a frame whose two
# rows disagree (the encoder blurred a block) is not counted.
STAMP_BITS = 24
CODE_PX = 24
CODE_X0_PX = 16
CODE_BOTTOM_PX = 2 * CODE_PX + 4  # the code's top row, from the frame's bottom


class Camera:
    """Publishes the frames with current stamps; counts the detector's answers."""

    def __init__(self, jpegs: list[bytes], rate_hz: float) -> None:
        import cv2
        import rospy
        from geometry_msgs.msg import TwistStamped
        from sensor_msgs.msg import CompressedImage

        self._msg_cls = CompressedImage
        self.frames = [cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_COLOR) for j in jpegs]
        self.period_s = 1.0 / rate_hz
        self.pub = rospy.Publisher(TOPIC, CompressedImage, queue_size=1, tcp_nodelay=True)
        self.answers: list[float] = []
        self._lock = threading.Lock()
        rospy.Subscriber(
            "/people_and_distance/cmd_stamped", TwistStamped, self._on_answer, queue_size=100
        )
        self._stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _on_answer(self, _msg: object) -> None:
        with self._lock:
            self.answers.append(time.monotonic())

    def _run(self) -> None:
        import cv2
        import rospy

        i = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            stamp = rospy.Time.now()
            stamp_ms = (stamp.to_nsec() // 1_000_000) % (1 << STAMP_BITS)
            frame = stamp_code(self.frames[i % len(self.frames)], stamp_ms)
            ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 90])
            msg = self._msg_cls(format="jpeg", data=jpeg.tobytes())
            msg.header.stamp = stamp
            self.pub.publish(msg)
            i += 1
            next_t += self.period_s
            time.sleep(max(0.0, next_t - time.monotonic()))

    def fps(self, t0: float, t1: float) -> float:
        with self._lock:
            n = sum(1 for t in self.answers if t0 <= t <= t1)
        return n / (t1 - t0)

    def stop(self) -> None:
        self._stop.set()


def stamp_code(bgr: np.ndarray, stamp_ms: int) -> np.ndarray:
    """A copy of ``bgr`` with ``stamp_ms`` as white (1) / black (0) blocks, and below them
    its complement."""
    out = bgr.copy()
    top = out.shape[0] - CODE_BOTTOM_PX
    for bit in range(STAMP_BITS):
        on = (stamp_ms >> (STAMP_BITS - 1 - bit)) & 1
        x = CODE_X0_PX + bit * CODE_PX
        out[top : top + CODE_PX, x : x + CODE_PX] = 255 if on else 0
        out[top + CODE_PX : top + 2 * CODE_PX, x : x + CODE_PX] = 0 if on else 255
    return out


# The page side of the stamp code: read at each presented video frame.
READ_CODE_JS = f"""
window.bench = {{ lat: [] }};
const v = document.getElementById("rtcvideo");
const c = document.createElement("canvas");
const g = c.getContext("2d", {{ willReadFrequently: true }});
function tick() {{
  const now = Date.now();
  if (v.videoWidth) {{
    c.width = v.videoWidth; c.height = v.videoHeight;
    g.drawImage(v, 0, 0);
    const y = v.videoHeight - {CODE_BOTTOM_PX} + {CODE_PX // 2};
    const row = g.getImageData(0, y, v.videoWidth, 1).data;
    const inv = g.getImageData(0, y + {CODE_PX}, v.videoWidth, 1).data;
    let code = 0, ok = true;
    for (let i = 0; i < {STAMP_BITS}; i++) {{
      const x = 4 * ({CODE_X0_PX} + i * {CODE_PX} + {CODE_PX // 2}) + 1;
      const bit = row[x] > 128;
      ok = ok && bit !== (inv[x] > 128);
      code = code * 2 + (bit ? 1 : 0);
    }}
    const wrap = 2 ** {STAMP_BITS};
    if (ok) window.bench.lat.push((now % wrap - code + wrap) % wrap);
  }}
  v.requestVideoFrameCallback(tick);
}}
v.requestVideoFrameCallback(tick);
"""


def main() -> int:
    import rospy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("frames", nargs="*", help="bags or images (default: bags/walk.bag)")
    parser.add_argument("--rate", type=float, default=15.0, help="frames per second")
    args = parser.parse_args(rospy.myargv()[1:])
    rospy.init_node("stamped_camera")
    camera = Camera(load_jpegs(args.frames), args.rate)
    print(f"PUBLISHING {TOPIC} at {args.rate:g} Hz", flush=True)
    rospy.spin()
    camera.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

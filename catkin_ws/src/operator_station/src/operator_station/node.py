"""The operator_station node: ROS wiring of the web page (the only rospy module here).

``rosrun operator_station operator_station [_host:=0.0.0.0] [_token:=...]``

Publishes ``/estop`` (std_msgs/Bool, latched), ``/operator/mode`` (std_msgs/String,
latched), ``/operator/cmd_vel`` (geometry_msgs/Twist, only while a key is held, then one
zero), and the follower's ``~select`` / ``~release``. It never publishes /cmd_vel: the
follower arbitrates these inputs (person_following/arbitration.py) and navbot honours
/estop as well. ``~annotated`` is subscribed only while a page shows the video, so the
detector draws nothing for nobody.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable
from pathlib import Path

import rospkg
import rospy
from geometry_msgs.msg import PointStamped, Twist, TwistStamped, Vector3Stamped
from person_following.control.arbitration import OPERATOR_CMD_TOPIC, OPERATOR_MODE_TOPIC
from person_following.io.frames import FrameError, decode_raw
from person_following.msg import People, TargetState
from robot_common import masterwatch
from robot_common.limits import ESTOP_TOPIC
from robot_common.ratelog import RateLimitedLog
from robot_common.rosparams import private_params
from sensor_msgs.msg import Image
from std_msgs.msg import Bool, Empty, Int32, String
from tornado.httpserver import HTTPServer
from tornado.ioloop import IOLoop, PeriodicCallback
from tornado.netutil import bind_sockets

from . import tls
from .call.media import LatestFrame
from .call.session import CallLoop, Calls
from .commands import Request
from .params import ConfigError, OperatorConfig, validate
from .station import Station, Telemetry
from .teleop import Teleop
from .video import LatestJpeg
from .web import Hub, make_app, start_state_push

NODE_NAME = "operator_station"
# Threads that encode the calls' frames (aiortc): two keep up with ~max_calls streams at
# the camera's rate and leave the detector its cores.
CALL_WORKERS = 2
# Repeated faults: one line per reason per 5 s, with a count of those held back.
FAULTS = RateLimitedLog(rospy.logwarn)


class RosOutputs:
    """The station's effects as ROS messages."""

    def __init__(self, follower: str) -> None:
        self._estop = rospy.Publisher(ESTOP_TOPIC, Bool, queue_size=1, latch=True)
        self._mode = rospy.Publisher(OPERATOR_MODE_TOPIC, String, queue_size=1, latch=True)
        self._manual = rospy.Publisher(OPERATOR_CMD_TOPIC, Twist, queue_size=1)
        self._select = rospy.Publisher(follower + "/select", Int32, queue_size=4)
        self._release = rospy.Publisher(follower + "/release", Empty, queue_size=4)

    def estop(self, engaged: bool) -> None:
        rospy.logwarn("operator_station: emergency stop %s", "ENGAGED" if engaged else "released")
        self._estop.publish(Bool(data=engaged))

    def mode(self, mode: str) -> None:
        rospy.loginfo("operator_station: mode %s", mode)
        self._mode.publish(String(data=mode))

    def select(self, track_id: int) -> None:
        rospy.loginfo("operator_station: follow track %d", track_id)
        self._select.publish(Int32(data=track_id))

    def release(self) -> None:
        rospy.loginfo("operator_station: target released")
        self._release.publish(Empty())

    def manual(self, linear_mps: float, angular_rps: float) -> None:
        msg = Twist()
        msg.linear.x = linear_mps
        msg.angular.z = angular_rps
        self._manual.publish(msg)


class VideoFeed:
    """Subscribes ~annotated while at least one page watches (by JPEG or in a call);
    encodes the newest frame as JPEG for the JPEG viewers, hands every frame to the calls."""

    def __init__(
        self,
        topic: str,
        video: LatestJpeg,
        loop: IOLoop,
        notify: Callable[[], None],
        frames: LatestFrame,
    ) -> None:
        self.topic = topic
        self.video = video
        self.loop = loop
        self.notify = notify  # runs on the IOLoop: a new JPEG is there
        self.frames = frames
        self._lock = threading.Lock()
        self._sub: rospy.Subscriber | None = None
        self._viewers = 0
        self._calls = 0
        self.bad_frames = 0

    def clients(self, count: int) -> None:
        """``count`` pages watch the JPEG stream."""
        self._viewers = count
        self._resubscribe()

    def calls(self, count: int) -> None:
        """``count`` calls send the video."""
        self._calls = count
        self._resubscribe()

    def _resubscribe(self) -> None:
        count = self._viewers + self._calls
        with self._lock:
            if count and self._sub is None:
                self._sub = rospy.Subscriber(
                    self.topic, Image, self._on_image, queue_size=1, buff_size=1 << 24
                )
            elif not count and self._sub is not None:
                self._sub.unregister()
                self._sub = None

    def _on_image(self, msg: Image) -> None:
        now_s = time.monotonic()
        jpeg = self._viewers > 0 and self.video.due(now_s)
        if not (jpeg or self._calls):
            return
        try:
            bgr = decode_raw(msg.encoding, msg.width, msg.height, msg.step, bytes(msg.data))
        except FrameError as exc:
            self.bad_frames += 1
            FAULTS("bad_frame", f"operator_station: bad frame on {self.topic}: {exc}")
            return
        if self._calls:
            self.frames.put(bgr)
        if jpeg and self.video.put(bgr, msg.header.stamp.to_nsec(), now_s) is not None:
            self.loop.add_callback(self.notify)


def read_config() -> OperatorConfig:
    """Private parameters over the config defaults, checked (ConfigError names a bad one)."""
    return validate(private_params())


def _subscribe_telemetry(cfg: OperatorConfig, tel: Telemetry) -> None:
    def on_state(msg: TargetState) -> None:
        tel.target_state({"id": msg.target_id, "state": msg.state})

    def on_people(msg: People) -> None:
        # The page's click-to-follow needs each track's box; the browser gets JSON.
        tel.set_people(
            [
                {"track_id": p.track_id, "box": [float(v) for v in p.box_tlwh]}
                for p in msg.people
                if p.track_id >= 0
            ]
        )

    def on_frame(msg: TwistStamped) -> None:
        tel.frame(time.monotonic(), (rospy.Time.now() - msg.header.stamp).to_sec())

    f = cfg.follower
    rospy.Subscriber(f + "/target_state", TargetState, on_state, queue_size=4)
    rospy.Subscriber(f + "/people", People, on_people, queue_size=1)
    rospy.Subscriber(f + "/cmd_stamped", TwistStamped, on_frame, queue_size=10)
    rospy.Subscriber(
        f + "/target",
        PointStamped,
        lambda m: tel.distance(m.point.x, time.monotonic()),
        queue_size=1,
    )
    # /cmd_vel is only listened to, to show what the wheels are told.
    rospy.Subscriber("/cmd_vel", Twist, lambda m: tel.command(m.linear.x, m.angular.z))
    rospy.Subscriber(
        "/speed",
        Vector3Stamped,
        lambda m: tel.speed(m.vector.x, m.vector.y, time.monotonic()),
        queue_size=1,
    )


def main() -> int:
    rospy.init_node(NODE_NAME)
    try:
        cfg = read_config()
    except ConfigError as exc:
        rospy.logfatal("operator_station: bad parameter: %s", exc)
        return 2
    served, ssl_ctx = None, None
    if cfg.https:
        try:
            if cfg.certfile:
                served = tls.user_certificate(cfg.certfile, cfg.keyfile)
            else:
                home = Path(rospkg.get_ros_home()) / "operator_station"
                served = tls.own_certificate(home, tls.served_addresses(cfg.host))
            ssl_ctx = tls.server_context(served)
        except tls.TlsError as exc:
            rospy.logfatal("operator_station: no https: %s", exc)
            return 2
    # A token generated before a master restart stays valid: the open pages keep working.
    token = cfg.token or masterwatch.carried("token") or secrets.token_urlsafe(24)
    loop = IOLoop.current()
    tel = Telemetry(cfg.link_timeout_s)
    teleop = Teleop(cfg.manual_max_linear_mps, cfg.manual_max_angular_rps, cfg.manual_timeout_s)
    station = Station(RosOutputs(cfg.follower), teleop, tel)
    if masterwatch.carried(masterwatch.ESTOP_CARRY):
        # Engaged before roscore restarted: latch it again on the new master.
        station.apply(Request("estop"), time.monotonic())
    video = LatestJpeg(cfg.jpeg_quality, cfg.max_fps)
    calls = CallLoop(
        lambda frames: Calls(cfg.call, frames, lambda n: feed.calls(n), rospy.logwarn),
        CALL_WORKERS,
    )
    feed = VideoFeed(
        cfg.follower + "/annotated", video, loop, lambda: hub.frame_ready(), calls.frames
    )
    hub = Hub(station, video, token, cfg.state_rate_hz, cfg.max_fps, feed.clients, calls)
    _subscribe_telemetry(cfg, tel)
    try:
        sockets = bind_sockets(cfg.port, address=cfg.host)
    except OSError as exc:
        rospy.logfatal("operator_station: cannot serve on %s:%d: %s", cfg.host, cfg.port, exc)
        return 2
    HTTPServer(make_app(hub), ssl_options=ssl_ctx).add_sockets(sockets)
    port = sockets[0].getsockname()[1]
    ticker = PeriodicCallback(lambda: station.tick(time.monotonic()), 1e3 / cfg.command_rate_hz)
    ticker.start()
    start_state_push(hub)
    shown = "127.0.0.1" if cfg.loopback else tls.served_addresses(cfg.host)[0]
    scheme = "https" if ssl_ctx is not None else "http"
    # Printed once, on stdout only (not in /rosout, which every node can read).
    url = f"{scheme}://{tls.url_host(shown)}:{port}/#token={token}"
    print(f"operator_station: open {url}", flush=True)
    if served is not None:
        print(
            f"operator_station: certificate SHA-256 {served.fingerprint}"
            f" ({'made now: ' if served.made else ''}{served.certfile});"
            " compare it with the browser's before accepting it",
            flush=True,
        )
    rospy.loginfo(
        "operator_station: serving on %s:%d over %s (%s), token %s",
        cfg.host,
        port,
        scheme,
        "this machine only" if cfg.loopback else "network, token required",
        "given" if cfg.token else "generated",
    )
    c = cfg.call
    rospy.loginfo(
        "operator_station: calls %s (ICE servers: %s), microphone %r, speaker %r, at most %d",
        "on (WebRTC)" if c.enabled else "off (JPEG only)",
        ", ".join(u for s in c.ice_servers for u in s["urls"]) or "none, host candidates only",
        c.audio_in,
        c.audio_out,
        c.max_calls,
    )

    async def hang_up_and_stop() -> None:
        await calls.close_all()
        calls.stop()
        loop.stop()

    def stop() -> None:
        station.page_left(time.monotonic())  # the zero that ends a manual motion
        loop.add_callback(hang_up_and_stop)

    def before_restart() -> None:
        # The new master knows none of our topics: re-executed, we register afresh, with
        # the same e-stop and token.
        masterwatch.carry(masterwatch.ESTOP_CARRY, "1" if station.estop else "")
        masterwatch.carry("token", "" if cfg.token else token)
        station.page_left(time.monotonic())

    rospy.on_shutdown(stop)
    # While the master is gone navbot and the follower hold the wheels: only the log here.
    masterwatch.supervise(
        rospy.get_name(),
        before_restart=before_restart,
        log=lambda text: rospy.logwarn("operator_station: %s", text),
    )
    loop.start()
    return 0

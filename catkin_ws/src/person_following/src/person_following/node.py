"""The people_and_distance node: its inputs, its loop and its state; what it publishes is
outputs_node.py's. With the simulator's and the camera's nodes, the only modules of this package
that import rospy.

Frames come from a camera/video (``_camera:=0``) or a topic; the callback or
capture thread keeps only the newest frame, and the main loop processes it,
so a slow frame never queues old ones behind it (the dropped ones are counted).
Every processed frame yields exactly one Twist on /cmd_vel; no frame within
``~stale_timeout_s`` yields a zero Twist, never a repeat of the last command.

The target: ``~select`` (std_msgs/Int32, a track id) and ``~release``
(std_msgs/Empty) are queued by their callbacks and applied by the main loop
before the next frame, so the pipeline is only ever touched by one thread.
``~robot_speed_topic`` (nav_msgs/Odometry, navbot's /odom) gives the robot's measured
forward speed; its mean between two frames' stamps lets the pipeline tell the target's
own speed from the robot's.
A speed on it that no wheel can reach (corruption) is dropped, as navbot drops it.
While the ROS master is gone every frame gets a zero Twist; a new master restarts the node
in place (robot_common.masterwatch). Repeated fault lines are rate-limited per reason.
The operator station's ``/estop`` (std_msgs/Bool lock), ``/operator/mode`` (String) and
``/operator/cmd_vel`` (Twist) are inputs of an arbiter (arbitration.py: e-stop > manual
> following) between the follower and /cmd_vel, so this node stays its only publisher.
``~target_state`` (person_following/TargetState) is published for every processed frame;
``~people`` (person_following/People) lists everyone in view with their track ids, for an
operator to pick one to ``~select``, and ``~markers`` (visualization_msgs/MarkerArray) draws
them. Their positions, and ``~target``, are in ``~base_frame``: each person's point in the
camera's optical frame moved there by tf2 through the static transforms this node
broadcasts from the ``~camera_*`` parameters (messages.py, io/mount.py).
``/diagnostics`` (diagnostic_updater): the frames (rate, detector latency, refused as bad
or late) and the e-stop; the levels are robot_common.health's.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from pathlib import Path
from urllib.parse import urlparse

import rosgraph
import rospkg
import rospy
import tf2_geometry_msgs
import tf2_ros
from geometry_msgs.msg import PointStamped, Twist
from nav_msgs.msg import Odometry
from robot_common import health, masterwatch
from robot_common.diagnostics import start_diagnostics
from robot_common.limits import ESTOP_TOPIC, plausible_speed, speed_bound_mps
from robot_common.ratelog import RateLimitedLog, reason_of
from robot_common.rosparams import private_params
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Bool, Empty, Int32, String

from person_following.control.arbitration import (
    OPERATOR_CMD_TOPIC,
    OPERATOR_MODE_TOPIC,
    SOURCE_MANUAL,
    Arbiter,
    ArbitrationError,
)
from person_following.control.command import STOP
from person_following.control.follow import RobotTravel
from person_following.io.camera_node import JpegPublisher
from person_following.io.frames import FrameError, check_size, decode_compressed, decode_raw
from person_following.io.mount import camera_transforms
from person_following.io.source import CameraSource, SourceError
from person_following.io.staleness import FrameDelay
from person_following.ranging.posewidth import width_source
from person_following.tracking import memory

from . import messages, params
from .detection import DetectorError, make_detector
from .outputs_node import Outputs, twist
from .pipeline import Person

NODE_NAME = "people_and_distance"
CAMERA_JPEG_QUALITY = 90  # republished camera frames: near-lossless, ~50 KB at 640x480
MAX_PENDING_REQUESTS = 8  # operator requests between two frames; older ones are dropped


class LatestFrame:
    """A one-slot mailbox: put() replaces what was there and counts it as dropped."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: tuple[object, rospy.Time] | None = None
        self.dropped = 0

    def put(self, item: object, stamp: rospy.Time) -> None:
        with self._cond:
            if self._item is not None:
                self.dropped += 1
            self._item = (item, stamp)
            self._cond.notify()

    def take(self, timeout_s: float) -> tuple[object, rospy.Time] | None:
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout_s)
            item, self._item = self._item, None
            return item


class PeopleAndDistance:
    def __init__(self, p: dict) -> None:
        self.p = p
        self.camera_info = params.camera_info(p)
        self.calibration = params.calibration(p, self.camera_info)
        self._broadcast_camera_pose()
        self.detector = make_detector(params.detector_config(p))
        self.pipeline = params.pipeline(p, self.detector, self.calibration)
        self.regions = self.pipeline.regions.cfg  # drawn on ~annotated
        self.memory = self._recall_target(p)
        self.arbiter = Arbiter(p["manual_timeout_s"])
        self.faults = RateLimitedLog(rospy.logwarn)
        self.out = Outputs(p, self.arbiter, self.calibration, self.in_base, self.faults)
        self._subscribe_operator()
        self._requests: deque[tuple[str, int]] = deque(maxlen=MAX_PENDING_REQUESTS)
        self._requests_lock = threading.Lock()
        rospy.Subscriber("~select", Int32, lambda m: self._request("select", m.data), queue_size=4)
        rospy.Subscriber("~release", Empty, lambda _: self._request("release", -1), queue_size=4)
        self.mailbox = LatestFrame()
        self.frames = 0
        self.bad_frames = 0
        self._travel = RobotTravel()
        self._travel_lock = threading.Lock()
        self._last_frame_s = math.nan
        # The same bound as navbot's on the wheel speeds: a forward speed beyond it is not
        # the robot's (navbot drops those; another publisher of the topic may not).
        self._speed_bound_mps = speed_bound_mps()
        self.master_lost = threading.Event()
        if p["robot_speed_topic"]:
            rospy.Subscriber(p["robot_speed_topic"], Odometry, self._on_odometry, queue_size=1)
        self._camera: CameraSource | None = None
        # Frames from another host are judged late against the stream's own fastest
        # delay, never against this host's clock (see staleness.py, README "Two machines").
        self._delay = FrameDelay() if p["max_frame_delay_s"] > 0 else None
        self.late_frames = 0
        self.rate = health.RateWindow()
        self._since = health.Since()
        if p["camera"]:
            self._camera = CameraSource(
                p["camera"],
                p["camera_width_px"],
                p["camera_height_px"],
                on_frame=lambda f: self.mailbox.put(f, rospy.Time.now()),
                log=lambda text: self.faults(reason_of(text), text),
            )
            self._camera.start()
            # The frames read from the camera go out on image_topic too (while someone
            # listens), so `rosbag record` of a robot run replays through this node as is.
            self.camera_pub = JpegPublisher(
                p["image_topic"], CAMERA_JPEG_QUALITY, p["camera_optical_frame"], self.camera_info
            )
            source = f"camera {p['camera']!r} (republished on {p['image_topic']})"
        else:
            topic = p["image_topic"]
            compressed = topic.rstrip("/").endswith("/compressed")
            rospy.Subscriber(
                topic,
                CompressedImage if compressed else Image,
                lambda m: self.mailbox.put(m, m.header.stamp),
                queue_size=1,
                buff_size=1 << 24,
            )
            source = f"topic {topic} ({'CompressedImage' if compressed else 'Image'})"
        rospy.loginfo(
            "people_and_distance: %s, %s, %s controller, f=%.1f px (%s), person width %.3f m "
            "(width from %s), regions %.0f/%.0f px",
            source,
            self.detector.backend,
            p["controller"],
            self.calibration.focal_length_px,
            "~focal_length_px"
            if p["focal_length_px"]
            else f"camera_info {p['camera_info_url']}"
            if self.camera_info is not None
            else "the calibration's Eq. 4",
            self.calibration.person_width_m,
            width_source(self.pipeline.target_width),
            self.regions.left_bound_px,
            self.regions.right_bound_px,
        )

    # --- /diagnostics (read from the updater's timer thread) ---------------------------
    def frames_status(self) -> health.Status:
        refused = {
            "bad": self._since("bad", self.bad_frames),
            "late": self._since("late", self.late_frames),
        }
        totals = {
            "frames": self.frames,
            "dropped (a newer one came)": self.mailbox.dropped,
            "bad": self.bad_frames,
            "late": self.late_frames,
        }
        return health.frames_status(
            self.rate, time.monotonic(), self.p["stale_timeout_s"], refused, totals
        )

    def estop_status(self) -> health.Status:
        return health.estop_status(self.arbiter.estop, self.master_lost.is_set(), self.arbiter.mode)

    def _broadcast_camera_pose(self) -> None:
        """The camera's static transforms on /tf_static, and in this node's own tf2 buffer,
        which moves the people from the optical frame to ~base_frame."""
        stamp = rospy.Time.now()
        transforms = camera_transforms(params.camera_mount(self.p))
        for t in transforms:
            t.header.stamp = stamp
        self._static_tf = tf2_ros.StaticTransformBroadcaster()
        self._static_tf.sendTransform(transforms)
        buffer = tf2_ros.Buffer()
        for t in transforms:
            buffer.set_transform_static(t, NODE_NAME)
        self._to_base = buffer.lookup_transform(
            self.p["base_frame"], self.p["camera_optical_frame"], rospy.Time(0)
        )

    def in_base(self, person: Person) -> PointStamped:
        """Her point (messages.optical_point) in ~base_frame, by tf2."""
        point = PointStamped(point=messages.optical_point(person))
        point.header.frame_id = self.p["camera_optical_frame"]
        return tf2_geometry_msgs.do_transform_point(point, self._to_base)

    def _recall_target(self, p: dict) -> memory.Keeper | None:
        """The target of the run before this one, if it ended just now (see memory.py)."""
        if p["target_memory_s"] <= 0 or self.pipeline.tracking is None:
            return None
        keeper = memory.Keeper(target_memory_path(p))
        remembered, why = memory.load(keeper.path, p["target_memory_s"], time.time())
        if remembered is None:
            rospy.loginfo("people_and_distance: %s", why)
        else:
            self.pipeline.recall(remembered)
            rospy.logwarn(
                "people_and_distance: %s: re-acquiring her by her looks, and nobody else "
                "(~release to choose anew)",
                why,
            )
        return keeper

    def keep_target(self) -> None:
        if self.memory is not None:
            problem = self.memory.update(self.pipeline.memory(), time.monotonic(), time.time())
            if problem:
                self.faults("target_memory", f"people_and_distance: {problem}")

    # --- the loop -----------------------------------------------------------------
    def spin(self) -> None:
        stale_s = self.p["stale_timeout_s"]
        while not rospy.is_shutdown():
            self.faults.flush()
            item = self.mailbox.take(stale_s)
            if item is None:
                self.out.stop(f"no frame for {stale_s:.2f} s")
                continue
            self.handle(*item)

    def _request(self, kind: str, track_id: int) -> None:
        with self._requests_lock:
            self._requests.append((kind, track_id))

    def apply_requests(self) -> None:
        """Operator requests, in the order they came, between two frames."""
        with self._requests_lock:
            pending = list(self._requests)
            self._requests.clear()
        for kind, track_id in pending:
            if kind == "select":
                rospy.loginfo("people_and_distance: select track %d requested", track_id)
                self.pipeline.select(track_id)
            else:
                rospy.loginfo("people_and_distance: target released")
                self.pipeline.release()

    def _on_odometry(self, msg: Odometry) -> None:
        if not plausible_speed(msg.twist.twist.linear.x, self._speed_bound_mps):
            self.faults(
                "impossible_odom",
                f"people_and_distance: dropped an impossible robot speed on "
                f"{self.p['robot_speed_topic']}: {msg.twist.twist.linear.x:.3g} m/s "
                f"(bound {self._speed_bound_mps:g} m/s)",
            )
            return
        with self._travel_lock:
            self._travel.add(msg.header.stamp.to_sec(), msg.twist.twist.linear.x)

    def robot_speed_mps(self, stamp_s: float) -> float | None:
        """The robot's mean measured forward speed (m/s) since the previous frame's stamp;
        None if unknown (the pipeline then takes the last commanded speed)."""
        with self._travel_lock:
            speed = self._travel.mean_speed_mps(self._last_frame_s, stamp_s)
        self._last_frame_s = stamp_s
        return speed

    def handle(self, raw: object, stamp: rospy.Time) -> None:
        if self.master_lost.is_set():
            self.out.stop("ROS master gone", stamp)
            return
        self.apply_requests()
        if self.is_late(stamp):
            return
        try:
            frame = self.decode(raw)
            if self.camera_info is not None:
                info = self.camera_info
                calibrated = f"~camera_info_url's camera_info ({self.p['camera_info_url']})"
                check_size(frame, info.width, info.height, calibrated)
            result = self.pipeline.process(
                frame, stamp.to_sec(), robot_speed_mps=self.robot_speed_mps(stamp.to_sec())
            )
        except (FrameError, DetectorError) as exc:
            self.bad_frames += 1
            self.out.stop(f"bad frame ({exc})", stamp)
            return
        self.frames += 1
        self.keep_target()
        self.rate.add(time.monotonic(), result.stage_ms.get("detect", math.nan))
        self.out.command(result.command, stamp)
        if self._camera is not None and self.camera_pub.has_subscribers():
            self.camera_pub.publish(frame, stamp)
        self.out.target_state(result, stamp)
        self.out.people(result, stamp)
        if self.p["annotate"] and self.out.wants_annotated():
            counts = f"frames {self.frames} dropped {self.mailbox.dropped} bad {self.bad_frames}"
            self.out.annotated(frame, result, self.regions, counts, stamp)
        self.out.log_change(result)

    def is_late(self, stamp: rospy.Time) -> bool:
        """A frame later than ~max_frame_delay_s (a burst after an outage): dropped, counted,
        answered with a zero Twist."""
        if self._delay is None:
            return False
        excess_s = self._delay.excess_s(stamp.to_sec(), rospy.get_time())
        if excess_s is None or excess_s <= self.p["max_frame_delay_s"]:
            return False
        self.late_frames += 1
        self.out.stop(f"late frame dropped ({excess_s:.2f} s behind the stream)")
        return True

    def decode(self, raw: object):  # noqa: ANN201 - numpy array
        if isinstance(raw, CompressedImage):
            return decode_compressed(bytes(raw.data))
        if isinstance(raw, Image):
            return decode_raw(raw.encoding, raw.width, raw.height, raw.step, bytes(raw.data))
        return raw  # a BGR frame from the camera thread

    # --- the operator's inputs (operator_station): see arbitration.py ----------------
    def _subscribe_operator(self) -> None:
        # This node stays the only /cmd_vel publisher: the operator's commands are inputs
        # of its arbiter. With no operator node these topics are silent and change nothing.
        rospy.Subscriber(ESTOP_TOPIC, Bool, self._on_estop, queue_size=4)
        rospy.Subscriber(OPERATOR_MODE_TOPIC, String, self._on_mode, queue_size=4)
        rospy.Subscriber(OPERATOR_CMD_TOPIC, Twist, self._on_manual, queue_size=1)

    def _on_estop(self, msg: Bool) -> None:
        self.arbiter.set_estop(msg.data)
        rospy.logwarn("people_and_distance: emergency stop %s", "ON" if msg.data else "off")
        if msg.data:
            self.out.stop_now()  # at once, not at the next frame

    def _on_mode(self, msg: String) -> None:
        try:
            self.arbiter.set_mode(msg.data)
        except ArbitrationError as exc:
            self.faults("operator_mode", f"people_and_distance: {OPERATOR_MODE_TOPIC}: {exc}")
            return
        rospy.loginfo("people_and_distance: operator mode %s", msg.data)

    def _on_manual(self, msg: Twist) -> None:
        try:
            self.arbiter.set_manual(msg.linear.x, msg.angular.z, time.monotonic())
        except ArbitrationError as exc:
            self.faults("operator_cmd", f"people_and_distance: {OPERATOR_CMD_TOPIC}: {exc}")
            return
        decision = self.arbiter.select(STOP, time.monotonic())
        if decision.source == SOURCE_MANUAL and not self.master_lost.is_set():
            self.out.drive(decision.command)  # manual driving is not frame-paced

    def shutdown(self) -> None:
        if self._camera is not None:
            self._camera.stop()
        self.out.stop_now()
        time.sleep(0.1)  # let the zero Twist leave before the publisher closes
        rospy.loginfo(
            "people_and_distance: stopped (%d frames, %d dropped, %d bad, %d late)",
            self.frames,
            self.mailbox.dropped,
            self.bad_frames,
            self.late_frames,
        )


def target_memory_path(p: dict) -> Path:
    """``~target_memory_file``, or one file per node name and master port in $ROS_HOME."""
    if p["target_memory_file"]:
        return Path(p["target_memory_file"]).expanduser()
    port = urlparse(rosgraph.get_master_uri()).port
    name = rospy.get_name().strip("/").replace("/", "_")
    return Path(rospkg.get_ros_home()) / "person_following" / f"{name}_{port}.npz"


def read_params() -> dict:
    """Private parameters over the config/ defaults, checked; ParamError names a bad one."""
    p = params.resolve(private_params(nested=params.defaults()))
    params.validate(p)
    return p


def main() -> int:
    rospy.init_node(NODE_NAME)
    try:
        p = read_params()
        node = PeopleAndDistance(p)
    except (params.ParamError, DetectorError, SourceError, tf2_ros.TransformException) as exc:
        rospy.logfatal("people_and_distance: %s", exc)
        # A stopped robot is the safe answer to a bad set-up.
        rospy.Publisher("/cmd_vel", Twist, queue_size=1, latch=True).publish(twist(STOP))
        time.sleep(0.3)
        return 2
    rospy.loginfo(
        "people_and_distance: parameters %s", ", ".join(f"{k}={v!r}" for k, v in sorted(p.items()))
    )
    if masterwatch.carried(masterwatch.ESTOP_CARRY):
        # Engaged when roscore restarted; the new master never heard the station's latch.
        node.arbiter.set_estop(True)
        rospy.logwarn("people_and_distance: emergency stop ON (engaged before the master restart)")

    def before_restart() -> None:
        masterwatch.carry(masterwatch.ESTOP_CARRY, "1" if node.arbiter.estop else "")
        node.shutdown()

    start_diagnostics(
        NODE_NAME,
        {
            "frames": node.frames_status,
            "e-stop": node.estop_status,
        },
    )
    rospy.on_shutdown(node.shutdown)
    if node.memory is not None:
        rospy.on_shutdown(node.memory.close)  # not run by a re-execution for a new master
    masterwatch.supervise(
        rospy.get_name(),
        on_lost=lambda _why: node.master_lost.set(),
        on_back=node.master_lost.clear,
        before_restart=before_restart,
        log=lambda text: rospy.logwarn("people_and_distance: %s", text),
    )
    node.spin()
    return 0

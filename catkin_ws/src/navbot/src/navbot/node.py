"""The navbot node: ROS wiring around the ROS-free rosserial host (the only rospy module).

``rosrun navbot navbot _port:=/dev/ttyACM0 _baud:=57600``

* Every device publication is republished on a ROS topic of the same name (``speed`` ->
  ``/speed``) with the installed message class; every device subscriber other than
  ``cmd_vel`` is fed from the ROS topic of its name.
* ``/cmd_vel`` (geometry_msgs/Twist) is checked (NaN/inf -> zero), clamped to the limits
  and relayed to the device's ``cmd_vel`` subscriber: only the newest, paced to the baud
  rate, and zero once no fresh command came for ``~cmd_timeout_s`` (navbot.command).
* While the ROS master is gone only zero is sent; a new master restarts the node in place
  (robot_common.masterwatch).
* Repeated fault lines are rate-limited per reason (robot_common.ratelog).
* ``/odom`` (nav_msgs/Odometry) is integrated from the device's ``speed`` publication
  (geometry_msgs/Vector3Stamped: x left, y right wheel m/s, stamped by the device); a
  sample with an impossible speed (corruption that passed the checksum) is dropped.
  With ``~publish_tf`` (default on) the same pose goes out on TF as ``~odom_frame`` ->
  ``~base_frame``, with the /odom message's stamp (as diff_drive_controller does).
* ``/diagnostics`` (diagnostic_updater, 1 Hz): the serial link and the command path (holds,
  the command timeout's trips, refused commands); levels in robot_common.health.
* The serial port is reopened every ``reconnect_period_s`` while it is missing or failing.
  On shutdown a zero Twist and then the tx-stop frame are sent.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import genpy
import rospy
import serial
import tf2_ros
import yaml
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry as OdometryMsg
from robot_common import health, masterwatch
from robot_common.diagnostics import start_diagnostics
from robot_common.limits import ESTOP_TOPIC
from robot_common.ratelog import DEFAULT_PERIOD_S, LogLimiter, RateLimitedLog, reason_of
from roslib.message import get_message_class
from std_msgs.msg import Bool

from navbot import odometry
from navbot.command import CommandGate, send_period_s
from navbot.config import ConfigError, NodeConfig, read_config
from navbot.host import MAX_ENDPOINTS, Endpoint, RosserialHost
from navbot.messages import (
    clamp_twist,
    device_logger,
    is_finite_twist,
    odom_message,
    odom_transform,
    param_response,
)
from navbot.protocol import (
    FRAME_OVERHEAD,
    MAX_PAYLOAD_BYTES,
    RosserialError,
)

CMD_VEL_TOPIC = "cmd_vel"
"""ROS topic and device subscriber carrying velocity commands."""
SPEED_TOPIC = "speed"
"""Device publication with the measured wheel speeds that /odom integrates."""
ODOM_TOPIC = "odom"
ESTOP_HOLD = "emergency stop"  # the hold reason while /estop is true
SPEED_MSG_TYPE = "geometry_msgs/Vector3Stamped"

SERIAL_READ_TIMEOUT_S = 0.02
"""Longest a spin blocks on the port: bounds the /cmd_vel relay latency."""
SERIAL_WRITE_TIMEOUT_S = 1.0
"""A device that stops reading for this long is treated as lost."""
ERROR_REPORT_PERIOD_S = DEFAULT_PERIOD_S
"""Framing error counts are summarised in at most one log line this often."""
TWIST_FRAME_BYTES = FRAME_OVERHEAD + 6 * 8
"""A geometry_msgs/Twist frame on the wire (6 float64)."""
MASTER_HOLD = "master"
"""The hold reason while the ROS master is gone."""
ODOM_MAX_DT_S = 0.5
"""Longest gap between speed samples that is still integrated (longer: a reconnect)."""
PUBLISHER_QUEUE_SIZE = 10
SHUTDOWN_GRACE_S = 2 * SERIAL_WRITE_TIMEOUT_S + 1.0
"""Longest wait at shutdown for the serial loop (two bounded writes plus a read)."""


class NavbotBridge:
    """Owns the serial port, the host session and the ROS endpoints."""

    def __init__(self, config: NodeConfig) -> None:
        self.config = config
        self._lock = threading.Lock()
        # Newest message per relayed device subscriber topic (not cmd_vel: the gate has
        # that); the serial loop sends and clears them.
        self._pending: dict[str, Any] = {}
        self._gate = CommandGate(
            Twist(),
            timeout_s=config.cmd_timeout_s,
            period_s=send_period_s(TWIST_FRAME_BYTES, config.baud),
        )
        self.faults = RateLimitedLog(rospy.logwarn)
        self._device_lines = LogLimiter()
        self._cmd_vel_announced = False
        self._stop = threading.Event()
        self._host: RosserialHost | None = None  # the session's, for /diagnostics
        self._away_since_s = time.monotonic()
        self.sessions = 0
        self.nan_cmds = 0
        self._since = health.Since()
        self._publishers: dict[str, rospy.Publisher] = {}
        self._relays: dict[str, rospy.Subscriber] = {}
        self._odometry = odometry.WheelOdometry(
            config.track_width_m, config.max_wheel_speed_mps, ODOM_MAX_DT_S
        )
        self._odom_pub = rospy.Publisher(ODOM_TOPIC, OdometryMsg, queue_size=PUBLISHER_QUEUE_SIZE)
        self._tf = tf2_ros.TransformBroadcaster() if config.publish_tf else None
        self._cmd_sub = rospy.Subscriber(CMD_VEL_TOPIC, Twist, self._on_cmd_vel, queue_size=1)
        self._estop_sub = rospy.Subscriber(ESTOP_TOPIC, Bool, self._on_estop, queue_size=4)
        # The newest camera frame stamp the controller has answered (~frame_stamp_topic):
        # made by this host's camera, so judged on this host's clock, never the far side's.
        self._newest_frame_s = -math.inf
        self.stale_cmds = 0
        if config.frame_stamp_topic:
            rospy.Subscriber(
                config.frame_stamp_topic, TwistStamped, self._on_frame_stamp, queue_size=1
            )

    # --- ROS callbacks: keep only the newest message ---

    def _on_cmd_vel(self, msg: Twist) -> None:
        if self.config.frame_stamp_topic and not self._controller_sees_now():
            return  # not offered: the gate's timeout stops the wheels, nothing old drives
        if not is_finite_twist(msg):
            with self._lock:
                self._gate.refuse()
            self.nan_cmds += 1
            self.faults("nan_cmd_vel", "navbot: /cmd_vel with NaN or inf refused; sending zero")
            return
        command = clamp_twist(msg, self.config.max_linear_mps, self.config.max_angular_rps)
        with self._lock:
            self._gate.offer(command)

    # --- holds: only zero goes to the wheels while any is set ---

    def hold(self, reason: str) -> None:
        """Send only zero until release(reason) (thread-safe). E.g. the master is gone."""
        with self._lock:
            self._gate.hold(reason)

    def release(self, reason: str) -> None:
        """Drop a hold; the wheels move again with the next fresh /cmd_vel (thread-safe)."""
        with self._lock:
            self._gate.release(reason)

    def held(self, reason: str) -> bool:
        """Whether ``reason`` holds the wheels now (thread-safe)."""
        with self._lock:
            return reason in self._gate.holds

    def _on_estop(self, msg: Bool) -> None:
        # The e-stop holds here too, closest to the wheels, whatever /cmd_vel says; after
        # it is released the wheels move only on a fresh command.
        (self.hold if msg.data else self.release)(ESTOP_HOLD)
        rospy.logwarn("navbot: emergency stop %s", "ON" if msg.data else "off")

    def _on_frame_stamp(self, msg: TwistStamped) -> None:
        with self._lock:
            self._newest_frame_s = max(self._newest_frame_s, msg.header.stamp.to_sec())

    def _controller_sees_now(self) -> bool:
        """True while the controller has answered a frame at most ~max_frame_age_s old.

        After a link outage the commands TCP held back, and those computed from frames it
        held back, arrive before any answer to a fresh frame: all are refused here.
        """
        with self._lock:
            age_s = rospy.get_time() - self._newest_frame_s
        if age_s <= self.config.max_frame_age_s:
            return True
        self.stale_cmds += 1
        self.faults(
            "stale_cmd_vel",
            f"navbot: /cmd_vel refused: the controller's newest frame is {age_s:.2f} s old "
            f"(> ~max_frame_age_s {self.config.max_frame_age_s:g} s; "
            f"{self.stale_cmds} refused so far)",
        )
        return False

    def _relay(self, topic_name: str) -> Any:
        def callback(msg: Any) -> None:
            with self._lock:
                self._pending[topic_name] = msg

        return callback

    # --- host callbacks (serial thread) ---

    def _on_endpoint(self, endpoint: Endpoint) -> None:
        try:
            self._wire_endpoint(endpoint)
        except (ValueError, rospy.ROSException) as exc:
            # A device may announce a name ROS refuses ("my topic"); skip it, keep the rest.
            rospy.logwarn("navbot: cannot wire device topic %r: %s", endpoint.name, exc)

    def _wire_endpoint(self, endpoint: Endpoint) -> None:
        name = endpoint.name
        if endpoint.is_publisher:
            known = self._publishers.get(name)
            if known is not None and known.data_class is endpoint.msg_class:
                return
            if known is None and len(self._publishers) >= MAX_ENDPOINTS:
                return
            if known is not None:
                known.unregister()
            self._publishers[name] = rospy.Publisher(
                name, endpoint.msg_class, queue_size=PUBLISHER_QUEUE_SIZE
            )
            rospy.loginfo("navbot: device publishes %s [%s]", name, endpoint.info.message_type)
            return
        if rospy.resolve_name(name) == rospy.resolve_name(CMD_VEL_TOPIC):
            if not self._cmd_vel_announced:
                rospy.loginfo("navbot: device subscribes %s [%s]", name, endpoint.info.message_type)
                self._cmd_vel_announced = True
            return
        known_sub = self._relays.get(name)
        if known_sub is not None and known_sub.data_class is endpoint.msg_class:
            return
        if known_sub is None and len(self._relays) >= MAX_ENDPOINTS:
            return
        if known_sub is not None:
            known_sub.unregister()
        self._relays[name] = rospy.Subscriber(
            name, endpoint.msg_class, self._relay(name), queue_size=1
        )
        rospy.loginfo("navbot: device subscribes %s [%s]", name, endpoint.info.message_type)

    def _on_publication(self, endpoint: Endpoint, msg: Any) -> None:
        try:
            is_speed = endpoint.name == SPEED_TOPIC and endpoint.info.message_type == SPEED_MSG_TYPE
            if is_speed and not self._integrate_speed(msg):
                return  # impossible: not a measurement, not republished
            publisher = self._publishers.get(endpoint.name)
            if publisher is not None:
                publisher.publish(msg)
        except rospy.ROSException:
            # Topics close while ROS shuts down; the serial loop still has to stop the board.
            if not rospy.is_shutdown():
                raise

    def _integrate_speed(self, msg: Any) -> bool:
        """Integrate one /speed sample into /odom; False if it was dropped as impossible."""
        pose = self._odometry.add(
            msg.vector.x, msg.vector.y, msg.header.stamp.to_sec(), time.monotonic()
        )
        if pose is None:
            self.faults(
                "impossible_speed",
                f"navbot: dropped an impossible wheel speed from the device "
                f"({msg.vector.x:.3g}, {msg.vector.y:.3g} m/s; bound "
                f"{self._odometry.bound_mps:g} m/s; {self._odometry.rejected} so far)",
            )
            return False
        odom = odom_message(pose, rospy.Time.now(), self.config.odom_frame, self.config.base_frame)
        self._odom_pub.publish(odom)
        if self._tf is not None:
            self._tf.sendTransform(odom_transform(odom))
        return True

    def _on_device_log(self, level: int, text: str) -> None:
        # A device may log in a loop: each distinct line at most once per period.
        line = self._device_lines.admit(f"{level} {reason_of(text)}", f"navbot device: {text}")
        if line is None:
            return
        device_logger(level)(line)

    def _param_lookup(self, name: str) -> tuple[tuple, tuple, tuple] | None:
        try:
            return param_response(rospy.get_param(name))
        except KeyError:
            return None
        except OSError as exc:  # the master is gone: "not set", and the serial loop lives on
            self.faults("param_no_master", f"navbot: device asked for {name}: {exc}")
            return None

    # --- the serial loop ---

    def _open(self) -> serial.Serial:
        return serial.Serial(
            self.config.port,
            self.config.baud,
            timeout=SERIAL_READ_TIMEOUT_S,
            write_timeout=SERIAL_WRITE_TIMEOUT_S,
            exclusive=True,
        )

    def _make_host(self, port: serial.Serial) -> RosserialHost:
        return RosserialHost(
            stream=port,
            lookup=get_message_class,
            on_publication=self._on_publication,
            on_endpoint=self._on_endpoint,
            on_fault=lambda reason, text: self.faults(reason, f"navbot: {text}"),
            on_device_log=self._on_device_log,
            param_lookup=self._param_lookup,
            decode_errors=(genpy.DeserializationError, ValueError, IndexError),
            wall_time_s=rospy.get_time,
            sync_timeout_s=self.config.sync_timeout_s,
            max_payload=MAX_PAYLOAD_BYTES,
            required_subscribers=(CMD_VEL_TOPIC,),
        )

    @staticmethod
    def _port_busy(port: Any) -> bool:
        """True while the driver still holds unsent bytes: newer data must not queue behind.
        (A pty always says 0; the pacing alone keeps it empty.)"""
        try:
            return bool(getattr(port, "out_waiting", 0))
        except (OSError, ValueError):
            return False

    def _send_pending(self, host: RosserialHost, port: Any) -> None:
        # Until the first handshake is complete there is nowhere to send to (the first
        # ~50 ms of every link); once the host had to ask again, refusals are reported.
        if not host.ready and not host.faults.handshake_retries or self._port_busy(port):
            return
        with self._lock:
            command = self._gate.next_send()
            pending, self._pending = self._pending, {}
        if command is not None and not host.publish(CMD_VEL_TOPIC, command):
            self.faults(
                "send_refused",
                f"navbot: cmd_vel not sent: the device has not announced it yet "
                f"({host.faults.send_refused} refused so far)",
            )
        for topic_name, msg in pending.items():
            if not host.publish(topic_name, msg):
                self.faults(f"send_refused {topic_name}", f"navbot: {topic_name} not sent")

    def _session(self, host: RosserialHost) -> None:
        """Run one connection until shutdown; RosserialError propagates (link lost)."""
        with self._lock:
            self._pending.clear()  # commands from before the link are stale
            self._gate.reset()
        host.start()
        self._host = host
        self.sessions += 1
        next_report_s = time.monotonic() + ERROR_REPORT_PERIOD_S
        announced = False
        while not self.stopping():
            host.spin_once()
            if host.ready and not announced:
                announced = True
                rospy.loginfo(
                    "navbot: device on %s answered the handshake and subscribes %s",
                    self.config.port,
                    CMD_VEL_TOPIC,
                )
            self._send_pending(host, host.stream)
            if time.monotonic() >= next_report_s:
                next_report_s = time.monotonic() + ERROR_REPORT_PERIOD_S
                report = host.error_report()
                if report:
                    rospy.logwarn("navbot: %s", report)
            self.faults.flush()
        # Shutdown: stop the motors first, then tell the device the host is leaving.
        host.publish(CMD_VEL_TOPIC, Twist())
        host.close()

    # --- /diagnostics (read from the updater's timer thread) ---

    def link_status(self) -> health.Status:
        host = self._host
        linked = host is not None and host.ready
        # Away since the last session ended (or the start), also while a new one handshakes.
        return health.link_status(
            self.config.port,
            linked,
            time.monotonic() - self._away_since_s,
            host.frames_in if host is not None else 0,
            host.parser.errors.total() if host is not None else 0,
            self.sessions,
        )

    def command_status(self) -> health.Status:
        with self._lock:
            holds = self._gate.holds
            expired = self._gate.expired
        return health.command_status(
            holds, expired, self._since("expired", expired), self.nan_cmds, self.stale_cmds
        )

    def _sleep(self, duration_s: float) -> None:
        self._stop.wait(duration_s)

    def request_stop(self) -> None:
        """Ask the serial loop to stop the board, send tx-stop and return (thread-safe)."""
        self._stop.set()

    def stopping(self) -> bool:
        """True once a stop was requested or ROS is shutting down."""
        return self._stop.is_set() or rospy.is_shutdown()

    def run(self) -> None:
        """Connect, serve, reconnect on failure, until ROS shuts down."""
        cfg = self.config
        outage_logged = False
        while not self.stopping():
            try:
                port = self._open()
            except (OSError, ValueError) as exc:  # pyserial's SerialException is an OSError
                if not outage_logged:
                    rospy.logwarn(
                        "navbot: cannot open %s (%s); retrying every %g s",
                        cfg.port,
                        exc,
                        cfg.reconnect_period_s,
                    )
                    outage_logged = True
                self._sleep(cfg.reconnect_period_s)
                continue
            (rospy.logdebug if outage_logged else rospy.loginfo)(
                "navbot: opened %s at %d baud", cfg.port, cfg.baud
            )
            host = self._make_host(port)
            try:
                self._session(host)
            except RosserialError as exc:
                # One line per outage: a port that opens and fails at once while the board
                # is away would otherwise log every reconnect_period_s.
                log = rospy.logwarn if host.frames_in or not outage_logged else rospy.logdebug
                log(
                    "navbot: serial link to %s lost (%s); reconnecting every %g s",
                    cfg.port,
                    exc,
                    cfg.reconnect_period_s,
                )
                outage_logged = True
            else:
                outage_logged = False
            finally:
                port.close()
                self._host = None
                self._away_since_s = time.monotonic()
            if not self.stopping():
                self._sleep(cfg.reconnect_period_s)


def main() -> int:
    """Entry point of ``rosrun navbot navbot``; returns the process exit code."""
    rospy.init_node("navbot")
    try:
        config = read_config()
    except (ConfigError, OSError, yaml.YAMLError) as exc:
        rospy.logfatal("navbot: bad parameter: %s", exc)
        return 1
    rospy.loginfo("navbot: parameters %s", config)
    bridge = NavbotBridge(config)
    if masterwatch.carried(masterwatch.ESTOP_CARRY):
        # Engaged when roscore restarted: the new master has not heard of it (the station's
        # latched /estop was the old master's), so it holds until /estop false comes again.
        bridge.hold(ESTOP_HOLD)
        rospy.logwarn("navbot: emergency stop ON (engaged before the ROS master restarted)")
    worker = threading.Thread(target=bridge.run, name="navbot_serial", daemon=True)

    def on_shutdown() -> None:
        # Runs first in rospy's shutdown, while topics still work: stop the board before
        # anything is torn down, and hold shutdown until the zero Twist and tx-stop are out.
        bridge.request_stop()
        worker.join(SHUTDOWN_GRACE_S)

    def before_restart() -> None:
        # A new master: stop the board and leave the port as at shutdown, so that the
        # process that replaces this one opens it afresh.
        bridge.hold(MASTER_HOLD)
        masterwatch.carry(masterwatch.ESTOP_CARRY, "1" if bridge.held(ESTOP_HOLD) else "")
        on_shutdown()

    start_diagnostics(
        f"navbot on {config.port}",
        {"serial link": bridge.link_status, "commands": bridge.command_status},
    )
    # The serial loop runs on its own thread so that the SIGINT handler (rospy's shutdown,
    # on the main thread) never interrupts it inside a publish() that holds a topic lock.
    worker.start()
    rospy.on_shutdown(on_shutdown)
    masterwatch.supervise(
        rospy.get_name(),
        on_lost=lambda _why: bridge.hold(MASTER_HOLD),
        on_back=lambda: bridge.release(MASTER_HOLD),
        before_restart=before_restart,
        log=lambda text: rospy.logwarn("navbot: %s", text),
    )
    while worker.is_alive():
        worker.join(0.1)
    if not bridge.stopping():
        rospy.logfatal("navbot: serial loop ended unexpectedly")
        return 1
    return 0

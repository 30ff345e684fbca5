"""The follow_sim node: the closed loop's world and camera (the only rospy module of sim/).

    rosrun person_following follow_sim _scenario:=straight_away _duration_s:=30

The loop: this node renders the camera frame of the robot's true pose ->
/camera/image_raw/compressed -> people_and_distance -> /cmd_vel -> navbot -> the firmware
in the simulated Mega -> /speed (measured wheel speeds) -> this node integrates them into
the robot's pose -> the next frame. /cmd_vel is never read here: the robot moves only as
far as its simulated wheels turned.

Until the chain answers (wheel speeds flowing, the follower's first ~target_state) only
the opening scene's images go out; then the scenario clock starts, and every frame of the
run also publishes its truth, stamped with the frame's render time (= header.stamp):
/sim/robot_pose (geometry_msgs/PoseStamped, frame "world"), /sim/people
(geometry_msgs/PoseArray, every person, in /sim/people_info's order) and /sim/people_info
(person_following/SimPeople: each one's id, name, target flag, true box, visible share).
/sim/info (person_following/SimRun, latched: scenario, controller, camera, follow
distance) describes the run, so a recording of these topics is scored again by
``python -m person_following.sim.metrics``. The result is printed as one JSON line on
stdout and written with the plot into ~output_dir.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable

import cv2
import rospy
import yaml
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, Vector3Stamped
from robot_common.rosparams import private_params
from sensor_msgs.msg import CompressedImage

from person_following.msg import People, SimPeople, SimPerson, SimRun, TargetState
from person_following.sim.scene import Camera, Cutout, Person, SceneError, SceneRenderer, load_cast

from .. import params as follower_params
from . import config as sim_config
from . import scenarios
from .backdrop import Panorama
from .metrics import (
    MetricsError,
    NodeFrame,
    PersonSample,
    TruthFrame,
    compute,
    node_frame,
    people_dict,
    run_dict,
    state_dict,
)
from .plot import plot_run
from .world import Anchors, WheelRobot, WorldError, drawable, in_view, people_at

NODE_NAME = "follow_sim"
WORLD_FRAME = "world"
STARTUP_FRAME_PERIOD_S = 0.1  # frames of the opening scene while the chain comes up
LATCH_GRACE_S = 0.5  # let latched results reach subscribers before the node exits
BACK_MIN_SPEED_MPS = 0.1  # walking faster than this decides which side the camera sees
BACK_MIN_COSINE = 0.5  # ... if within 60 deg of straight away from (or toward) the camera


def _quaternion_z(yaw_rad: float) -> tuple[float, float]:
    return math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)


def _load_camera(people_yaml) -> Camera:  # noqa: ANN001 - Path
    """The camera model the cast was calibrated with (people.yaml's ``camera``)."""
    try:
        cam = yaml.safe_load(people_yaml.read_text())["camera"]
        return Camera(
            float(cam["focal_length_px"]),
            int(cam["width_px"]),
            int(cam["height_px"]),
            float(cam["height_m"]),
        )
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as exc:
        raise SceneError(f"no camera model in {people_yaml}: {exc}") from None


def _track_width_m(navbot_node: str) -> float:
    """The firmware's track width as navbot uses it: its parameter, else its config default
    (the simulator simulates navbot's robot, so it reads navbot's own defaults)."""
    from navbot.config import load_defaults

    return float(rospy.get_param(navbot_node + "/track_width_m", load_defaults()["track_width_m"]))


class FollowSim:
    def __init__(self, cfg: sim_config.SimConfig) -> None:
        self.cfg = cfg
        self.scenario = scenarios.get(cfg.scenario)
        self.cast = load_cast(cfg.people_path)
        missing = [a.name for a in self.scenario.actors if a.name not in self.cast]
        if missing:
            raise SceneError(f"{cfg.people_path} has no {missing[0]!r}")
        self.camera = _load_camera(cfg.people_path)
        background = cv2.imread(str(cfg.background_path), cv2.IMREAD_COLOR)
        if background is None:
            raise SceneError(f"cannot read the background {cfg.background_path}")
        if cfg.background_blur_px > 0:
            background = cv2.GaussianBlur(background, (0, 0), cfg.background_blur_px)
        self.renderer = SceneRenderer(
            background, self.camera, brightness_jitter=cfg.brightness_jitter, seed=cfg.seed
        )
        self.panorama = Panorama(background, self.camera) if cfg.pan_background else None
        self.robot = WheelRobot(_track_width_m(cfg.navbot_node))
        self.anchors = Anchors()  # where robot-anchored people walk (Actor.anchor_s)
        self._from_behind: dict[int, bool] = {}  # actor id -> seen from behind (bounded: cast)
        self._backs: dict[str, Cutout] = {}
        self._lock = threading.Lock()
        # Bounded by the run: at most duration x rate frames (duration_s <= MAX_DURATION_S).
        limit = int((cfg.duration_s + cfg.startup_timeout_s) * cfg.camera_rate_hz) + 100
        self._states: OrderedDict[int, dict] = OrderedDict()
        self._node_people: OrderedDict[int, dict] = OrderedDict()
        self._limit = limit
        self.truth: list[TruthFrame] = []
        self.late_frames = 0
        self.frame_index = 0

        self.image_pub = rospy.Publisher(cfg.image_topic, CompressedImage, queue_size=1)
        self.robot_pub = rospy.Publisher("/sim/robot_pose", PoseStamped, queue_size=10)
        self.people_pub = rospy.Publisher("/sim/people", PoseArray, queue_size=10)
        self.info_pub = rospy.Publisher("/sim/people_info", SimPeople, queue_size=10)
        self.run_pub = rospy.Publisher("/sim/info", SimRun, queue_size=1, latch=True)
        rospy.Subscriber(cfg.wheel_topic, Vector3Stamped, self._on_wheels, queue_size=20)
        rospy.Subscriber(
            cfg.follow_node + "/target_state",
            TargetState,
            self._keep(self._states, state_dict),
            queue_size=50,
        )
        # Subscribing also makes the follower publish ~people (it does only when listened to).
        rospy.Subscriber(
            cfg.follow_node + "/people",
            People,
            self._keep(self._node_people, people_dict),
            queue_size=50,
        )

    # --- callbacks: store only ---------------------------------------------------------
    def _on_wheels(self, msg: Vector3Stamped) -> None:
        # Arrival time, on the same clock as the render stamps; the device's own stamps
        # (a clock synced to this one only every few seconds) say how long the wheels turned.
        with self._lock:
            self.robot.on_wheels(
                rospy.get_time(), msg.vector.x, msg.vector.y, msg.header.stamp.to_sec()
            )

    def _keep(self, store: OrderedDict, as_dict: Callable[[object], dict]):  # noqa: ANN202
        def callback(msg: object) -> None:
            data = as_dict(msg)
            stamp_ns = data["stamp_ns"]
            with self._lock:
                store[stamp_ns] = data
                while len(store) > self._limit:
                    store.popitem(last=False)

        return callback

    # --- the camera ----------------------------------------------------------------------
    def _looks(self, state, pose) -> Cutout:  # noqa: ANN001 - PersonState, Pose2D
        """Front or back cut-out: from behind while walking away from the camera (and
        after, standing, until they walk toward it again)."""
        name = state.actor.name
        if self.cfg.back_views and state.speed_mps > BACK_MIN_SPEED_MPS:
            ray_x, ray_y = state.x_m - pose.x_m, state.y_m - pose.y_m
            ray = math.hypot(ray_x, ray_y) or 1.0
            away = (state.vx_mps * ray_x + state.vy_mps * ray_y) / (ray * state.speed_mps)
            if abs(away) >= BACK_MIN_COSINE:
                self._from_behind[state.actor.id] = away > 0
        if not self._from_behind.get(state.actor.id, False):
            return self.cast[name]
        if name not in self._backs:
            self._backs[name] = self.cast[name].back_view()
        return self._backs[name]

    def render(self, t_s: float, stamp: rospy.Time, record: bool) -> None:
        """Render, publish and (if ``record``) keep the frame of scenario time ``t_s``."""
        with self._lock:
            pose = self.robot.pose_at(stamp.to_sec())
        states = people_at(self.scenario.actors, pose, t_s, self.anchors)
        drawn = [s for s in states if drawable(s.rel, self.camera)]
        scene = [
            Person(
                self._looks(s, pose),
                s.rel.lateral_m,
                s.rel.forward_m,
                s.actor.id,
                s.actor.target,
            )
            for s in drawn
        ]
        self.frame_index += 1
        backdrop = self.panorama.view(pose) if self.panorama is not None else None
        image, truths = self.renderer.render(scene, self.frame_index, backdrop)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.cfg.jpeg_quality])
        if not ok:
            raise SceneError("JPEG encoding failed")
        msg = CompressedImage(format="jpeg", data=jpeg.tobytes())
        msg.header.stamp = stamp
        msg.header.frame_id = "camera"
        self.image_pub.publish(msg)  # first: the follower's latency starts here

        by_id = {t.id: t for t in truths}
        samples = []
        for s in states:
            t = by_id.get(s.actor.id)
            box = t.box_tlwh if t is not None else None
            samples.append(
                PersonSample(
                    s.actor.id,
                    s.actor.name,
                    s.actor.target,
                    s.x_m,
                    s.y_m,
                    box,
                    t.visible if t is not None else 0.0,
                )
            )
        if record:  # the opening scene is not part of the run: no truth for it
            self._publish_truth(stamp, t_s, pose, samples, states)
            self.truth.append(TruthFrame(stamp.to_nsec() * 1e-9, pose, tuple(samples)))

    def _publish_truth(self, stamp, t_s, pose, samples, states) -> None:  # noqa: ANN001
        rp = PoseStamped()
        rp.header.stamp, rp.header.frame_id = stamp, WORLD_FRAME
        rp.pose.position.x, rp.pose.position.y = pose.x_m, pose.y_m
        rp.pose.orientation.z, rp.pose.orientation.w = _quaternion_z(pose.yaw_rad)
        self.robot_pub.publish(rp)
        pa = PoseArray()
        pa.header.stamp, pa.header.frame_id = stamp, WORLD_FRAME
        for s in states:
            p = Pose()
            p.position.x, p.position.y = s.x_m, s.y_m
            heading = math.atan2(s.vy_mps, s.vx_mps) if s.speed_mps > 0 else 0.0
            p.orientation.z, p.orientation.w = _quaternion_z(heading)
            pa.poses.append(p)
        self.people_pub.publish(pa)
        info = SimPeople(t_s=t_s)
        info.header.stamp, info.header.frame_id = stamp, WORLD_FRAME
        for p, s in zip(samples, states, strict=True):
            info.people.append(
                SimPerson(
                    id=p.id,
                    name=p.name,
                    target=p.target,
                    has_box=p.box_tlwh is not None,
                    box_tlwh=list(p.box_tlwh) if p.box_tlwh else [0.0] * 4,
                    visible=p.visible,
                    in_view=in_view(s.rel, self.camera),
                )
            )
        self.info_pub.publish(info)

    # --- the run ---------------------------------------------------------------------------
    def wait_for_chain(self) -> str | None:
        """Show the opening scene until wheel speeds and the follower's answers flow;
        None when they do, else what is missing."""
        deadline = time.monotonic() + self.cfg.startup_timeout_s
        while not rospy.is_shutdown() and time.monotonic() < deadline:
            self.render(0.0, rospy.Time.now(), record=False)
            with self._lock:
                wheels, answers = self.robot.samples, len(self._states)
            if wheels > 0 and answers > 0:
                return None
            time.sleep(STARTUP_FRAME_PERIOD_S)
        with self._lock:
            wheels, answers = self.robot.samples, len(self._states)
        missing = []
        if wheels == 0:
            missing.append(f"no wheel speeds on {self.cfg.wheel_topic} (is navbot running?)")
        if answers == 0:
            missing.append(f"no {self.cfg.follow_node}/target_state (is the follower running?)")
        return "; ".join(missing) or "shut down"

    def run_info(self) -> SimRun:
        """/sim/info: what this run is (sim.metrics.run_dict reads it back as a dict)."""
        defaults = follower_params.defaults()
        node = self.cfg.follow_node
        cam = self.camera
        return SimRun(
            scenario=self.scenario.name,
            description=self.scenario.description,
            controller=str(rospy.get_param(node + "/controller", defaults["controller"])),
            follow_distance_m=float(
                rospy.get_param(node + "/follow_distance_m", defaults["follow_distance_m"])
            ),
            focal_length_px=cam.focal_length_px,
            width_px=cam.width_px,
            height_px=cam.height_px,
            camera_height_m=cam.height_m,
            camera_rate_hz=self.cfg.camera_rate_hz,
            duration_s=self.cfg.duration_s,
            track_width_m=self.robot.track_width_m,
            target_id=self.scenario.target.id,
        )

    def run(self) -> dict:
        """The scenario in real time; returns the metrics dict."""
        msg = self.run_info()
        self.run_pub.publish(msg)
        info = run_dict(msg)  # the same description a recording of the run gives
        period = 1.0 / self.cfg.camera_rate_hz
        t0 = rospy.get_time()
        k = 0
        while not rospy.is_shutdown():
            due = t0 + k * period
            wait = due - rospy.get_time()
            if wait > 0:
                time.sleep(wait)
            now = rospy.Time.now()
            t_s = now.to_sec() - t0
            if t_s > self.cfg.duration_s:
                break
            self.render(t_s, now, record=True)
            k += 1
            behind = rospy.get_time() - (t0 + k * period)
            if behind > period:  # a slow frame: skip ahead rather than burst to catch up
                skipped = int(behind / period)
                self.late_frames += skipped
                k += skipped
        return self.score(info)

    def score(self, info: dict) -> dict:
        with self._lock:
            states = dict(self._states)
            people = dict(self._node_people)
        nodes: list[NodeFrame] = [node_frame(s, people.get(ns)) for ns, s in sorted(states.items())]
        m = compute(
            self.truth,
            nodes,
            info["follow_distance_m"],
            self.camera,
            info["scenario"],
            info["controller"],
        )
        out = m.to_dict()
        out["late_frames"] = self.late_frames
        tag = self.cfg.tag or f"{info['scenario']}_{info['controller']}"
        folder = self.cfg.output_path
        folder.mkdir(parents=True, exist_ok=True)
        if self.cfg.plot:
            out["plot"] = str(plot_run(self.truth, m, self.camera, folder / f"{tag}.png", nodes))
        (folder / f"{tag}.json").write_text(json.dumps(out, indent=1) + "\n")
        return out


def read_config() -> sim_config.SimConfig:
    """Private parameters over the sim's defaults, checked (ConfigError names a bad one)."""
    return sim_config.resolve(private_params())


def main() -> int:
    rospy.init_node(NODE_NAME)
    try:
        cfg = read_config()
        sim = FollowSim(cfg)
    except (sim_config.ConfigError, SceneError, WorldError, OSError, KeyError) as exc:
        rospy.logfatal("follow_sim: %s", exc)
        return 2
    rospy.loginfo(
        "follow_sim: parameters %s",
        ", ".join(f"{k}={getattr(cfg, k)!r}" for k in cfg.__dataclass_fields__),
    )
    missing = sim.wait_for_chain()
    if missing:
        rospy.logfatal(
            "follow_sim: the loop is not closed after %.0f s: %s", cfg.startup_timeout_s, missing
        )
        return 1
    rospy.loginfo(
        "follow_sim: loop closed (wheel speeds and follower answers); %s for %.1f s",
        cfg.scenario,
        cfg.duration_s,
    )
    try:
        out = sim.run()
    except MetricsError as exc:
        rospy.logfatal("follow_sim: no metrics: %s", exc)
        return 1
    print(json.dumps(out), flush=True)
    time.sleep(LATCH_GRACE_S)
    return 0

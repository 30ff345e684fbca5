"""The whole chain on rendered scenes (scene.py), with a stand-in detector that returns
the true boxes, so these tests are about tracking and control, not about YOLO."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from person_following.control.proportional import ProportionalConfig, ProportionalController
from person_following.control.regions import RegionController
from person_following.control.safety import SafetyConfig
from person_following.detection import Detection
from person_following.pipeline import Pipeline, TrackingConfig
from person_following.ranging.distance import Calibration
from person_following.ranging.ground import GroundCamera
from person_following.sim.scene import Camera, Cutout, Person, SceneRenderer
from person_following.tracking.target import TargetConfig

BAGS = Path(__file__).resolve().parents[2] / "bags"
CAMERA = Camera(focal_length_px=450.0, height_m=1.4)
CAL = Calibration(focal_length_px=450.0, person_width_m=0.5)
FPS = 15.0


class SureDetector:
    """TruthDetector, but sure of anyone a third visible (someone near, cut by the image's
    bottom, whom a real detector may still be sure of)."""

    def __init__(self) -> None:
        self.truth = []

    def detect(self, frame_bgr: np.ndarray) -> list[Detection]:
        out = [
            Detection(tuple(t.box_tlwh), 0.9)
            for t in self.truth
            if t.box_tlwh is not None and t.visible >= 0.3
        ]
        return sorted(out, key=lambda d: -d.box_tlwh[2])


class TruthDetector:
    """Returns what the scene says is there: sure boxes when mostly visible, low-score
    boxes when partly hidden (as YOLO does), nothing when mostly hidden."""

    def __init__(self) -> None:
        self.truth = []

    def detect(self, frame_bgr: np.ndarray) -> list[Detection]:
        out = []
        for t in self.truth:
            if t.box_tlwh is None or t.visible < 0.3:
                continue
            out.append(Detection(tuple(t.box_tlwh), 0.9 if t.visible > 0.7 else 0.3))
        return sorted(out, key=lambda d: -d.score)


@pytest.fixture(scope="module")
def scene():
    bg = cv2.imread(str(BAGS / "backgrounds" / "street.jpg"))
    cast = {
        n: Cutout.load(BAGS / "people" / f"{n}.png", 1.65, 0.5, n)
        for n in ("woman_blue", "woman_red", "man_grey")
    }
    return SceneRenderer(bg, CAMERA, seed=1), cast


def run(
    scene,
    people_per_frame,
    controller=None,
    tracking=None,
    select_at=None,
    safety=None,
    calibration=CAL,
    detector=None,
):
    renderer, cast = scene
    det = detector or TruthDetector()
    pipe = Pipeline(
        det,
        calibration,
        controller or ProportionalController(),
        tracking or TrackingConfig(),
        regions=RegionController(),
        safety=safety,
    )
    results = []
    for k, people in enumerate(people_per_frame):
        frame, det.truth = renderer.render(
            [Person(cast[n], y, d, pid, pid == 1) for n, y, d, pid in people], k
        )
        results.append((pipe.process(frame, k / FPS), det.truth))
    return pipe, results


def followed_gt_id(result, truth) -> int | None:
    if result.target is None:
        return None
    box = result.target.detection.box_tlwh
    return next(t.id for t in truth if t.box_tlwh is not None and tuple(t.box_tlwh) == box)


def test_a_crossing_in_front_keeps_the_target_and_its_id(scene):
    frames = []
    for k in range(100):
        other_y = 2.0 - 4.0 * max(0, k - 20) / 70  # walks right to left in front
        frames.append([("woman_blue", 0.0, 2.5, 1), ("woman_red", other_y, 1.6, 2)])
    _, results = run(scene, frames)
    followed = [followed_gt_id(r, t) for r, t in results]
    assert 2 not in followed  # never the other person
    ids = {r.target_id for r, _ in results if r.target is not None}
    assert len(ids) == 1  # one identity throughout
    assert followed[-1] == 1
    # While hidden the robot waits: every frame without the target is a zero command.
    assert all(r.command.is_stop for r, _ in results if r.target is None)


def test_the_stage_timings_include_track(scene):
    _, results = run(scene, [[("woman_blue", 0.0, 2.5, 1)]] * 3)
    assert set(results[-1][0].stage_ms) == {"detect", "track", "control"}


def test_lost_stop_at_once_then_a_bounded_slow_turn_then_stopped(scene):
    frames = [[("woman_blue", 0.0, 3.0, 1)]] * 40
    # She walks out to the left (lateral +) within half a second, and stays out.
    frames += [[("woman_blue", 0.2 + 0.25 * k, 3.0, 1)] for k in range(8)]
    frames += [[] for _ in range(100)]
    _, results = run(scene, frames)
    moving = [r.command for r, _ in results[:40]]
    assert moving[-1].linear_mps > 0.2  # following at speed
    gone = next(i for i, (r, _) in enumerate(results) if r.target is None and i > 40)
    assert results[gone][0].command.is_stop  # the first frame without her: zero, no ramp
    after = [r for r, _ in results[gone:]]
    searching = [r for r in after if r.target_state == "searching"]
    assert searching and all(r.command.linear_mps == 0.0 for r in after)
    turns = [r.command.angular_rps for r in searching if r.command.angular_rps]
    assert turns and all(w > 0 for w in turns)  # left, where she went
    assert max(turns) <= TrackingConfig().search.turn_rps + 1e-9
    assert after[-1].target_state == "lost" and after[-1].command.is_stop


def test_a_distractor_in_the_middle_is_not_followed_once_the_target_is_selected(scene):
    frames = [[("woman_blue", 0.85, 2.0, 1), ("woman_red", 0.0, 1.8, 2)]] * 60
    pipe, results = run(scene, frames[:3])
    target_track = next(p.track_id for p in results[-1][0].people if p.region == "left")
    pipe.select(target_track)
    renderer, cast = scene
    det = pipe.detector
    for k, people in enumerate(frames[3:], start=3):
        frame, det.truth = renderer.render(
            [Person(cast[n], y, d, pid, pid == 1) for n, y, d, pid in people], k
        )
        result = pipe.process(frame, k / FPS)
        assert result.target is not None and result.target.track_id == target_track
        assert result.command.angular_rps > 0  # turning left, toward her


def test_auto_lock_would_take_the_middle_person(scene):
    # The documented default: without ~select the person in the middle is locked.
    frames = [[("woman_blue", 0.85, 2.0, 1), ("woman_red", 0.0, 1.8, 2)]] * 25
    _, results = run(scene, frames)
    assert followed_gt_id(*results[-1]) == 2


def test_release_stops_at_once_and_auto_lock_starts_over(scene):
    frames = [[("woman_blue", 0.0, 3.0, 1)]] * 30
    pipe, results = run(scene, frames)
    assert results[-1][0].command.linear_mps > 0
    pipe.release()
    renderer, cast = scene
    frame, pipe.detector.truth = renderer.render([Person(cast["woman_blue"], 0.0, 3.0, 1)])
    result = pipe.process(frame, 31 / FPS)
    assert result.target_state == "idle" and result.command.is_stop


def test_region_controller_mode_gives_table_1_commands(scene):
    frames = [[("woman_blue", 0.0, 2.5, 1)]] * 20
    _, results = run(scene, frames, controller=RegionController())
    cmd = results[-1][0].command
    assert (cmd.label, cmd.linear_mps, cmd.angular_rps) == ("forward", 0.3, 0.0)


def test_lock_time_zero_locks_on_the_first_frame(scene):
    tracking = TrackingConfig(target=TargetConfig(lock_time_s=0.0))
    _, results = run(scene, [[("woman_blue", 0.0, 2.5, 1)]] * 3, tracking=tracking)
    # A new track is tentative on its first frame; confirmed (and locked) on the second.
    assert results[1][0].target_state == "locked"


def test_without_tracking_the_paper_follows_the_widest_box(scene):
    renderer, cast = scene
    det = TruthDetector()
    frame, det.truth = renderer.render(
        [Person(cast["woman_blue"], 0.8, 3.0, 1), Person(cast["woman_red"], -0.5, 1.8, 2)]
    )
    result = Pipeline(det, CAL, RegionController()).process(frame)
    assert result.target is result.people[0]
    assert result.target.detection.box_tlwh == tuple(det.truth[1].box_tlwh)
    assert result.state == "following" and "track" in result.stage_ms


def test_the_robots_measured_speed_tells_a_walker_from_a_standing_person(scene):
    """The same frames (she stays 2 m ahead) mean she walks at the robot's speed when it
    drives, and stands when it does not: the feed-forward then differs by that speed."""
    renderer, cast = scene
    speeds = {}
    for robot_mps in (0.0, 0.4):
        det = TruthDetector()
        ctrl = ProportionalController(ProportionalConfig(focal_length_px=450.0, max_linear_mps=1.0))
        pipe = Pipeline(det, CAL, ctrl, TrackingConfig())
        for k in range(45):
            frame, det.truth = renderer.render([Person(cast["woman_blue"], 0.0, 2.0, 1, True)], k)
            result = pipe.process(frame, k / FPS, robot_speed_mps=robot_mps)
        speeds[robot_mps] = (pipe.distance.speed_mps, result.command.linear_mps)
    assert speeds[0.0][0] == pytest.approx(0.0, abs=0.05)
    assert speeds[0.4][0] == pytest.approx(0.4, abs=0.05)
    assert speeds[0.4][1] == pytest.approx(speeds[0.0][1] + 0.4, abs=0.05)


@pytest.mark.parametrize("controller", [ProportionalController(), RegionController()])
def test_someone_stepping_in_front_stops_either_controller_and_it_resumes(scene, controller):
    """Everyone is an obstacle: the target 3 m ahead, then someone else stands 0.75 m in
    front of the robot, inside its path, then walks off. Whatever the controller wants,
    the robot does not drive at them, and drives on after her once they are gone."""
    target = ("woman_blue", -0.3, 3.0, 1)
    frames = [[target]] * 30
    frames += [[target, ("man_grey", 0.15, 0.75, 3)]] * 20
    frames += [[target]] * 20
    _, results = run(scene, frames, controller=controller)
    before, blocked, after = results[:30], results[32:50], results[55:]
    assert before[-1][0].command.linear_mps > 0.2
    assert all(r.command.linear_mps == 0.0 and r.command.safety == "stop" for r, _ in blocked)
    assert all(followed_gt_id(r, t) in (1, None) for r, t in blocked)  # never him
    assert after[-1][0].command.linear_mps > 0.2 and not after[-1][0].command.safety


@pytest.mark.parametrize("controller", [ProportionalController(), RegionController()])
def test_someone_inside_personal_space_makes_either_controller_back_away(scene, controller):
    """man_grey stands 0.68 m in front of the robot, inside its path, while it follows.
    Surely detected, he makes it back away (these frames do not move it, so throughout),
    and once he is out of view it still does not drive at where he stood (a person seen
    standing that near is remembered: the camera cannot see them nearer). A low-score box
    of him, as TruthDetector gives one cut by the image's bottom, only stops it (backing
    moves it blind, so noise must not), and it drives on once he is gone."""
    target = ("woman_blue", -0.3, 3.0, 1)
    frames = [[target]] * 30
    frames += [[target, ("man_grey", 0.1, 0.68, 3)]] * 20
    frames += [[target]] * 20
    _, unsure = run(scene, frames, controller=controller)
    assert all(r.command.linear_mps == 0.0 for r, _ in unsure[32:50])
    assert unsure[-1][0].command.linear_mps > 0.2 and not unsure[-1][0].command.safety
    _, sure = run(scene, frames, controller=controller, detector=SureDetector())
    give_way = SafetyConfig().give_way_mps
    assert all(
        (r.command.linear_mps, r.command.angular_rps, r.command.safety) == (-give_way, 0.0, "back")
        for r, _ in sure[32:50]
    )
    assert all(r.command.linear_mps <= 0.0 for r, _ in sure[50:])


@pytest.mark.parametrize(("ratio", "stops"), [(0.75, True), (1.0, False)])
def test_someone_else_is_ranged_as_a_narrower_person_the_safe_side(scene, ratio, stops):
    """Eq. 5 has the target's calibrated width; anyone else may be narrower (a child) and
    would read farther than they are. man_grey, as wide as the calibration, stands 1.25 m
    ahead in the path: read as he is, the robot drives on at him, slowed to 0.3 m/s; read
    as a person 0.75 times as wide (the default), 0.94 m: it stops."""
    target = ("woman_blue", -0.3, 3.0, 1)
    frames = [[target]] * 30 + [[target, ("man_grey", 0.1, 1.25, 3)]] * 15
    _, results = run(scene, frames, safety=SafetyConfig(others_width_ratio=ratio))
    blocked = [r.command for r, _ in results[35:]]
    assert all(c.safety == "stop" and c.linear_mps == 0.0 for c in blocked) == stops
    assert all(c.safety == "slow" and c.linear_mps > 0.2 for c in blocked) == (not stops)
    assert results[-1][0].target is not None and results[-1][0].target.distance_m > 2.5


def test_others_are_ranged_by_their_own_width_once_their_feet_were_seen(scene):
    """With the camera's height known (ground plane), man_grey walking in from 4.5 m is
    ranged by his feet, then, near, by the width learned from them (no narrower-person
    ratio: his own width); appearing at 2 m, feet never seen, he is still ranged by the
    calibration's width, which the safety check takes as a narrower person's."""
    ground_cal = Calibration(
        focal_length_px=450.0, person_width_m=0.5, ground=GroundCamera(450.0, 240.0, 1.4)
    )
    target = ("woman_blue", -0.3, 3.0, 1)
    walk_in = [[target, ("man_grey", 0.6, 4.5 - 3.25 * k / 30, 3)] for k in range(31)]
    frames = [[target]] * 20 + walk_in + [[target, ("man_grey", 0.6, 1.25, 3)]] * 5
    _, results = run(scene, frames, calibration=ground_cal)
    him = [next(p for p in r.people if p is not r.target) for r, _ in results[21:]]
    assert {p.range_cue for p in him[:10]} == {"ground"}
    assert him[-1].range_cue == "learned_width"
    assert him[-1].distance_m == pytest.approx(1.25, rel=0.05)
    _, appeared = run(
        scene, [[target]] * 20 + [[target, ("man_grey", 0.6, 2.0, 3)]] * 12, calibration=ground_cal
    )
    stranger = next(p for p in appeared[-1][0].people if p is not appeared[-1][0].target)
    assert stranger.range_cue == "calibration_width"


def test_the_target_half_out_of_view_is_not_read_farther_in_a_real_bag():
    """reenter.bag: the node's own pipeline and detector; where her box touches the image's
    side, Eq. 5 alone puts her far beyond her true distance, the node does not."""
    from person_following import params
    from person_following.boxes import iou_tlwh
    from person_following.detection import make_detector
    from person_following.io.bagio import read_frames

    p = params.resolve({})
    pipe = params.pipeline(p, make_detector(params.detector_config(p)), params.calibration(p))
    rows = []  # (true, Eq. 5, node) distance of side-cut views of her
    bag = Path(__file__).resolve().parents[2] / "bags" / "reenter.bag"
    for frame in read_frames(bag):
        result = pipe.process(frame.frame_bgr, frame.stamp_ns / 1e9)
        her = [q for q in frame.truth["people"] if q["target"] and q.get("box_tlwh")]
        if result.target is None or not her:
            continue
        x, _, w, _ = box = result.target.detection.box_tlwh
        if iou_tlwh(box, her[0]["box_tlwh"]) >= 0.3 and (x <= 4 or x + w >= 636):
            rows.append(
                (her[0]["distance_m"], pipe.calibration.distance_m(w), result.target.distance_m)
            )
    print("side-cut views (true, Eq. 5, node) m:", [tuple(round(v, 2) for v in r) for r in rows])
    assert rows
    assert max(eq5 / true for true, eq5, _ in rows) > 1.3  # what the paper's Eq. 5 says
    # ... and the node errs near (the low-pass alone, without the head-row bound, read
    # 2.57 and 2.53 m here for 2.5 m).
    assert all(node <= true for true, _, node in rows)


def test_with_pose_width_the_node_takes_the_arms_out_of_a_real_persons_width():
    """The cameraman's hands on his camera widen his box (tests/data/closerange): with
    ~pose_width the selected target's width comes from his keypoints, so Eq. 5 reads him
    farther than the widened box says, and never nearer."""
    from person_following import params
    from person_following.detection import make_detector

    photo = cv2.imread(str(Path(__file__).resolve().parents[1] / "data/closerange/cameraman.jpg"))
    frame = cv2.resize(photo, (640, 480))
    distances = {}
    for pose in (False, True):
        # The box against the keypoints (the silhouette, the default, is its own test).
        p = params.resolve(
            {"pose_width": pose, "pose_every_n_frames": 1, "silhouette_width": "false"}
        )
        pipe = params.pipeline(p, make_detector(params.detector_config(p)), params.calibration(p))
        assert (pipe.target_width is not None) == pose
        for k in range(4):
            result = pipe.process(frame, k / 15.0)
        pipe.select(result.people[0].track_id)
        for k in range(4, 12):
            result = pipe.process(frame, k / 15.0)
        assert result.target is not None
        distances[pose] = result.target.distance_m
    print(
        "cameraman: box", round(distances[False], 2), "m, with keypoints", round(distances[True], 2)
    )
    assert distances[True] > 1.05 * distances[False]
    assert distances[True] < 1.5 * distances[False]  # bounded: posewidth never below 0.7 x box


@pytest.mark.parametrize("controller", [ProportionalController(), RegionController()])
def test_someone_who_hides_the_target_inside_personal_space_is_given_way(scene, controller):
    """occlusion: man_grey stands 0.68 m in front of the robot, square in front of the
    target, so she is unseen for 3 s and the target goes occluded, then searching. The
    robot still has a target, so it backs away from him all along, in either controller
    (it used to stop with him inside personal space once the target was searched for)."""
    target = ("woman_blue", 0.1, 3.0, 1)
    frames = [[target]] * 30 + [[("man_grey", 0.1, 0.68, 3)]] * 45
    _, results = run(scene, frames, controller=controller, detector=SureDetector())
    hidden = [r for r, _ in results[33:]]
    assert {r.target_state for r in hidden} >= {"occluded", "searching"}
    give_way = SafetyConfig().give_way_mps
    assert all(
        (r.command.linear_mps, r.command.angular_rps, r.command.safety) == (-give_way, 0.0, "back")
        for r in hidden
    )

"""follow_sim's scenarios: who walks, where, and how fast; and its parameters."""

from __future__ import annotations

import pytest
import yaml
from person_following.sim import config, scenarios, world
from person_following.sim.scene import DEFAULT_FOCAL_LENGTH_PX
from person_following.sim.world import Anchors, Pose2D, people_at

STEP_S = 0.05
CI_MAX_S = 30.0  # a CI scenario runs in real time, each within 30 s


def speeds(walk, duration_s: float) -> list[float]:
    return [walk.speed(k * STEP_S) for k in range(round(duration_s / STEP_S))]


@pytest.mark.parametrize("name", list(scenarios.SCENARIOS))
def test_every_scenario_starts_with_the_target_standing_in_front(name: str) -> None:
    s = scenarios.get(name)
    assert [a.name for a in s.actors if a.target] == ["woman_blue"]
    x, y = s.target.walk.position(0.0)
    assert (x, y) == (scenarios.START_DISTANCE_M, 0.0)
    assert all(v == 0.0 for v in speeds(s.target.walk, scenarios.SETTLE_S - STEP_S))
    assert s.duration_s <= CI_MAX_S
    assert s.target.walk.end_s < s.duration_s  # she finishes within the run
    assert len({a.id for a in s.actors}) == len(s.actors)


@pytest.mark.parametrize("name", list(scenarios.SCENARIOS))
def test_people_walk_at_indoor_speeds(name: str) -> None:
    s = scenarios.get(name)
    for a in s.actors:
        moving = [v for v in speeds(a.walk, s.duration_s) if v > 0]
        assert all(
            scenarios.MIN_WALK_SPEED_MPS - 1e-6 <= v <= scenarios.MAX_WALK_SPEED_MPS + 1e-6
            for v in moving
        ), (a.name, min(moving, default=0), max(moving, default=0))
    assert speeds(s.target.walk, s.duration_s).count(0.0) < len(speeds(s.target.walk, s.duration_s))


def test_the_cast_exists_and_crowds_have_the_distractors() -> None:
    cast = yaml.safe_load(config.DEFAULT_PEOPLE_YAML.read_text())["people"]
    for name in scenarios.SCENARIOS:
        s = scenarios.get(name)
        assert {a.name for a in s.actors} <= set(cast)
        if s.crowd:
            assert 2 <= len(s.actors) <= 3
            assert {a.name for a in s.actors if not a.target} <= {"man_grey", "woman_red"}
        else:
            assert len(s.actors) == 1


def test_walks_have_their_shapes() -> None:
    t = scenarios.get("turn").target.walk
    assert t.position(t.end_s)[1] > 3.0  # turned left and walked on
    z = scenarios.get("zig_zag").target.walk
    lateral = [z.position(k * STEP_S)[1] for k in range(500)]
    assert max(lateral) == pytest.approx(0.7, abs=0.01)
    assert min(lateral) == pytest.approx(-0.7, abs=0.01)
    g = scenarios.get("stop_and_go").target.walk
    pauses = [g.speed(k * STEP_S) == 0 for k in range(round(g.end_s / STEP_S))]
    # settle, then walk / stop / walk / stop / walk: three separate walking stretches.
    starts = sum(1 for a, b in zip(pauses, pauses[1:], strict=False) if a and not b)
    assert starts == 3


@pytest.mark.parametrize("behind_m", [1.5, 1.0])  # the proportional robot, the region one
def test_the_occluder_stands_square_between_robot_and_target_at_personal_space(behind_m) -> None:
    """woman_red's line is placed from the robot's x when she sets off (anchor_s): square
    in front of it at 0.8 m, and in front of the target, however near it follows."""
    s = scenarios.get("occlusion")
    occluder = next(a for a in s.actors if a.name == "woman_red")
    assert occluder.anchor_s is not None
    anchors = Anchors()
    for k in range(round(14.0 / STEP_S)):
        t = k * STEP_S
        robot = Pose2D(s.target.walk.position(t)[0] - behind_m, 0.0, 0.0)
        states = {p.actor.name: p for p in people_at(s.actors, robot, t, anchors)}
        o, g = states["woman_red"].rel, states["woman_blue"].rel
        if 12.2 <= t <= 13.8:
            assert o.lateral_m == pytest.approx(0.0)
            assert o.forward_m == pytest.approx(0.8, abs=0.01) and o.forward_m < g.forward_m
        assert o.range_m >= 0.8 - 1e-9


@pytest.mark.parametrize("starts_s", [9.0, 10.5, 11.25, 11.45])
def test_the_occluder_waits_while_a_robot_catches_up_and_stands_in_front_of_it(
    starts_s,
) -> None:
    """A robot stopped by a fault 0.6 m short of its place drives on to it at 0.4 m/s from
    ``starts_s`` (in the soak a restarted follower did from 11.25 s, as she stepped in),
    before her line is fixed: she walks in only while it stands, stays out of the image
    while her line may move, and stops 0.8 m in front of it, never nearer. (A robot that
    drives on once she is in view must stop for her: the safety check's part.)"""
    s = scenarios.get("occlusion")
    occluder = next(a for a in s.actors if a.name == "woman_red")
    assert occluder.hold_s is not None and occluder.anchor_s is not None
    anchors = Anchors()
    half_view = 320.0 / DEFAULT_FOCAL_LENGTH_PX  # tan of half the camera's field of view
    stood = []
    for k in range(round(22.0 / STEP_S)):
        t = k * STEP_S
        lag_m = max(0.0, 0.6 - 0.4 * max(0.0, t - starts_s))
        robot = Pose2D(s.target.walk.position(t)[0] - 1.5 - lag_m, 0.0, 0.0)
        o = {p.actor.name: p for p in people_at(s.actors, robot, t, anchors)}["woman_red"].rel
        assert o.range_m >= 0.8 - 1e-9, t
        if abs(o.lateral_m) < 1e-6:
            stood.append(o.forward_m)
        elif not stood:  # walking in: out of the image until her line is fixed
            assert abs(o.lateral_m) > half_view * o.forward_m or t >= starts_s + 1.5, t
    assert len(stood) * STEP_S >= 1.9  # she stood square in front of it for her 2 s
    assert all(f == pytest.approx(0.8, abs=0.01) for f in stood)


def test_a_held_walk_goes_on_after_at_most_max_hold_s() -> None:
    """A robot that never stands (a bang-bang controller hunting) does not hold her forever."""
    s = scenarios.get("occlusion")
    anchors = Anchors()
    arrived = None
    for k in range(round(25.0 / STEP_S)):
        t = k * STEP_S
        robot = Pose2D(0.3 * t, 0.0, 0.0)  # always driving
        o = {p.actor.name: p for p in people_at(s.actors, robot, t, anchors)}["woman_red"]
        if arrived is None and abs(o.y_m) < 1e-6:
            arrived = t
    # She walks in 10-12.2 s, held 6 s on the way.
    assert arrived == pytest.approx(12.2 + world.MAX_HOLD_S, abs=0.11)


def test_the_crossing_distractor_crosses_between_robot_and_target_ahead_of_the_robot() -> None:
    """woman_red's line is placed from the robot's x when she sets off (anchor_s): in
    front of a robot that drove on behind the target, at more than personal space, and
    still short of the target."""
    s = scenarios.get("crossing")
    red = next(a for a in s.actors if a.name == "woman_red")
    assert red.anchor_s is not None
    anchors = Anchors()
    follow_s = s.target.walk.position  # a robot 1.5 m behind her, along x
    for k in range(round(s.duration_s / STEP_S)):
        t = k * STEP_S
        robot = Pose2D(follow_s(t)[0] - scenarios.START_DISTANCE_M, 0.0, 0.0)
        states = {p.actor.name: p for p in people_at(s.actors, robot, t, anchors)}
        r, g = states["woman_red"].rel, states["woman_blue"].rel
        if abs(r.lateral_m) < 0.05:  # on the robot's axis
            assert 0.8 < r.forward_m < g.forward_m - 0.3, (t, r, g)
        assert r.range_m > 0.8


def test_unknown_scenario_names_the_known_ones() -> None:
    with pytest.raises(KeyError, match="straight_away"):
        scenarios.get("moonwalk")


def test_parameters_default_and_validate() -> None:
    cfg = config.resolve({})
    assert cfg.scenario == "straight_away"
    assert cfg.duration_s == scenarios.get("straight_away").duration_s  # 0 = its own
    assert cfg.people_path == config.DEFAULT_PEOPLE_YAML and cfg.people_path.is_file()
    assert cfg.background_path.is_file()
    assert config.resolve({"scenario": "turn", "duration_s": 12}).duration_s == 12.0
    for bad, name in (
        ({"scenario": "moonwalk"}, "~scenario"),
        ({"camera_rate_hz": 60}, "~camera_rate_hz"),
        ({"duration_s": -1}, "~duration_s"),
        ({"duration_s": "long"}, "~duration_s"),
        ({"jpeg_quality": 7.5}, "~jpeg_quality"),
        ({"plot": "yes"}, "~plot"),
        ({"people_yaml": "/nonexistent.yaml"}, "~people_yaml"),
        ({"wheel_topic": ""}, "~wheel_topic"),
        ({"scenery": "x"}, "~scenery"),
    ):
        with pytest.raises(config.ConfigError, match=name):
            config.resolve(bad)


def test_every_parameter_is_documented_in_the_yaml() -> None:
    documented = set(config.defaults())
    assert documented == set(config.SimConfig.__dataclass_fields__)

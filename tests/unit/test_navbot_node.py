"""navbot.node's pure helpers: parameter validation and /cmd_vel sanitising (no master)."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest
from geometry_msgs.msg import Twist
from navbot import node


def defaults() -> dict:
    return node.load_defaults()


def test_yaml_documents_exactly_the_node_parameters() -> None:
    raw = defaults()
    assert set(raw) == {f.name for f in fields(node.NodeConfig)}
    text = node.CONFIG_FILE.read_text()
    for name in raw:  # each parameter has a comment line right above it
        lines = text.splitlines()
        index = next(i for i, line in enumerate(lines) if line.startswith(f"{name}:"))
        assert lines[index - 1].startswith("#"), name
    config = node.validate(raw)
    assert config.port == "/dev/ttyACM0" and config.baud == 57600


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("baud", -1),
        ("baud", "fast"),
        ("baud", True),
        ("max_linear_mps", 0),
        ("max_angular_rps", math.nan),
        ("sync_timeout_s", -2.0),
        ("reconnect_period_s", "1"),
        ("track_width_m", math.inf),
        ("port", ""),
        ("odom_frame", 3),
        ("base_frame", "  "),
        ("frame_stamp_topic", 3),
        ("max_frame_age_s", 0),
    ],
)
def test_bad_values_are_refused_by_name(name: str, value: object) -> None:
    raw = defaults()
    raw[name] = value
    with pytest.raises(node.ConfigError, match=f"~{name}"):
        node.validate(raw)


def test_integers_are_accepted_for_float_parameters() -> None:
    raw = defaults()
    raw["max_linear_mps"] = 1
    assert node.validate(raw).max_linear_mps == 1.0


def twist(lx: float = 0.0, az: float = 0.0, ly: float = 0.0) -> Twist:
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = lx, ly, az
    return msg


def test_clamp_twist() -> None:
    out = node.clamp_twist(twist(2.0, -9.0, -3.0), 0.6, 2.0)
    assert (out.linear.x, out.linear.y, out.angular.z) == (0.6, -0.6, -2.0)
    same = node.clamp_twist(twist(0.3, 0.5), 0.6, 2.0)
    assert (same.linear.x, same.angular.z) == (0.3, 0.5)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_twists_are_detected(bad: float) -> None:
    assert not node.is_finite_twist(twist(bad))
    assert not node.is_finite_twist(twist(0.1, bad))
    assert node.is_finite_twist(twist(0.1, 0.2))


def test_param_response_types() -> None:
    assert node._param_response(3) == ((3,), (), ())
    assert node._param_response([1.5, 2]) == ((), (1.5, 2.0), ())
    assert node._param_response(["a", "b"]) == ((), (), ("a", "b"))
    assert node._param_response({"a": 1}) is None

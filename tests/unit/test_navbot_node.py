"""navbot's pure helpers: parameter validation (config) and /cmd_vel sanitising (messages),
without a master."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest
from geometry_msgs.msg import Twist
from navbot import config as navbot_config
from navbot import messages


def defaults() -> dict:
    return navbot_config.load_defaults()


def test_yaml_documents_exactly_the_node_parameters() -> None:
    raw = defaults()
    assert set(raw) == {f.name for f in fields(navbot_config.NodeConfig)}
    text = navbot_config.CONFIG_FILE.read_text()
    for name in raw:  # each parameter has a comment line right above it
        lines = text.splitlines()
        index = next(i for i, line in enumerate(lines) if line.startswith(f"{name}:"))
        assert lines[index - 1].startswith("#"), name
    parsed = navbot_config.validate(raw)
    assert parsed.port == "/dev/ttyACM0" and parsed.baud == 57600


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
    with pytest.raises(navbot_config.ConfigError, match=f"~{name}"):
        navbot_config.validate(raw)


def test_integers_are_accepted_for_float_parameters() -> None:
    raw = defaults()
    raw["max_linear_mps"] = 1
    assert navbot_config.validate(raw).max_linear_mps == 1.0


def twist(lx: float = 0.0, az: float = 0.0, ly: float = 0.0) -> Twist:
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = lx, ly, az
    return msg


def test_clamp_twist() -> None:
    out = messages.clamp_twist(twist(2.0, -9.0, -3.0), 0.6, 2.0)
    assert (out.linear.x, out.linear.y, out.angular.z) == (0.6, -0.6, -2.0)
    same = messages.clamp_twist(twist(0.3, 0.5), 0.6, 2.0)
    assert (same.linear.x, same.angular.z) == (0.3, 0.5)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_twists_are_detected(bad: float) -> None:
    assert not messages.is_finite_twist(twist(bad))
    assert not messages.is_finite_twist(twist(0.1, bad))
    assert messages.is_finite_twist(twist(0.1, 0.2))


def test_param_response_types() -> None:
    assert messages.param_response(3) == ((3,), (), ())
    assert messages.param_response([1.5, 2]) == ((), (1.5, 2.0), ())
    assert messages.param_response(["a", "b"]) == ((), (), ("a", "b"))
    assert messages.param_response({"a": 1}) is None

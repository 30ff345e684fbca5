"""navbot's private parameters: read once, checked, and named where bad (ROS-free but
read_config, which reads them from the parameter server)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import rospy
import yaml
from robot_common import checks

CONFIG_FILE = Path(__file__).resolve().parents[2] / "config" / "navbot.yaml"


class ConfigError(ValueError):
    """A private parameter has a bad value; the message names it."""


@dataclass(frozen=True)
class NodeConfig:
    """The node's private parameters; defaults and documentation in config/navbot.yaml."""

    port: str
    baud: int
    max_linear_mps: float
    max_angular_rps: float
    sync_timeout_s: float
    reconnect_period_s: float
    odom_frame: str
    base_frame: str
    publish_tf: bool
    track_width_m: float
    max_wheel_speed_mps: float
    cmd_timeout_s: float
    frame_stamp_topic: str
    max_frame_age_s: float


def load_defaults(path: Path = CONFIG_FILE) -> dict[str, Any]:
    """The parameter defaults from the package's YAML file."""
    with open(path, encoding="utf-8") as stream:
        return yaml.safe_load(stream)


def _positive_number(name: str, value: Any) -> float:
    return checks.number(f"~{name}", value, 0.0, math.inf, ConfigError, low_open=True)


def _name(name: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"~{name} must be a non-empty string, got {value!r}")
    return value


def _flag(name: str, value: Any) -> bool:
    if isinstance(value, str) and value.lower() in ("true", "false"):
        return value.lower() == "true"
    if not isinstance(value, bool):
        raise ConfigError(f"~{name} must be true or false, got {value!r}")
    return value


def _optional_name(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ConfigError(f'~{name} must be a string ("" = off), got {value!r}')
    return value.strip()


def validate(raw: dict[str, Any]) -> NodeConfig:
    """Check every parameter in ``raw`` (name -> value); raises ConfigError naming a bad one."""
    baud = raw["baud"]
    if isinstance(baud, bool) or not isinstance(baud, int) or baud <= 0:
        raise ConfigError(f"~baud must be a positive integer (bits/s), got {baud!r}")
    return NodeConfig(
        port=_name("port", raw["port"]),
        baud=baud,
        max_linear_mps=_positive_number("max_linear_mps", raw["max_linear_mps"]),
        max_angular_rps=_positive_number("max_angular_rps", raw["max_angular_rps"]),
        sync_timeout_s=_positive_number("sync_timeout_s", raw["sync_timeout_s"]),
        reconnect_period_s=_positive_number("reconnect_period_s", raw["reconnect_period_s"]),
        odom_frame=_name("odom_frame", raw["odom_frame"]),
        base_frame=_name("base_frame", raw["base_frame"]),
        publish_tf=_flag("publish_tf", raw["publish_tf"]),
        track_width_m=_positive_number("track_width_m", raw["track_width_m"]),
        max_wheel_speed_mps=_positive_number("max_wheel_speed_mps", raw["max_wheel_speed_mps"]),
        cmd_timeout_s=_positive_number("cmd_timeout_s", raw["cmd_timeout_s"]),
        frame_stamp_topic=_optional_name("frame_stamp_topic", raw["frame_stamp_topic"]),
        max_frame_age_s=_positive_number("max_frame_age_s", raw["max_frame_age_s"]),
    )


def read_config() -> NodeConfig:
    """All private parameters, read in this one place, defaults from navbot.yaml."""
    defaults = load_defaults()
    names = [f.name for f in fields(NodeConfig)]
    missing = [name for name in names if name not in defaults]
    if missing:
        raise ConfigError(f"{CONFIG_FILE} lacks defaults for {', '.join(missing)}")
    return validate({name: rospy.get_param("~" + name, defaults[name]) for name in names})

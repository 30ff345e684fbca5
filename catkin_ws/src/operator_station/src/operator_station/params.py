"""The operator station's parameters: defaults from config/, validation (ROS-free)."""

from __future__ import annotations

import ipaddress
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from robot_common import checks

from .call.session import CallConfig, check_device, check_ice_server

PACKAGE_DIR = Path(__file__).resolve().parents[2]
DEFAULTS_FILE = PACKAGE_DIR / "config" / "operator_station.yaml"
STATIC_DIR = PACKAGE_DIR / "static"


class ConfigError(ValueError):
    """A parameter has a bad value; the message names it."""


@dataclass(frozen=True)
class OperatorConfig:
    host: str
    port: int
    certfile: str
    keyfile: str
    token: str
    jpeg_quality: int
    max_fps: float
    manual_max_linear_mps: float
    manual_max_angular_rps: float
    manual_timeout_s: float
    command_rate_hz: float
    state_rate_hz: float
    follower: str
    link_timeout_s: float
    call: CallConfig

    @property
    def https(self) -> bool:
        """Served over https: always beyond loopback, and on loopback with a given cert."""
        return not self.loopback or bool(self.certfile)

    @property
    def loopback(self) -> bool:
        """True when only this machine can reach the server."""
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return self.host == "localhost"


def defaults() -> dict[str, Any]:
    return yaml.safe_load(DEFAULTS_FILE.read_text())


def _number(name: str, value: Any, low: float, high: float = math.inf) -> float:
    return checks.number(f"~{name}", value, low, high, ConfigError, low_open=True)


def _integer(name: str, value: Any, low: int, high: int) -> int:
    return checks.integer(f"~{name}", value, low, high, ConfigError)


def validate(given: dict[str, Any]) -> OperatorConfig:
    """Defaults updated with ``given`` (name -> value), checked; ConfigError names a bad one."""
    raw = defaults()
    unknown = sorted(set(given) - set(raw))
    if unknown:
        raise ConfigError(f"unknown parameter(s): {', '.join('~' + u for u in unknown)}")
    raw.update(given)
    for name in ("host", "follower"):
        if not isinstance(raw[name], str) or not raw[name].strip():
            raise ConfigError(f"~{name} must be a non-empty string, got {raw[name]!r}")
    for name in ("certfile", "keyfile"):
        if not isinstance(raw[name], str):
            raise ConfigError(f'~{name} must be a file path or "", got {raw[name]!r}')
    if bool(raw["certfile"]) != bool(raw["keyfile"]):
        raise ConfigError("~certfile and ~keyfile go together: give both, or neither")
    token = "" if raw["token"] is None else str(raw["token"])
    if token and (len(token) < 16 or not all(c.isalnum() or c in "-_" for c in token)):
        # The token travels in a WebSocket subprotocol: letters, digits, - and _ only.
        raise ConfigError('~token must be >= 16 characters of A-Z a-z 0-9 - _ (or "")')
    if not isinstance(raw["webrtc"], bool):
        raise ConfigError(f"~webrtc must be true or false, got {raw['webrtc']!r}")
    servers = raw["ice_servers"] or []
    if not isinstance(servers, list):
        raise ConfigError("~ice_servers must be a list")
    call = CallConfig(
        enabled=raw["webrtc"],
        ice_servers=tuple(check_ice_server(s, "~ice_servers", ConfigError) for s in servers),
        audio_in=check_device("~audio_in", raw["audio_in"], ConfigError, must_exist=True),
        audio_out=check_device("~audio_out", raw["audio_out"], ConfigError, must_exist=False),
        max_calls=_integer("max_calls", raw["max_calls"], 1, 16),
        max_fps=_number("call_max_fps", raw["call_max_fps"], 0.0, 60.0),
    )
    cfg = OperatorConfig(
        host=raw["host"],
        port=_integer("port", raw["port"], 0, 65535),
        certfile=raw["certfile"],
        keyfile=raw["keyfile"],
        token=token,
        jpeg_quality=_integer("jpeg_quality", raw["jpeg_quality"], 1, 100),
        max_fps=_number("max_fps", raw["max_fps"], 0.0, 60.0),
        manual_max_linear_mps=_number(
            "manual_max_linear_mps", raw["manual_max_linear_mps"], 0.0, 0.6
        ),
        manual_max_angular_rps=_number(
            "manual_max_angular_rps", raw["manual_max_angular_rps"], 0.0, 2.0
        ),
        manual_timeout_s=_number("manual_timeout_s", raw["manual_timeout_s"], 0.0, 0.5),
        command_rate_hz=_number("command_rate_hz", raw["command_rate_hz"], 0.0, 100.0),
        state_rate_hz=_number("state_rate_hz", raw["state_rate_hz"], 0.0, 50.0),
        follower=raw["follower"].rstrip("/"),
        link_timeout_s=_number("link_timeout_s", raw["link_timeout_s"], 0.0),
        call=call,
    )
    if 1.0 / cfg.command_rate_hz >= cfg.manual_timeout_s:
        raise ConfigError("~command_rate_hz must repeat commands faster than ~manual_timeout_s")
    return cfg


PARAM_NAMES = tuple(defaults())

"""follow_sim's parameters: defaults from config/follow_sim.yaml, checked. ROS-free."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml
from robot_common import checks

from . import scenarios

PACKAGE_DIR = Path(__file__).resolve().parents[3]
REPO_DIR = PACKAGE_DIR.parents[2]
DEFAULTS_FILE = PACKAGE_DIR / "config" / "follow_sim.yaml"
DEFAULT_PEOPLE_YAML = REPO_DIR / "bags" / "people" / "people.yaml"
DEFAULT_BACKGROUND = REPO_DIR / "bags" / "backgrounds" / "street.jpg"
DEFAULT_OUTPUT_DIR = REPO_DIR / "results" / "follow_sim"
MAX_DURATION_S = 600.0  # bounds what a run keeps in memory (frames x people)


class ConfigError(ValueError):
    """A parameter has a bad value; the message names it."""


@dataclass(frozen=True)
class SimConfig:
    """The resolved parameters (documented in config/follow_sim.yaml)."""

    scenario: str
    duration_s: float
    startup_timeout_s: float
    camera_rate_hz: float
    jpeg_quality: int
    brightness_jitter: float
    background_blur_px: float
    pan_background: bool
    back_views: bool
    seed: int
    people_yaml: str
    background: str
    output_dir: str
    tag: str
    plot: bool
    image_topic: str
    wheel_topic: str
    follow_node: str
    navbot_node: str

    @property
    def people_path(self) -> Path:
        return Path(self.people_yaml) if self.people_yaml else DEFAULT_PEOPLE_YAML

    @property
    def background_path(self) -> Path:
        return Path(self.background) if self.background else DEFAULT_BACKGROUND

    @property
    def output_path(self) -> Path:
        return Path(self.output_dir) if self.output_dir else DEFAULT_OUTPUT_DIR


def defaults() -> dict[str, Any]:
    return yaml.safe_load(DEFAULTS_FILE.read_text())


def _number(name: str, value: Any, low: float, high: float) -> float:
    return checks.number(f"~{name}", value, low, high, ConfigError)


def _integer(name: str, value: Any, low: int, high: int) -> int:
    return checks.integer(f"~{name}", value, low, high, ConfigError)


def _text(name: str, value: Any, empty_ok: bool = True) -> str:
    if not isinstance(value, str) or (not empty_ok and not value.strip()):
        raise ConfigError(f"~{name} must be a {'' if empty_ok else 'non-empty '}string")
    return value


def _existing(name: str, value: str) -> str:
    if value and not Path(value).is_file():
        raise ConfigError(f"~{name}: no such file {value!r}")
    return value


def resolve(given: dict[str, Any]) -> SimConfig:
    """Defaults overridden by ``given`` (name -> value), every value checked."""
    raw = defaults()
    unknown = sorted(set(given) - set(raw))
    if unknown:
        raise ConfigError(f"unknown parameter ~{unknown[0]}; known: {', '.join(sorted(raw))}")
    raw.update(given)
    missing = [f.name for f in fields(SimConfig) if f.name not in raw]
    if missing:
        raise ConfigError(f"{DEFAULTS_FILE} lacks {', '.join(missing)}")
    if raw["scenario"] not in scenarios.SCENARIOS:
        raise ConfigError(
            f"~scenario must be one of {', '.join(scenarios.SCENARIOS)}, got {raw['scenario']!r}"
        )
    for flag in ("plot", "pan_background", "back_views"):
        if not isinstance(raw[flag], bool):
            raise ConfigError(f"~{flag} must be true or false, got {raw[flag]!r}")
    duration = _number("duration_s", raw["duration_s"], 0.0, MAX_DURATION_S)
    return SimConfig(
        scenario=raw["scenario"],
        duration_s=duration or scenarios.get(raw["scenario"]).duration_s,
        startup_timeout_s=_number("startup_timeout_s", raw["startup_timeout_s"], 1.0, 3600.0),
        camera_rate_hz=_number("camera_rate_hz", raw["camera_rate_hz"], 10.0, 30.0),
        jpeg_quality=_integer("jpeg_quality", raw["jpeg_quality"], 10, 100),
        brightness_jitter=_number("brightness_jitter", raw["brightness_jitter"], 0.0, 0.5),
        background_blur_px=_number("background_blur_px", raw["background_blur_px"], 0.0, 20.0),
        pan_background=raw["pan_background"],
        back_views=raw["back_views"],
        seed=_integer("seed", raw["seed"], 0, 2**31 - 1),
        people_yaml=_existing("people_yaml", _text("people_yaml", raw["people_yaml"])),
        background=_existing("background", _text("background", raw["background"])),
        output_dir=_text("output_dir", raw["output_dir"]),
        tag=_text("tag", raw["tag"]),
        plot=raw["plot"],
        image_topic=_text("image_topic", raw["image_topic"], empty_ok=False),
        wheel_topic=_text("wheel_topic", raw["wheel_topic"], empty_ok=False),
        follow_node=_text("follow_node", raw["follow_node"], empty_ok=False),
        navbot_node=_text("navbot_node", raw["navbot_node"], empty_ok=False),
    )

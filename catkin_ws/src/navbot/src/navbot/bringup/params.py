"""The self-test's private parameters (``_name:=value`` on rosrun, defaults in
config/selftest.yaml) and its serial port: read, checked, and named where bad.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import serial
import yaml
from robot_common import checks

from navbot.bringup import analysis
from navbot.mega_sim import repo_root

QUICK_SPEEDS_MPS = (0.2,)  # _quick:=true: one speed, short runs
QUICK_RUN_S = 1.0
SERIAL_READ_TIMEOUT_S = 0.02
SERIAL_WRITE_TIMEOUT_S = 1.0
CONFIG_FILE = Path(__file__).resolve().parents[3] / "config" / "selftest.yaml"
DEFAULT_CONFIG_H = repo_root() / "arduino" / "navbot" / "config.h"


class SelftestError(Exception):
    """A bad parameter, an unusable port or a silent device; the message says which."""


@dataclass(frozen=True)
class Params:
    """The self-test's private parameters; defaults and documentation in config/selftest.yaml."""

    port: str
    baud: int
    speeds_mps: tuple[float, ...]
    run_s: float
    quick: bool
    floor_distance_m: float
    plot: str
    ask: bool
    config_h: str
    connect_timeout_s: float


def parse_private_args(argv: Sequence[str]) -> dict[str, Any]:
    """``_name:=value`` arguments (values read as YAML, as rosrun does) -> {name: value}.

    ``__name:=``-style remappings are ignored; anything else is a SelftestError.
    """
    out: dict[str, Any] = {}
    for arg in argv:
        if arg.startswith("__"):
            continue
        if not (arg.startswith("_") and ":=" in arg):
            raise SelftestError(f"unexpected argument {arg!r}; parameters are _name:=value")
        name, _, text = arg[1:].partition(":=")
        try:
            out[name] = yaml.safe_load(text) if text else ""
        except yaml.YAMLError as exc:
            raise SelftestError(f"~{name}: cannot read {text!r}: {exc}") from exc
    return out


def _number(name: str, value: Any, low: float, high: float) -> float:
    return checks.number(f"~{name}", value, low, high, SelftestError)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise SelftestError(f"~{name} must be true or false, got {value!r}")
    return value


def validate(raw: dict[str, Any]) -> Params:
    """Check every parameter; raises SelftestError naming the first bad one."""
    known = {f.name for f in fields(Params)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise SelftestError(f"unknown parameter ~{unknown[0]} (known: {', '.join(sorted(known))})")
    baud = raw["baud"]
    if isinstance(baud, bool) or not isinstance(baud, int) or baud <= 0:
        raise SelftestError(f"~baud must be a positive integer (bits/s), got {baud!r}")
    speeds = raw["speeds_mps"]
    if not isinstance(speeds, list) or not speeds:
        raise SelftestError(f"~speeds_mps must be a non-empty list of m/s, got {speeds!r}")
    quick = _flag("quick", raw["quick"])
    for key in ("port",):
        if not isinstance(raw[key], str) or not raw[key].strip():
            raise SelftestError(f"~{key} must be a non-empty string, got {raw[key]!r}")
    for key in ("plot", "config_h"):
        if not isinstance(raw[key], str):
            raise SelftestError(f"~{key} must be a string (a path), got {raw[key]!r}")
    return Params(
        port=raw["port"],
        baud=baud,
        speeds_mps=QUICK_SPEEDS_MPS
        if quick
        else tuple(_number("speeds_mps", s, 0.01, analysis.MAX_SPEED_MPS) for s in speeds),
        run_s=QUICK_RUN_S if quick else _number("run_s", raw["run_s"], 0.5, 3.0),
        quick=quick,
        floor_distance_m=_number("floor_distance_m", raw["floor_distance_m"], 0.0, 3.0),
        plot=raw["plot"],
        ask=_flag("ask", raw["ask"]),
        config_h=raw["config_h"],
        connect_timeout_s=_number("connect_timeout_s", raw["connect_timeout_s"], 0.5, 60.0),
    )


def read_params(argv: Sequence[str]) -> Params:
    """Defaults from config/selftest.yaml overridden by ``_name:=value`` arguments."""
    with open(CONFIG_FILE, encoding="utf-8") as stream:
        raw = yaml.safe_load(stream)
    raw.update(parse_private_args(argv))
    return validate(raw)


def port_holders(port: str) -> list[tuple[int, str]]:
    """(pid, command) of other processes that have ``port`` open.

    A pty's own device end (a process that also holds /dev/ptmx, such as mega_sim, which
    keeps its slave open) is not a competing host and is left out.
    """
    target = os.path.realpath(port)
    holders = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            links = {os.readlink(f.path) for f in os.scandir(f"/proc/{entry.name}/fd")}
            if target in links and "/dev/ptmx" not in links:
                with open(f"/proc/{entry.name}/comm", encoding="utf-8") as comm:
                    holders.append((int(entry.name), comm.read().strip()))
        except OSError:
            continue  # gone, or not ours to read
    return holders


def open_port(port: str, baud: int) -> serial.Serial:
    """The port, opened exclusively; SelftestError with the reason when it cannot be."""
    if not os.path.exists(port):
        raise SelftestError(
            f"~port {port} does not exist: is the board plugged in (ls /dev/ttyACM*)?"
        )
    holders = port_holders(port)
    if holders:
        who = ", ".join(f"{name} (pid {pid})" for pid, name in holders)
        raise SelftestError(f"~port {port} is in use by {who}: stop it first (navbot?)")
    try:
        return serial.Serial(
            port,
            baud,
            timeout=SERIAL_READ_TIMEOUT_S,
            write_timeout=SERIAL_WRITE_TIMEOUT_S,
            exclusive=True,
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        raise SelftestError(f"~port {port} cannot be opened: {exc}") from exc

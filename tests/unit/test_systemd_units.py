"""The systemd units in systemd/ (roscore, navbot, people_and_distance) are valid and start
commands that exist: checked with systemd-analyze, against the packages' rosrun targets, and
by running the ExecStart wrapper from an empty environment."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNITS_DIR = ROOT / "systemd"
INSTALL_ROOT = "/opt/robot"
"""Where the units expect the repository (README: a symlink to the checkout)."""
UNITS = ("roscore.service", "navbot.service", "people_and_distance.service")
WRAPPER = f"{INSTALL_ROOT}/systemd/ros-exec"


def parse_unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """section -> key -> values (systemd allows a key more than once)."""
    sections: dict[str, dict[str, list[str]]] = {}
    current = None
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), {})
            continue
        assert current is not None, f"{path}: {line!r} before any section"
        key, _, value = line.partition("=")
        current.setdefault(key.strip(), []).append(value.strip())
    return sections


def env_file() -> dict[str, str]:
    out = {}
    for line in (UNITS_DIR / "robot.env").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            key, _, value = line.partition("=")
            out[key] = value
    return out


def test_units_pass_systemd_analyze_verify(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed")
    # Verified where they would be installed: /opt/robot is this checkout.
    for name in UNITS:
        text = (UNITS_DIR / name).read_text().replace(INSTALL_ROOT, str(ROOT))
        (tmp_path / name).write_text(text)
    result = subprocess.run(
        [analyze, "verify", "--man=no", *(str(tmp_path / n) for n in UNITS)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    # Warnings (an unknown key, a missing executable) count as failures too.
    assert result.returncode == 0 and not result.stdout + result.stderr, result.stderr


def test_every_unit_restarts_and_starts_a_real_target() -> None:
    env = env_file()
    for name in UNITS:
        unit = parse_unit(UNITS_DIR / name)
        service = unit["Service"]
        assert service["Restart"] == ["always"] and float(service["RestartSec"][0]) > 0, name
        assert service["KillSignal"] == ["SIGINT"], name
        assert service["EnvironmentFile"] == [f"{INSTALL_ROOT}/systemd/robot.env"], name
        assert unit["Install"]["WantedBy"] == ["multi-user.target"], name
        (exec_start,) = service["ExecStart"]
        argv = shlex.split(exec_start)
        assert argv[0] == WRAPPER, name
        for var in re.findall(r"\$\{(\w+)\}", exec_start):
            assert var in env, f"{name} uses ${{{var}}}, which robot.env does not set"
        if argv[1] == "rosrun":
            package, executable = argv[2], argv[3]
            pkg_dir = ROOT / "catkin_ws" / "src" / package
            node = pkg_dir / "nodes" / executable
            assert node.is_file() and os.access(node, os.X_OK), f"{name}: no {node}"
            assert f"nodes/{executable}" in (pkg_dir / "CMakeLists.txt").read_text(), name
            # Its private parameters exist in the package's documented defaults.
            config = (pkg_dir / "config" / f"{executable}.yaml").read_text()
            for arg in argv[4:]:
                param = arg.split(":=")[0].lstrip("_")
                assert re.search(rf"^{param}:", config, re.MULTILINE), f"{name}: ~{param}"
        else:
            assert argv[1] == "roscore", name
        if name != "roscore.service":
            deps = unit["Unit"]
            assert "roscore.service" in " ".join(deps["After"]), name
            assert deps["PartOf"] == ["roscore.service"], name


def test_the_wrapper_gives_an_empty_environment_ros(tmp_path: Path) -> None:
    # What systemd gives a service: no venv, no devel space on PATH.
    result = subprocess.run(
        [
            str(UNITS_DIR / "ros-exec"),
            "rosrun",
            "navbot",
            "selftest",
            f"_port:={tmp_path / 'ttyACM0'}",
        ],
        env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    assert "does not exist: is the board plugged in" in result.stderr

"""The simulated Mega's wiring-fault options: the wrapper's argv, and what the harness refuses."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from navbot import mega_sim

SIM = mega_sim.default_build_dir() / "mega_sim"
ELF = mega_sim.default_build_dir() / "navbot.elf"


def test_fault_args_map_to_the_harness_options() -> None:
    assert mega_sim.fault_args() == []
    assert mega_sim.fault_args(
        invert_motor="left",
        swap_encoder_ab="right",
        swap_encoders=True,
        swap_motors=True,
        drop_encoder="left",
        ticks_scale=2.0,
    ) == [
        "--invert-motor",
        "left",
        "--swap-encoder-ab",
        "right",
        "--drop-encoder",
        "left",
        "--swap-encoders",
        "--swap-motors",
        "--ticks-scale",
        "2",
    ]
    argv = mega_sim.build_command(
        Path("sim"), Path("fw.elf"), "/tmp/x", True, None, ["--swap-motors"]
    )
    assert argv == ["sim", "--elf", "fw.elf", "--link", "/tmp/x", "--fast", "--swap-motors"]


@pytest.mark.parametrize(
    "args",
    [["--invert-motor", "up"], ["--ticks-scale", "0"], ["--ticks-scale", "x"], ["--drop-encoder"]],
)
def test_the_harness_refuses_bad_fault_options(args: list[str]) -> None:
    if not SIM.is_file():
        pytest.skip("make -C arduino has not built the simulator")
    result = subprocess.run(
        [str(SIM), "--elf", str(ELF), *args], capture_output=True, text=True, timeout=10
    )
    assert result.returncode == 2, result.stderr
    assert "mega_sim:" in result.stderr


@pytest.mark.parametrize("args", [["--invert-motor", "up"], ["--ticks-scale", "20"]])
def test_the_wrapper_refuses_bad_fault_options(args: list[str]) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "navbot.mega_sim", *args], capture_output=True, text=True, timeout=30
    )
    assert result.returncode == 2, result.stderr
    assert "mega_sim" in result.stderr


PRIORITY_PROBE = """
import os
from navbot.mega_sim import raise_priority
if os.getuid() == 0:
    os.setuid(65534)  # as nobody: no CAP_SYS_NICE
before = os.nice(0)
print(raise_priority(), os.nice(0) - before)
"""


def test_without_the_right_to_raise_its_priority_the_wrapper_says_so_and_runs_on() -> None:
    result = subprocess.run(
        [sys.executable, "-c", PRIORITY_PROBE], capture_output=True, text=True, timeout=30
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["False", "0"]
    assert "mega_sim: running at normal priority" in result.stderr
    assert "slower than real time" in result.stderr

"""Launch the simulated Arduino Mega (simavr harness) running the real navbot firmware.

``rosrun navbot mega_sim --link /tmp/navbot_mega [--fast]`` finds the harness and the firmware
that ``make -C arduino`` built, and replaces itself with the harness (``os.execv``), so
SIGINT/SIGTERM reach the simulator directly and it removes its pty symlink on exit. It builds
nothing, and it is not a ROS node (no rospy): the navbot host node talks to the pty as if it
were the robot's USB serial port.

Lookup order for each file: the command-line option, then the environment variable, then
``<repo>/arduino/build/``:

- ``--sim`` / ``NAVBOT_MEGA_SIM``: the harness, ``arduino/build/mega_sim``
- ``--elf`` / ``NAVBOT_MEGA_ELF``: the firmware, ``arduino/build/navbot.elf``

Wiring faults for testing ``rosrun navbot selftest`` pass straight through to the harness:
``--invert-motor left|right``, ``--swap-encoder-ab left|right``, ``--swap-encoders``,
``--swap-motors``, ``--drop-encoder left|right``, ``--ticks-scale K``.

The harness prints ``READY <pty>`` and then JSON status lines on stdout; see
``arduino/sim/mega_sim.c``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

SIM_ENV = "NAVBOT_MEGA_SIM"
ELF_ENV = "NAVBOT_MEGA_ELF"
SIM_NICE = -10
"""The harness's niceness, relative: a real board has a CPU of its own, so the simulated one
should not wait for the host's work. Beside three busy loops on a slow 2-core VM it kept
real time at -10 (5.0 s of sim time in 5 s) and fell to 0.8x at 0. It does not cure every
load: beside the node detecting on both cores and chromium it still ran at 0.5-0.7x."""


def repo_root() -> Path:
    """The repository holding this package (``catkin_ws/src/navbot/src/navbot/`` -> repo)."""
    return Path(__file__).resolve().parents[5]


def default_build_dir() -> Path:
    """Where ``make -C arduino`` puts the firmware and the harness."""
    return repo_root() / "arduino" / "build"


WHEELS = ("left", "right")


def fault_args(
    invert_motor: str | None = None,
    swap_encoder_ab: str | None = None,
    swap_encoders: bool = False,
    swap_motors: bool = False,
    drop_encoder: str | None = None,
    ticks_scale: float | None = None,
) -> list[str]:
    """The harness's wiring-fault options (see arduino/sim/mega_sim.c); [] for a clean board."""
    out: list[str] = []
    for option, wheel in (
        ("--invert-motor", invert_motor),
        ("--swap-encoder-ab", swap_encoder_ab),
        ("--drop-encoder", drop_encoder),
    ):
        if wheel is not None:
            out += [option, wheel]
    if swap_encoders:
        out.append("--swap-encoders")
    if swap_motors:
        out.append("--swap-motors")
    if ticks_scale is not None:
        out += ["--ticks-scale", f"{ticks_scale:g}"]
    return out


def build_command(
    sim: Path,
    elf: Path,
    link: str | None,
    fast: bool,
    status_hz: float | None,
    faults: Sequence[str] = (),
) -> list[str]:
    """The harness argv: ``[sim, --elf, elf, (--link P), (--fast), (--status-hz N), *faults]``."""
    argv = [str(sim), "--elf", str(elf)]
    if link:
        argv += ["--link", link]
    if fast:
        argv.append("--fast")
    if status_hz is not None:
        argv += ["--status-hz", f"{status_hz:g}"]
    return argv + list(faults)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mega_sim", description="Run the navbot Mega firmware in simavr behind a pty."
    )
    parser.add_argument("--link", help="symlink to create for the pty (removed on exit)")
    parser.add_argument("--fast", action="store_true", help="do not throttle to real time")
    parser.add_argument("--status-hz", type=float, help="JSON status lines per sim second")
    parser.add_argument("--elf", type=Path, help=f"firmware ELF (env {ELF_ENV})")
    parser.add_argument("--sim", type=Path, help=f"simavr harness binary (env {SIM_ENV})")
    faults = parser.add_argument_group("wiring faults (to test rosrun navbot selftest)")
    faults.add_argument("--invert-motor", choices=WHEELS, help="that motor's leads swapped")
    faults.add_argument("--swap-encoder-ab", choices=WHEELS, help="that encoder's A/B swapped")
    faults.add_argument("--swap-encoders", action="store_true", help="left/right encoders swapped")
    faults.add_argument("--swap-motors", action="store_true", help="left/right motors swapped")
    faults.add_argument("--drop-encoder", choices=WHEELS, help="that encoder gives no edges")
    faults.add_argument("--ticks-scale", type=float, help="encoder ticks per metre x K (0.1..10)")
    return parser


def _resolve(option: Path | None, env: str, default: Path) -> Path:
    if option is not None:
        return option
    if os.environ.get(env):
        return Path(os.environ[env])
    return default


def raise_priority(increment: int = SIM_NICE) -> bool:
    """Run at ``increment`` niceness if allowed (root or CAP_SYS_NICE); say so if not."""
    try:
        os.nice(increment)
    except OSError as exc:
        print(
            f"mega_sim: running at normal priority ({exc.strerror}); under load the "
            "simulated board may run slower than real time",
            file=sys.stderr,
        )
        return False
    return True


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) and exec the harness; 1 if it is missing."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    # roslaunch appends remappings such as __name:=mega_sim; they mean nothing here.
    args = _parser().parse_args([a for a in args_in if ":=" not in a])
    build = default_build_dir()
    sim = _resolve(args.sim, SIM_ENV, build / "mega_sim")
    elf = _resolve(args.elf, ELF_ENV, build / "navbot.elf")
    missing = [str(p) for p in (sim, elf) if not p.is_file()]
    if missing:
        print(
            f"mega_sim: {', '.join(missing)} not found; build it with: "
            f"make -C {repo_root() / 'arduino'}",
            file=sys.stderr,
        )
        return 1
    if args.status_hz is not None and args.status_hz < 0:
        print(f"mega_sim: --status-hz must be >= 0, got {args.status_hz:g}", file=sys.stderr)
        return 2
    if args.ticks_scale is not None and not 0.1 <= args.ticks_scale <= 10.0:
        print(f"mega_sim: --ticks-scale must be 0.1..10, got {args.ticks_scale:g}", file=sys.stderr)
        return 2
    faults = fault_args(
        args.invert_motor,
        args.swap_encoder_ab,
        args.swap_encoders,
        args.swap_motors,
        args.drop_encoder,
        args.ticks_scale,
    )
    command = build_command(sim, elf, args.link, args.fast, args.status_hz, faults)
    if not args.fast:
        raise_priority()
    sys.stdout.flush()
    os.execv(command[0], command)
    return 0  # not reached: execv replaces this process


if __name__ == "__main__":
    raise SystemExit(main())

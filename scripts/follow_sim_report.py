#!/usr/bin/env python3
"""`make follow-sim`: every closed-loop scenario with both controllers, through the real chain.

For each (controller, scenario): a fresh simulated Mega (the real firmware), navbot,
people_and_distance `_controller:=...` and follow_sim, all rosrun'd against one roscore on
a free port. Writes into results/follow_sim/: one top-down plot and one metrics JSON per
run, metrics.json (all runs) and metrics.md (the table for the README). Real time: about
40 s per run (the scenario plus start-up), ~8 min for all 12.

    python scripts/follow_sim_report.py                       # everything
    python scripts/follow_sim_report.py --scenarios turn --controllers region
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from person_following.sim import rig, scenarios
from person_following.testing.rosproc import RosEnv

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("proportional", "region")
# The targets for the proportional controller (single-person walks / crowds).
IN_VIEW_MIN = 0.99
RMSE_MAX_M = 0.2
MIN_DISTANCE_M = 1.0  # to the target, proportional controller (it keeps 1.5 m)
# Everyone is an obstacle: nobody nearer than the follower's ~personal_space_m (0.8 m),
# less one frame of the fastest walker (1.2 m/s at 15 Hz: the sim's step).
PERSONAL_SPACE_M = 0.8
SIM_STEP_M = 0.08


def _fmt(value: object, spec: str = ".2f") -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return format(value, spec)
    return str(value)


def verdict(m: dict, crowd: bool, blocked: bool = False) -> str:
    """Which of the targets this run misses ("" = none). ``blocked``: someone
    stands in the robot's way by design, so the RMSE target does not apply."""
    misses = []
    if m["in_view_fraction"] < IN_VIEW_MIN:
        misses.append("in view")
    rmse = m["distance_rmse_m"]
    if not blocked and rmse is not None and rmse > RMSE_MAX_M:
        misses.append("RMSE")
    driving_at = m.get("min_distance_driving_at_m")
    if driving_at is not None and driving_at < PERSONAL_SPACE_M - SIM_STEP_M:
        misses.append("drove at someone")
    if m["min_distance_any_m"] < PERSONAL_SPACE_M - SIM_STEP_M:
        misses.append("personal space")
    floor_m = MIN_DISTANCE_M if m["controller"] == "proportional" else 0.0
    if m["min_distance_target_m"] < floor_m:
        misses.append("min dist")
    if crowd and m["wrong_person_frames"] > 0:
        misses.append("wrong person")
    return ", ".join(misses) or "all met"


def table(runs: list[dict]) -> str:
    head = (
        "| scenario | controller | in view | RMSE (m) | mean d (m) | min d target (m) | "
        "min d anyone (m) | min d driving at someone (m) | re-acquire (s) | "
        "wrong-person frames | unmatched | "
        "slowed / stopped / backed for someone (frames) | "
        "frames rendered / processed | load | targets |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for r in runs:
        m = r["metrics"]
        re = m["reacquire_s"]
        reacq = ", ".join("never" if v is None else f"{v:.2f}" for v in re) if re else "-"
        rows.append(
            f"| {m['scenario']} | {m['controller']} | {m['in_view_fraction']:.1%} | "
            f"{_fmt(m['distance_rmse_m'])} | {_fmt(m['distance_mean_m'])} | "
            f"{_fmt(m['min_distance_target_m'])} | {_fmt(m['min_distance_any_m'])} | "
            f"{_fmt(m.get('min_distance_driving_at_m'))} | {reacq} | "
            f"{m['wrong_person_frames']} | {m['unmatched_frames']} | "
            f"{m.get('safety_slow_frames', 0)} / {m.get('safety_stop_frames', 0)} / "
            f"{m.get('safety_back_frames', 0)} | "
            f"{m['frames']} / {m['node_frames']} | {r.get('load', '-')} | {r['verdict']} |"
        )
    return head + "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=list(scenarios.SCENARIOS))
    ap.add_argument("--controllers", nargs="*", default=list(CONTROLLERS))
    ap.add_argument("--duration", type=float, default=0.0, help="0 = each scenario's own")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "follow_sim")
    ap.add_argument(
        "--follower-arg",
        action="append",
        default=[],
        help="extra people_and_distance parameter, e.g. _linear_gain_per_s:=2.0 (repeatable)",
    )
    ap.add_argument("--suffix", default="", help="appended to every output file stem")
    args = ap.parse_args(argv)
    unknown = sorted(set(args.scenarios) - set(scenarios.SCENARIOS))
    if unknown:
        ap.error(f"unknown scenario {unknown[0]!r}; known: {', '.join(scenarios.SCENARIOS)}")
    args.out.mkdir(parents=True, exist_ok=True)
    runs = []
    failed = 0
    with tempfile.TemporaryDirectory(prefix="follow_sim_") as tmp:
        env = RosEnv(Path(tmp))
        try:
            for controller in args.controllers:
                for name in args.scenarios:
                    env.tmp = Path(tmp) / f"{name}_{controller}"
                    env.tmp.mkdir(parents=True, exist_ok=True)
                    t0 = time.monotonic()
                    load_before = os.getloadavg()[0]
                    try:
                        m = rig.run(
                            env,
                            name,
                            controller,
                            args.duration,
                            args.out,
                            follower_args=args.follower_arg,
                            tag=f"{name}_{controller}{args.suffix}",
                        )
                    except rig.RigError as exc:
                        print(f"{name} / {controller}: FAILED\n{exc}", file=sys.stderr)
                        failed += 1
                        continue
                    finally:
                        env.stop_all()
                    sc = scenarios.get(name)
                    runs.append(
                        {
                            "metrics": m,
                            "verdict": verdict(m, sc.crowd, sc.blocked),
                            "crowd": sc.crowd,
                            # 1-min load average before / after the run (2-core machine)
                            "load": f"{load_before:.1f} / {os.getloadavg()[0]:.1f}",
                        }
                    )
                    print(
                        f"{name} / {controller} ({time.monotonic() - t0:.0f} s): {json.dumps(m)}",
                        flush=True,
                    )
        finally:
            env.close()
    stem = f"metrics{args.suffix}"
    (args.out / f"{stem}.json").write_text(json.dumps(runs, indent=1) + "\n")
    given = argv if argv is not None else sys.argv[1:]
    command = (
        "python scripts/follow_sim_report.py " + " ".join(given) if given else "make follow-sim"
    )
    md = (
        "# follow_sim: the closed loop, all scenarios x both controllers\n\n"
        f"Produced by `{command.strip()}`. Targets (for the proportional "
        f"controller): target in view >= {IN_VIEW_MIN:.0%}, distance RMSE <= {RMSE_MAX_M} m "
        f"while she walks (not where someone blocks the robot by design), never nearer "
        f"than {MIN_DISTANCE_M} m to the target; crowds: no wrong-person frame; both "
        f"controllers: nobody nearer than {PERSONAL_SPACE_M} m less the sim's step "
        f"({SIM_STEP_M} m). Load: the machine's 1-min load average before / after each run "
        "(2 cores). Plots: `<scenario>_<controller>.png`.\n\n" + table(runs)
    )
    (args.out / f"{stem}.md").write_text(md)
    print(md)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

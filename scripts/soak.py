#!/usr/bin/env python3
"""``make soak`` (``python scripts/soak.py --minutes 30``): the closed loop with the operator
station up, scenarios back to back, both controllers, and a seeded schedule of faults; the
invariants are checked all the time (person_following.sim.soak). Prints the seed, each fault
and each violation as they come, and the final table; writes it to --out. Exit status 1 on
any violation."""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from pathlib import Path

from person_following.sim import soakrig
from person_following.sim.soak import SoakError

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=None, help="default: from the clock (printed)")
    ap.add_argument("--scenarios", nargs="*", default=list(soakrig.SOAK_SCENARIOS))
    ap.add_argument("--controllers", nargs="*", default=list(soakrig.CONTROLLERS))
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "soak")
    args = ap.parse_args(argv)
    seed = args.seed if args.seed is not None else random.SystemRandom().randrange(2**31)
    command = " ".join(["python scripts/soak.py", *sys.argv[1:]]) if argv is None else ""
    with tempfile.TemporaryDirectory(prefix="soak_") as tmp:
        try:
            soak = soakrig.Soak(
                Path(tmp),
                seed,
                args.minutes,
                args.scenarios,
                args.controllers,
                out=lambda line: print(line, flush=True),
            )
            started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
            monitor = soak.run()
        except SoakError as exc:
            print(f"soak: {exc}", file=sys.stderr)
            return 2
    table = monitor.table()
    print(f"\nsoak: seed {seed}, {args.minutes:g} min, {len(monitor.violations)} violations\n")
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.md").write_text(
        f"Seed {seed}, {args.minutes:g} min, started {started}; `{command}`\n\n{table}\n"
        + "".join(f"\n{v.line()}" for v in monitor.violations)
        + "\n"
    )
    if monitor.violations:
        print(f"\nsoak: {len(monitor.violations)} violations; reproduce with --seed {seed}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

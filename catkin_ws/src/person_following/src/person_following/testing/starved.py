"""Real-time tests on a starved host: assert, and where an assertion fails on a host that did
not give the loop the time it needs, skip saying so rather than fail.

A real-time test (the simulated Mega's wheels, the closed loop, the browser's call) measures
the host as much as the software where the host is CPU-throttled (steal time of 65-78 % was seen
on this kind of VM once its CPU credit was spent). What must hold at any speed (no wrong person,
no wheel moving on anything not validly commanded) is asserted outside this; what depends on the
host's speed goes inside, with the measure of the starvation that excuses it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import pytest


def skip_message(why: str, failure: BaseException) -> str:
    """A starved test's skip line: the starvation, then the failure it excuses (its first
    line)."""
    first_line = (str(failure).splitlines() or [type(failure).__name__])[0][:200]
    return f"{why}; there: {first_line}"


@contextmanager
def unless_starved(reason: Callable[[], str | None]) -> Iterator[None]:
    """Run the block; if an assertion in it fails and ``reason()`` names a starvation, skip
    with that reason and the failure, else let the failure stand."""
    try:
        yield
    except AssertionError as failure:
        why = reason()
        if why is None:
            raise
        pytest.skip(skip_message(why, failure))


def _cpu_times() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs so far, from /proc/stat's "cpu" line."""
    with open("/proc/stat") as stat:
        fields = [int(v) for v in stat.readline().split()[1:]]
    steal = fields[7] if len(fields) > 7 else 0
    return steal, sum(fields[:8])


class Steal:
    """The hypervisor's steal time from creation on: the share of this VM's CPU time that its
    runnable processes spent waiting for the host (a CPU-throttled VM's, once its credit is
    spent: 50-78 % was seen here with the tests busy)."""

    def __init__(self) -> None:
        self.start = _cpu_times()

    def share(self) -> float:
        steal, total = _cpu_times()
        elapsed = total - self.start[1]
        return (steal - self.start[0]) / elapsed if elapsed > 0 else 0.0

    def reason(self, most: float = 0.25) -> str | None:
        """Why this stretch's timings measured the host (more than ``most`` stolen), or None."""
        share = self.share()
        if share > most:
            return f"the hypervisor withheld {share:.0%} of the CPU time (steal)"
        return None

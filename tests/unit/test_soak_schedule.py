"""The soak's schedule and invariants (person_following.sim.soak) on hand-made samples."""

from __future__ import annotations

import math

import pytest
from person_following.sim import soak
from person_following.sim.soak import Fault, Monitor, SoakError


def test_the_schedule_is_a_pure_function_of_the_seed() -> None:
    a = soak.schedule(26, 1800.0)
    assert a == soak.schedule(26, 1800.0)  # the same seed, the same schedule ...
    assert a != soak.schedule(27, 1800.0)  # ... another seed, another one
    # Nothing else leaks in: the global random state does not change it.
    import random

    random.seed(0)
    assert soak.schedule(26, 1800.0) == a


@pytest.mark.parametrize(
    ("total_s", "kw"),
    [
        (1800.0, {}),
        (120.0, {"first_s": 8.0, "gap_s": (0.5, 1.0), "fault_s": (1.5, 2.0), "recover_s": 8.0}),
    ],
)
def test_every_fault_comes_once_before_any_comes_twice(total_s: float, kw: dict) -> None:
    faults = soak.schedule(5, total_s, **kw)
    kinds = [f.kind for f in faults]
    n = len(soak.FAULT_KINDS)
    assert set(kinds[:n]) == set(soak.FAULT_KINDS), kinds
    recover_s = kw.get("recover_s", soak.RECOVER_WITHIN_S)
    lo, hi = kw.get("fault_s", soak.FAULT_S)
    for a, b in zip(faults, faults[1:], strict=False):
        assert b.start_s >= a.end_s + recover_s  # one at a time, each recovery watched
    assert faults[-1].end_s + recover_s <= total_s
    assert all(lo <= f.duration_s <= hi for f in faults)


def test_bad_schedule_arguments_are_one_clear_error() -> None:
    with pytest.raises(SoakError, match="unknown fault kind 'meteor'"):
        soak.schedule(1, 60.0, kinds=("meteor",))
    with pytest.raises(SoakError, match="positive length"):
        soak.schedule(1, 0.0)


def _monitor(*faults: Fault, total_s: float = 100.0) -> Monitor:
    return Monitor(seed=7, faults=list(faults), total_s=total_s)


def test_a_late_stop_is_a_violation_naming_the_fault_and_the_seed() -> None:
    m = _monitor(Fault(10.0, soak.NAVBOT_KILL, 3.0))
    assert not m.wheels(9.9, True)
    assert not m.wheels(10.3, True)
    (v,) = m.wheels(10.7, False)
    assert v.invariant == "stop" and v.fault == soak.NAVBOT_KILL and v.seed == 7
    assert "seed 7" in v.line() and "navbot_kill" in v.line()
    assert m.worst["stop"] == pytest.approx(0.7)
    ok = _monitor(Fault(10.0, soak.NAVBOT_KILL, 3.0))
    assert not ok.wheels(10.0, True) and not ok.wheels(10.4, False)
    assert ok.worst["stop"] == pytest.approx(0.4)


def test_a_stale_camera_gets_the_followers_own_wait_first() -> None:
    m = _monitor(Fault(10.0, soak.CAMERA_STOP, 3.0))
    assert not m.wheels(10.9, False)  # 0.5 s stale timeout + 0.4 s
    assert m.worst["stop"] == pytest.approx(0.4)
    # Corruption and burners are not asked to stop the wheels.
    m = _monitor(Fault(10.0, soak.CPU_BURN, 3.0))
    assert not m.wheels(12.0, True)
    assert [v.invariant for v in m.finish(100.0, 0)] == ["recovery"]  # it never followed


def test_wheels_driven_under_an_engaged_estop() -> None:
    m = _monitor(Fault(10.0, soak.ESTOP, 3.0))
    m.estop(10.0, True)
    assert not m.wheels(10.2, True)  # within its own stop time
    assert not m.wheels(10.3, False)
    (v,) = m.wheels(11.0, True)
    assert v.invariant == "estop"
    m.estop(13.0, False)
    assert not m.wheels(13.5, True)


def test_a_state_asked_for_before_the_release_does_not_engage_the_estop_again() -> None:
    m = _monitor(Fault(10.0, soak.ESTOP, 3.0))
    m.estop(10.0, True)
    assert not m.wheels(10.3, False)  # stopped
    m.released(13.0)
    m.estop(12.9, True)  # polled just before the release, answered after it
    assert not m.wheels(13.6, True)
    m.estop(14.0, True)  # engaged again after it: watched again
    (v,) = m.wheels(14.6, True)
    assert v.invariant == "estop"


def test_recovery_is_counted_from_the_clear_without_the_time_between_scenarios() -> None:
    m = _monitor(Fault(10.0, soak.FOLLOWER_KILL, 2.0))
    assert not m.following(11.0, True)  # still in force: not a recovery
    m.between_scenarios(14.0, True)
    m.between_scenarios(20.0, False)  # 6 s with no scenario
    assert not m.following(21.0, False)
    assert not m.following(22.5, True)
    assert m.results[0].recovery_s == pytest.approx(4.5)
    late = _monitor(Fault(10.0, soak.FOLLOWER_KILL, 2.0))
    (v,) = late.following(22.5, False)
    assert v.invariant == "recovery" and v.fault == "follower_kill (cleared)"
    assert not late.following(23.0, False)  # reported once ...
    assert not late.following(31.0, True)  # ... and timed until it comes
    assert late.results[0].recovery_s == pytest.approx(19.0)
    assert [v.invariant for v in late.finish(40.0, 0)] == ["stop"]  # no wheel state fed here


def test_scenario_metrics_nearest_and_wrong_person() -> None:
    m = _monitor()
    assert not m.scenario(50.0, "crossing/proportional", {"min_distance_any_m": 0.9})
    vs = m.scenario(90.0, "occlusion/region", {"min_distance_any_m": 0.4, "wrong_person_frames": 2})
    assert [v.invariant for v in vs] == ["nearest", "wrong_person"]
    assert m.worst["nearest"] == pytest.approx(0.4) and m.worst["wrong_person"] == 2


def test_growth_of_a_process_after_its_warmup() -> None:
    m = _monitor(total_s=90.0)  # warm-up a third of it: 30 s
    for t in range(0, 91, 5):
        m.process(float(t), "navbot", 42, 50_000 + (t >= 30) * 1000 + (t == 90) * 9000, 10, 5)
        m.process(float(t), "people_and_distance", 43, 200_000, 20 + (t == 90) * 9, 9)
    vs = m.finish(90.0, 2_000_000)
    assert sorted(v.invariant for v in vs) == ["fds", "rss"]
    assert m.worst["rss"] == pytest.approx(100 * (60_000 / 51_000 - 1))
    assert m.worst["log"] == pytest.approx(2.0)
    # A process restarted by a fault starts a new baseline (its old life is not compared).
    m = _monitor(total_s=90.0)
    m.process(0.0, "navbot", 42, 50_000, 10, 5)
    m.restarted("navbot")
    m.process(80.0, "navbot", 42, 90_000, 10, 5)
    assert not m.finish(90.0, 0)


def test_the_table_lists_every_fault_and_invariant() -> None:
    m = _monitor(Fault(10.0, soak.ESTOP, 3.0))
    m.wheels(10.2, False)
    m.following(14.0, True)
    text = m.table()
    for name in (*soak.FAULT_KINDS, *soak.INVARIANTS):
        assert f"| {name} |" in text
    assert "| estop | 1 | 0.20 | 1.0 |" in text
    assert not math.isnan(m.worst["stop"])

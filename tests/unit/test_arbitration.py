"""The command arbitration of people_and_distance: e-stop > manual (timeout) > following."""

from __future__ import annotations

import math

import pytest
from person_following.control.arbitration import (
    SOURCE_ESTOP,
    SOURCE_FOLLOW,
    SOURCE_MANUAL,
    SOURCE_MANUAL_IDLE,
    Arbiter,
    ArbitrationError,
)
from person_following.control.command import STOP, Command

FOLLOW = Command(0.4, -0.2, "forward")
TIMEOUT_S = 0.3


def test_with_no_operator_the_follower_command_passes_unchanged() -> None:
    arb = Arbiter(TIMEOUT_S)
    for t in (0.0, 1.0, 1e6):
        d = arb.select(FOLLOW, t)
        assert d.command == FOLLOW and d.source == SOURCE_FOLLOW


def test_a_fresh_manual_command_outranks_the_follower_and_times_out() -> None:
    arb = Arbiter(TIMEOUT_S)
    arb.set_manual(0.2, 0.5, now_s=10.0)
    d = arb.select(FOLLOW, 10.1)
    assert d.source == SOURCE_MANUAL
    assert (d.command.linear_mps, d.command.angular_rps) == (0.2, 0.5)
    # Follow mode: an expired manual input gives the wheels back to the follower.
    assert arb.select(FOLLOW, 10.0 + TIMEOUT_S + 0.01).source == SOURCE_FOLLOW


def test_in_manual_mode_a_timed_out_manual_command_stops_never_follows() -> None:
    arb = Arbiter(TIMEOUT_S)
    arb.set_mode("manual")
    assert arb.select(FOLLOW, 0.0) == arb.select(FOLLOW, 0.0)
    assert arb.select(FOLLOW, 0.0).command == STOP
    arb.set_manual(0.3, 0.0, now_s=5.0)
    assert arb.select(FOLLOW, 5.2).command.linear_mps == 0.3
    late = arb.select(FOLLOW, 5.0 + TIMEOUT_S + 0.01)
    assert late.command == STOP and late.source == SOURCE_MANUAL_IDLE
    # A manual zero (keys up) holds the robot, in manual mode.
    arb.set_manual(0.0, 0.0, now_s=6.0)
    assert arb.select(FOLLOW, 6.1).command.is_stop


def test_a_manual_zero_in_follow_mode_does_not_block_the_follower() -> None:
    arb = Arbiter(TIMEOUT_S)
    arb.set_manual(0.0, 0.0, now_s=1.0)
    assert arb.select(FOLLOW, 1.1).command == FOLLOW


def test_the_estop_masks_everything_until_released() -> None:
    arb = Arbiter(TIMEOUT_S)
    arb.set_estop(True)
    arb.set_manual(0.3, 0.8, now_s=1.0)
    for mode in ("follow", "manual"):
        arb.set_mode(mode)
        d = arb.select(FOLLOW, 1.05)
        assert d.command == STOP and d.source == SOURCE_ESTOP
    arb.set_estop(False)
    assert arb.select(FOLLOW, 1.1).source == SOURCE_MANUAL
    arb.set_mode("follow")
    assert arb.select(FOLLOW, 2.0).command == FOLLOW


def test_a_clock_that_goes_back_does_not_make_an_old_command_fresh() -> None:
    arb = Arbiter(TIMEOUT_S)
    arb.set_mode("manual")
    arb.set_manual(0.3, 0.0, now_s=100.0)
    assert arb.select(FOLLOW, 99.0).command == STOP


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_are_refused_and_change_nothing(bad: float) -> None:
    arb = Arbiter(TIMEOUT_S)
    arb.set_mode("manual")
    arb.set_manual(0.1, 0.0, now_s=0.0)
    with pytest.raises(ArbitrationError):
        arb.set_manual(bad, 0.0, now_s=0.1)
    with pytest.raises(ArbitrationError):
        arb.set_manual(0.0, bad, now_s=0.1)
    assert arb.select(FOLLOW, 0.15).command.linear_mps == 0.1


def test_bad_mode_and_timeout_are_refused() -> None:
    with pytest.raises(ArbitrationError):
        Arbiter(0.0)
    arb = Arbiter(TIMEOUT_S)
    with pytest.raises(ArbitrationError, match="mode"):
        arb.set_mode("warp")
    assert arb.mode == "follow"

"""robot_common.ratelog: one line per reason per period, with the count held back (no master)."""

from __future__ import annotations

import pytest
from robot_common.ratelog import LogLimiter, RateLimitedLog, reason_of


class Clock:
    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


def make() -> tuple[RateLimitedLog, list[str], Clock]:
    clock, lines = Clock(), []
    return RateLimitedLog(lines.append, period_s=5.0, clock_s=clock), lines, clock


def test_a_flood_of_one_reason_gives_one_line_per_period_with_the_count() -> None:
    log, lines, clock = make()
    # 1 kHz for 12 s: a NaN command stream.
    for i in range(12_000):
        clock.now_s = 1000.0 + i / 1000
        log("nan", "NaN refused")
    assert len(lines) == 3  # at 0, 5 and 10 s
    assert lines[0] == "NaN refused"
    assert lines[1].startswith("NaN refused (4999 more like it in the last 5.0 s)")


def test_alternating_reasons_do_not_reset_or_hide_each_other() -> None:
    log, lines, clock = make()
    # NaN and finite commands alternating (a flag reset by every finite one gave 480/s).
    for i in range(2000):
        log("nan" if i % 2 else "other", f"line {i % 2}")
        clock.now_s += 0.001
    assert lines == ["line 0", "line 1"]


def test_different_stop_reasons_each_get_their_line() -> None:
    log, lines, clock = make()
    for why in ("bad frame (a)", "bad frame (b)", "bad frame (c)", "no frame for 0.50 s"):
        assert log(why, f"stopping: {why}")
        clock.now_s += 0.5
    assert len(lines) == 4


def test_flush_reports_what_was_held_back_once_the_period_is_over() -> None:
    log, lines, clock = make()
    log("x", "x happened")
    log("x", "x happened")
    log("x", "x happened")
    log.flush()
    assert lines == ["x happened"]  # period not over yet
    clock.now_s += 5.0
    log.flush()
    assert lines[-1] == "x happened (2 more like it in the last 5.0 s)"
    log.flush()
    assert len(lines) == 2  # reported once
    clock.now_s += 5.0
    assert log("x", "x happened") and lines[-1] == "x happened"  # nothing held back since


def test_state_is_bounded() -> None:
    clock = Clock()
    limiter = LogLimiter(5.0, clock, max_reasons=8)
    for i in range(1000):
        limiter.admit(f"reason {i}", "text")
    assert len(limiter._reasons) == 8
    assert limiter.admit("reason 999", "text") is None  # the newest is still remembered
    assert limiter.admit("reason 0", "text") == "text"  # the oldest was forgotten


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError):
        LogLimiter(0.0)


def test_numbers_do_not_make_new_reasons() -> None:
    assert reason_of("image data truncated: 1200 bytes, need 921600") == reason_of(
        "image data truncated: 13 bytes, need 921600"
    )
    assert reason_of("no frame for 0.50 s") != reason_of("bad frame (empty compressed image)")

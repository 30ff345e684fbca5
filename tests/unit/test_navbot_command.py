"""navbot.command: newest command only, paced to the line, expiring, held (no master)."""

from __future__ import annotations

import pytest
from navbot.command import CommandGate, send_period_s
from navbot.protocol import FRAME_OVERHEAD

TWIST_FRAME_BYTES = FRAME_OVERHEAD + 6 * 8
ZERO = "zero"


class Clock:
    def __init__(self) -> None:
        self.now_s = 50.0

    def __call__(self) -> float:
        return self.now_s


def make(timeout_s: float = 0.25) -> tuple[CommandGate, Clock]:
    clock = Clock()
    return CommandGate(ZERO, timeout_s, 0.02, 0.25, clock), clock


def test_the_period_fits_the_baud_rate() -> None:
    # 56-byte Twist frames at 57600 baud take 9.7 ms; commands get half the line at most.
    assert send_period_s(TWIST_FRAME_BYTES, 57600) == pytest.approx(0.02)
    slow = send_period_s(TWIST_FRAME_BYTES, 9600)
    assert slow == pytest.approx(2 * TWIST_FRAME_BYTES * 10 / 9600)
    with pytest.raises(ValueError):
        send_period_s(0, 57600)


def test_a_burst_sends_only_the_newest_at_the_paced_rate() -> None:
    gate, clock = make()
    sent = []
    # 1 kHz for 3 s; the serial loop asks every millisecond.
    for i in range(3000):
        clock.now_s = 50.0 + i / 1000
        gate.offer(("cmd", i))
        out = gate.next_send()
        if out is not None:
            sent.append((clock.now_s, out))
    commands = [(t, c) for t, c in sent if c != ZERO]
    assert 140 <= len(commands) <= 151  # 50 Hz, not 1000
    # Each one sent is the newest there was: nothing queued behind.
    assert all(c == ("cmd", round((t - 50.0) * 1000)) for t, c in commands)
    last_s = clock.now_s
    # Silence: zero goes out once timeout_s has passed, and repeats, never an old command.
    after = []
    while clock.now_s < last_s + 1.0:
        clock.now_s += 0.001
        out = gate.next_send()
        if out is not None:
            after.append((clock.now_s - last_s, out))
    # The newest command still goes out (within one period), then only zeros.
    if after[0][1] != ZERO:
        assert after[0][1] == ("cmd", 2999) and after[0][0] <= 0.02
        after = after[1:]
    assert [c for _, c in after] == [ZERO] * len(after) and len(after) >= 3
    assert 0.25 <= after[0][0] <= 0.252
    assert gate.expired == 1
    # A reverse command goes out at once.
    gate.offer(("reverse",))
    assert gate.next_send() == ("reverse",)


def test_one_command_is_sent_once_then_expires_to_zero() -> None:
    gate, clock = make()
    assert gate.next_send() == ZERO  # a new link starts with a stop
    clock.now_s += 0.02  # one frame per period, zeros included
    gate.offer("go")
    assert gate.next_send() == "go"
    clock.now_s += 0.1
    assert gate.next_send() is None  # still fresh: nothing to add
    clock.now_s += 0.15
    assert gate.next_send() == ZERO
    clock.now_s += 0.1
    assert gate.next_send() is None
    clock.now_s += 0.15
    assert gate.next_send() == ZERO  # repeated while stopped


def test_a_refused_command_stops_at_once_and_holds_zero() -> None:
    gate, clock = make()
    gate.offer("go")
    assert gate.next_send() == "go"
    clock.now_s += 0.001
    gate.refuse()  # NaN
    assert gate.next_send() == ZERO  # not delayed by the 20 ms pacing
    clock.now_s += 0.1
    assert gate.next_send() is None
    gate.offer("again")
    assert gate.next_send() == "again"


def test_holds_send_only_zero_and_release_needs_a_fresh_command() -> None:
    gate, clock = make()
    gate.offer("go")
    assert gate.next_send() == "go"
    gate.hold("master")
    gate.hold("estop")
    assert gate.next_send() == ZERO
    for _ in range(10):
        clock.now_s += 0.05
        gate.offer("go")  # commands keep coming while held
        assert gate.next_send() in (None, ZERO)
    gate.release("master")
    gate.offer("go")
    assert gate.next_send() in (None, ZERO)  # e-stop still held
    gate.release("estop")
    clock.now_s += 0.3
    assert gate.next_send() == ZERO  # released, but what came before is stale
    clock.now_s += 0.02
    gate.offer("fresh")
    assert gate.next_send() == "fresh"
    assert gate.holds == frozenset()


def test_reset_forgets_commands_from_before_the_link() -> None:
    gate, _ = make()
    gate.offer("old")
    gate.reset()
    assert gate.next_send() == ZERO

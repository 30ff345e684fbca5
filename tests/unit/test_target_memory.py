"""The target's looks carried across a restart: the file, and the selector that recalls them."""

import math

import numpy as np
from person_following.tracking import memory
from person_following.tracking.memory import Keeper, TargetMemory
from person_following.tracking.target import IDLE, LOCKED, LOST, TargetSelector
from test_tracking_target import BLUE, CFG, GREY, RED, Clock, locked_on_blue, track

WALL_S = 1.8e9


def test_a_saved_target_loads_while_fresh_and_not_after(tmp_path):
    path = tmp_path / "sub" / "target.npz"
    kept = TargetMemory(BLUE, (RED,))
    memory.save(path, kept, WALL_S)
    got, why = memory.load(path, 60.0, WALL_S + 5.0)
    assert got is not None and "5.0 s ago" in why
    np.testing.assert_array_equal(got.model, BLUE)
    assert len(got.other_views) == 1
    np.testing.assert_array_equal(got.other_views[0], RED)
    stale, why = memory.load(path, 60.0, WALL_S + 61.0)
    assert stale is None and "older than 60 s" in why
    future, _ = memory.load(path, 60.0, WALL_S - 10.0)  # a clock set back: not trusted
    assert future is None


def test_a_missing_or_corrupt_file_is_no_target_and_never_raises(tmp_path):
    path = tmp_path / "target.npz"
    assert memory.load(path, 60.0, WALL_S) == (None, "no target remembered")
    np.save(tmp_path / "plain.npy", BLUE)  # an array, not our zip of them
    (tmp_path / "plain.npy").rename(path)
    assert memory.load(path, 60.0, WALL_S)[0] is None
    for junk in (b"", b"PK\x03\x04 not a zip", b"\x00" * 100):
        path.write_bytes(junk)
        got, why = memory.load(path, 60.0, WALL_S)
        assert got is None and "ignored" in why
    np.savez(
        path,
        format=np.int64(1),
        saved_s=np.float64(WALL_S),
        model=np.full(3, np.nan),
        views=np.zeros(0),
    )
    got, why = memory.load(path, 60.0, WALL_S)
    assert got is None and "no valid looks" in why


def test_the_keeper_writes_when_due_and_removes_the_file_on_release(tmp_path):
    path = tmp_path / "target.npz"
    keeper = Keeper(path, every_s=1.0)
    assert keeper.update(TargetMemory(BLUE), 0.0, WALL_S) == ""
    first = path.stat().st_mtime_ns
    keeper.update(TargetMemory(RED), 0.5, WALL_S + 0.5)  # not due: the file stays
    assert path.stat().st_mtime_ns == first
    np.testing.assert_array_equal(memory.load(path, 60, WALL_S)[0].model, BLUE)
    keeper.update(TargetMemory(RED), 1.2, WALL_S + 1.2)
    np.testing.assert_array_equal(memory.load(path, 60, WALL_S + 1.2)[0].model, RED)
    assert keeper.update(None, 1.3, WALL_S + 1.3) == ""
    assert not path.exists()
    keeper.update(TargetMemory(BLUE), 5.0, WALL_S + 5.0)
    keeper.close()  # a clean shutdown: gone, and nothing written after it
    assert not path.exists()
    keeper.update(TargetMemory(BLUE), 9.0, WALL_S + 9.0)
    assert not path.exists()
    blocked = Keeper(tmp_path / "a-file" / "target.npz")
    (tmp_path / "a-file").write_text("not a directory")
    assert "cannot keep" in blocked.update(TargetMemory(BLUE), 0.0, WALL_S)


def test_a_recalled_target_is_re_acquired_and_nobody_else_is_locked():
    before, _ = locked_on_blue()
    kept = before.memory()
    assert kept is not None
    assert TargetSelector(CFG).memory() is None  # idle: nothing to keep
    after, clock = TargetSelector(CFG), Clock()
    after.recall(kept)
    # Someone else stands in the middle, eligible, far longer than lock_time_s: a fresh
    # node would lock on him; the recalled one waits for her.
    states = {clock.step(after, [track(7, GREY)]).state for _ in range(40)}
    assert states == {LOST}
    # She comes back on a new track (a new tracker counts from 1 again).
    for _ in range(3):
        status = clock.step(after, [track(7, GREY, x=60.0), track(8, BLUE, x=300.0)])
    assert status.state == LOCKED and status.track.track_id == 8
    after.release()
    assert after.state == IDLE and after.memory() is None
    assert math.isnan(after.last_seen_s)

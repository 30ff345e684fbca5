"""The target state machine: lock, occluded, searching, lost, re-acquire, select, release."""

import numpy as np
import pytest
from person_following.boxes import tlwh_to_xyah
from person_following.detection import Detection
from person_following.tracking.appearance import AppearanceConfig
from person_following.tracking.kalman import KalmanFilter
from person_following.tracking.target import (
    IDLE,
    LOCKED,
    LOST,
    OCCLUDED,
    SEARCHING,
    SELECT_WAIT_S,
    TargetConfig,
    TargetSelector,
)
from person_following.tracking.tracker import LOST as TRACK_LOST
from person_following.tracking.tracker import TRACKED, Track, TrackingError

BINS = AppearanceConfig().bins
CFG = TargetConfig(lock_time_s=1.0, occluded_timeout_s=1.0, search_time_s=2.0, reacquire_frames=2)
DT = 0.1
WIDTH = 640


def looks(*bins: int) -> np.ndarray:
    """A descriptor with all mass in ``bins`` (one per part)."""
    d = np.zeros((3, BINS), np.float32)
    for part, b in enumerate(bins):
        d[part, b] = 1.0
    return d


BLUE = looks(1, 2, 3)
RED = looks(10, 11, 3)  # same legs, other jacket: the look-alike scores 1/3
GREY = looks(40, 41, 42)


def track(tid: int, features, x: float = 280.0, visible: bool = True) -> Track:
    box = (x, 100.0, 80.0, 240.0)
    mean, cov = KalmanFilter().initiate(tlwh_to_xyah(box))
    t = Track(tid, mean, cov, state=TRACKED if visible else TRACK_LOST, hits=5)
    if visible:
        t.detection = Detection(tuple(int(v) for v in box), 0.9)
        t.features = features
        t.descriptor = features
    else:
        t.frames_since_update = 3
    return t


class Clock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def step(self, sel: TargetSelector, tracks, eligible=None, relabel=None):
        self.now_s += DT
        if eligible is None:
            eligible = {t.track_id: abs(t.box_tlwh[0] + 40 - 320) for t in tracks if t.visible}
        return sel.update(tracks, eligible, self.now_s, WIDTH, relabel)


def locked_on_blue() -> tuple[TargetSelector, Clock]:
    sel, clock = TargetSelector(CFG), Clock()
    for _ in range(12):
        status = clock.step(sel, [track(1, BLUE)])
    assert status.state == LOCKED and status.target_id == 1
    return sel, clock


def test_locks_only_after_lock_time_in_the_middle():
    sel, clock = TargetSelector(CFG), Clock()
    states = [clock.step(sel, [track(1, BLUE)]).state for _ in range(12)]
    # Eligible from the first frame; 1.0 s later (frame 10 or 11 at 10 fps, by float
    # rounding of the stamps) it locks, never before.
    assert states[:10] == [IDLE] * 10 and states.index(LOCKED) in (10, 11)


def test_never_locks_on_someone_not_eligible():
    sel, clock = TargetSelector(CFG), Clock()
    for _ in range(50):
        status = clock.step(sel, [track(1, BLUE, x=20)], eligible={})
    assert status.state == IDLE and status.target_id == -1 and status.track is None


def test_leaving_the_middle_restarts_the_lock_timer():
    sel, clock = TargetSelector(CFG), Clock()
    for _ in range(8):
        clock.step(sel, [track(1, BLUE)])
    clock.step(sel, [track(1, BLUE)], eligible={})
    states = [clock.step(sel, [track(1, BLUE)]).state for _ in range(10)]
    assert states == [IDLE] * 10


def test_auto_lock_picks_the_most_central_person():
    sel, clock = TargetSelector(CFG), Clock()
    for _ in range(12):
        status = clock.step(sel, [track(1, BLUE, x=220), track(2, RED, x=285)])
    assert status.target_id == 2


def test_occluded_then_searching_then_lost_with_times():
    sel, clock = locked_on_blue()
    states = [clock.step(sel, [track(1, BLUE, visible=False)]).state for _ in range(40)]
    # unseen <= 1.0 s: occluded; then 2.0 s searching; then lost.
    assert states[:10] == [OCCLUDED] * 10
    assert states[10:30] == [SEARCHING] * 20
    assert states[30:] == [LOST] * 10
    status = clock.step(sel, [])
    assert status.target_id == 1 and status.track is None and status.since_s > 3.0


def test_reacquires_the_target_on_a_new_track_and_keeps_its_id():
    sel, clock = locked_on_blue()
    for _ in range(25):
        clock.step(sel, [])  # gone, searching
    relabelled = []

    def relabel(t: Track, old_id: int) -> None:
        relabelled.append((t.track_id, old_id))
        t.track_id = old_id

    first = clock.step(sel, [track(7, BLUE)], relabel=relabel)
    assert first.state == SEARCHING  # one good look is not enough
    second = clock.step(sel, [track(7, BLUE)], relabel=relabel)
    assert second.state == LOCKED and second.target_id == 1 and relabelled == [(7, 1)]


def test_a_look_alike_is_never_taken_for_the_target():
    sel, clock = locked_on_blue()
    for _ in range(100):
        status = clock.step(sel, [track(2, RED), track(3, GREY, x=400)])
        assert status.track is None
    assert status.state == LOST and status.target_id == 1


def test_the_targets_id_on_someone_else_is_refused():
    # The tracker swaps ids in a crossing: track 1 now carries the red woman.
    sel, clock = locked_on_blue()
    status = clock.step(sel, [track(1, RED)])
    assert status.track is None and status.state == OCCLUDED
    for _ in range(5):
        assert clock.step(sel, [track(1, RED)]).track is None
    # The real target turns up on a fresh track: re-acquired, even though id 1 is taken.
    clock.step(sel, [track(1, RED), track(9, BLUE, x=150)])
    status = clock.step(sel, [track(1, RED), track(9, BLUE, x=150)])
    assert status.state == LOCKED and status.track.track_id == 9


def test_two_candidates_alike_are_ambiguous_and_neither_is_taken():
    sel, clock = locked_on_blue()
    for _ in range(15):
        clock.step(sel, [])
    for _ in range(10):
        status = clock.step(sel, [track(4, BLUE, x=100), track(5, BLUE, x=500)])
    assert status.track is None


def test_the_own_track_returning_after_an_occlusion_is_locked_again():
    sel, clock = locked_on_blue()
    for _ in range(5):
        clock.step(sel, [track(1, BLUE, visible=False)])
    status = clock.step(sel, [track(1, BLUE)])
    assert status.state == LOCKED and status.track.track_id == 1


def test_select_locks_any_track_in_view_at_once():
    sel, clock = locked_on_blue()
    sel.select(2)
    status = clock.step(sel, [track(1, BLUE), track(2, RED, x=20)], eligible={})
    assert status.state == LOCKED and status.target_id == 2 and status.track.track_id == 2
    # The new model is the selected person's: blue is now the stranger.
    for _ in range(20):
        status = clock.step(sel, [track(1, BLUE), track(2, RED, x=20)])
    assert status.track.track_id == 2


def test_select_of_a_track_not_yet_describable_waits_for_its_view():
    sel, clock = locked_on_blue()
    sel.select(2)
    hidden = track(2, None, x=20)  # tracked, but cut by the edge: no appearance yet
    status = clock.step(sel, [track(1, BLUE), hidden], eligible={})
    assert status.target_id == 1
    status = clock.step(sel, [track(1, BLUE), track(2, RED, x=20)], eligible={})
    assert status.state == LOCKED and status.target_id == 2


def test_select_waits_at_most_select_wait_s():
    sel, clock = locked_on_blue()
    sel.select(2)
    for _ in range(int(SELECT_WAIT_S / DT) + 2):
        clock.step(sel, [track(1, BLUE), track(2, None, x=20)], eligible={})
    status = clock.step(sel, [track(1, BLUE), track(2, RED, x=20)], eligible={})
    assert status.target_id == 1  # the old request was dropped, not applied late


def test_select_of_an_unknown_id_changes_nothing():
    sel, clock = locked_on_blue()
    sel.select(42)
    status = clock.step(sel, [track(1, BLUE)])
    assert status.state == LOCKED and status.target_id == 1


def test_release_goes_idle_and_forgets_the_looks():
    sel, clock = locked_on_blue()
    sel.release()
    status = clock.step(sel, [track(1, BLUE)])
    assert status.state == IDLE and status.target_id == -1 and sel.model is None


def test_state_is_bounded():
    sel, clock = TargetSelector(CFG), Clock()
    for k in range(200):
        clock.step(sel, [track(1000 + k, BLUE)])  # a new id every frame never locks
    assert len(sel._eligible_since) <= 1


def test_model_learns_only_from_clean_views():
    sel, clock = locked_on_blue()
    before = sel.model.copy()
    partly = track(1, BLUE)
    partly.covered = 0.5  # another box covers half of it
    clock.step(sel, [partly])
    assert np.array_equal(sel.model, before)


@pytest.mark.parametrize(
    "kwargs",
    [{"lock_time_s": -1}, {"accept_similarity": 1.5}, {"reacquire_similarity": 0.1}],
)
def test_bad_config_is_named(kwargs):
    with pytest.raises(TrackingError, match=next(iter(kwargs)).split("_")[0]):
        TargetConfig(**kwargs)

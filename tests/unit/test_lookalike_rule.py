"""The look-alike rule (target.py): two people in one uniform. Appearance says "one of
these two"; motion and size say which, and when they cannot, the robot waits."""

import numpy as np
from person_following.boxes import tlwh_to_xyah
from person_following.detection import Detection
from person_following.tracking.appearance import AppearanceConfig
from person_following.tracking.kalman import KalmanFilter
from person_following.tracking.target import AMBIGUOUS, LOCKED, STATES, TargetConfig, TargetSelector
from person_following.tracking.tracker import TRACKED, Track

BINS = AppearanceConfig().bins
CFG = TargetConfig(lock_time_s=0.5, reacquire_frames=2)
DT = 1 / 15
WIDTH, HEIGHT = 640, 480
UNIFORM = np.zeros((3, BINS), np.float32)
UNIFORM[0, 1] = UNIFORM[1, 2] = UNIFORM[2, 3] = 1.0


def person(tid: int, center_x: float, height_px: float, top_px: float = 100.0) -> Track:
    """A track in the uniform whose box is ``height_px`` tall, width 0.3 x that."""
    w = 0.3 * height_px
    box = (center_x - w / 2, top_px, w, height_px)
    mean, cov = KalmanFilter().initiate(tlwh_to_xyah(box))
    t = Track(tid, mean, cov, state=TRACKED, hits=5)
    t.detection = Detection(tuple(box), 0.9)
    t.features = t.descriptor = UNIFORM.copy()
    return t


class Run:
    def __init__(self) -> None:
        self.sel = TargetSelector(CFG)
        self.now_s = 50.0

    def step(self, tracks: list[Track]):
        self.now_s += DT
        eligible = {t.track_id: abs(t.detection.center_x - 320) for t in tracks}
        return self.sel.update(tracks, eligible, self.now_s, WIDTH, None, HEIGHT)


def locked(run: Run, x: float = 320.0, h: float = 200.0) -> None:
    for _ in range(12):
        status = run.step([person(1, x, h)])
    assert status.state == LOCKED and status.target_id == 1


def test_ambiguous_is_a_documented_state():
    assert AMBIGUOUS in STATES


def test_her_id_handed_to_a_nearer_twin_is_refused():
    """The tracker gives her id to the twin who walks in front (bigger box, same
    clothes): the robot does not follow it, and she, still standing there, is taken back."""
    run = Run()
    locked(run)
    statuses = []
    for k in range(8):
        twin_x = 150 + 25 * k
        statuses.append(run.step([person(1, twin_x, 320), person(5, 320, 200)]))
    followed = [s.track.track_id if s.track else None for s in statuses]
    assert 1 not in followed  # never the twin wearing her id
    assert followed[-1] == 5 and statuses[-1].state == LOCKED  # her, by size and place


def test_appearance_alone_never_hands_her_over():
    """Hidden (no track of hers in view) while a same-clothes person walks past farther
    away: the best appearance match in the frame is the twin, and it is not taken."""
    run = Run()
    locked(run)
    for k in range(30):
        status = run.step([person(1, 320, 200), person(7, 80 + 4 * k, 120)])  # twin behind
    assert status.track is not None and status.track.track_id == 1
    for k in range(20):  # she is hidden; only the twin (smaller: farther) is in view
        status = run.step([person(7, 200 + 5 * k, 120)])
        assert status.track is None, "followed the look-alike"
        assert status.state == AMBIGUOUS


def test_two_that_both_fit_make_it_wait_then_motion_decides():
    run = Run()
    locked(run)
    run.step([person(1, 320, 200), person(9, 500, 200)])  # a twin at her distance
    # Side by side, both where she could be and her size: it cannot tell, it waits.
    status = run.step([person(1, 330, 200), person(9, 340, 200)])
    assert status.state == AMBIGUOUS and status.track is None
    # They part: the one continuing her motion (standing at ~320) is her.
    for _ in range(3):
        status = run.step([person(1, 322, 200), person(9, 560, 200)])
    assert status.state == LOCKED and status.track.track_id == 1


def test_without_a_look_alike_nothing_changes():
    """One person only, coming back after a short absence on another track: taken back
    by appearance as before (the rule holds only while two look alike)."""
    run = Run()
    locked(run)
    for _ in range(5):
        run.step([])
    statuses = [run.step([person(4, 420, 230)]) for _ in range(3)]
    assert statuses[-1].state == LOCKED and statuses[-1].track.track_id == 4


BACK = np.zeros((3, BINS), np.float32)
BACK[0, 5] = BACK[1, 2] = BACK[2, 3] = 1.0  # her back: another top, the same trousers


def test_her_back_becomes_a_view_of_its_own():
    """Locked on her front; she turns away and her own track shows another look (0.67
    alike: still accepted, not enough to blend into the front). After new_view_frames it
    is a view of hers, so a new track showing her back is taken as her."""
    run = Run()
    locked(run)
    back = person(1, 320, 200)
    back.features = BACK.copy()
    for _ in range(CFG.new_view_frames + 1):
        status = run.step([back])
    assert status.state == LOCKED
    assert len(run.sel.other_views) == 1
    assert run.sel._sim(BACK) > 0.99  # her back now matches a view outright
    for _ in range(10):
        run.step([])  # gone a moment
    again = person(8, 330, 200)
    again.features = BACK.copy()
    statuses = [run.step([again]) for _ in range(3)]
    assert statuses[-1].state == LOCKED and statuses[-1].track.track_id == 8


def test_no_new_view_is_learned_while_a_look_alike_is_about():
    run = Run()
    locked(run)
    back = person(1, 320, 200)
    back.features = BACK.copy()
    for k in range(CFG.new_view_frames + 3):
        run.step([back, person(6, 80 + 3 * k, 120)])  # a twin farther away, in view
    assert run.sel.other_views == []

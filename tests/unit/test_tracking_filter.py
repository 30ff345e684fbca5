"""The Kalman filter, box formats and assignment: stateless pieces, plain arrays."""

import numpy as np
import pytest
from person_following.boxes import covered_fraction, iou_matrix, tlwh_to_xyah, xyah_to_tlwh
from person_following.tracking.kalman import KalmanFilter
from person_following.tracking.matching import fuse_appearance, iou_cost, linear_assignment


def test_box_formats_round_trip():
    box = np.array([100.0, 50.0, 80.0, 200.0])
    xyah = tlwh_to_xyah(box)
    assert xyah == pytest.approx([140.0, 150.0, 0.4, 200.0])
    assert xyah_to_tlwh(xyah) == pytest.approx(box)


def test_iou_of_empty_inputs_has_the_right_shape():
    assert iou_matrix(np.zeros((0, 4)), np.zeros((3, 4))).shape == (0, 3)
    assert iou_matrix(np.zeros((2, 4)), np.zeros((0, 4))).shape == (2, 0)


def test_iou_values():
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[0, 0, 10, 10], [5, 0, 10, 10], [20, 20, 5, 5]])
    assert iou_matrix(a, b)[0] == pytest.approx([1.0, 50 / 150, 0.0])


def test_covered_fraction():
    boxes = np.array([[0, 0, 10, 10], [5, 0, 10, 10], [100, 100, 10, 10]])
    assert covered_fraction(boxes) == pytest.approx([0.5, 0.5, 0.0])
    assert covered_fraction(np.zeros((1, 4))) == pytest.approx([0.0])


def test_linear_assignment_empty_inputs_first():
    assert linear_assignment(np.zeros((0, 0)), 0.5) == ([], [], [])
    assert linear_assignment(np.zeros((0, 2)), 0.5) == ([], [], [0, 1])
    assert linear_assignment(np.zeros((3, 0)), 0.5) == ([], [0, 1, 2], [])


def test_linear_assignment_is_optimal_and_respects_the_threshold():
    cost = np.array([[0.1, 0.2], [0.15, 0.9], [0.8, 0.85]])
    matches, rows, cols = linear_assignment(cost, 0.5)
    # Greedy would take (0, 0) and leave row 1 unmatched; the optimum pairs both.
    assert matches == [(0, 1), (1, 0)] and rows == [2] and cols == []
    matches, rows, cols = linear_assignment(np.array([[0.6]]), 0.5)
    assert (matches, rows, cols) == ([], [0], [0])


def test_linear_assignment_tolerates_infinite_costs():
    matches, rows, cols = linear_assignment(np.array([[np.inf, 0.1], [np.inf, np.inf]]), 0.5)
    assert matches == [(0, 1)] and rows == [1] and cols == [0]


def test_fused_cost_never_matches_boxes_that_do_not_overlap():
    iou_c = iou_cost(np.array([[0, 0, 10, 10]]), np.array([[50, 50, 10, 10]]))
    fused = fuse_appearance(iou_c, np.zeros((1, 1)), 0.9)
    assert linear_assignment(fused, 0.99)[0] == []


def test_kalman_follows_a_constant_velocity_box():
    kf = KalmanFilter()
    box = np.array([100.0, 100.0, 50.0, 150.0])
    mean, cov = kf.initiate(tlwh_to_xyah(box))
    for _ in range(20):
        box = box + [5.0, 0.0, 0.0, 0.0]
        mean, cov = kf.predict(mean, cov)
        mean, cov = kf.update(mean, cov, tlwh_to_xyah(box))
    assert mean[4] == pytest.approx(5.0, abs=0.3)  # learned vx px/frame
    # Coasting (an occlusion): the prediction keeps moving at that speed.
    pred, pred_cov = kf.predict(mean, cov)
    assert pred[0] == pytest.approx(tlwh_to_xyah(box)[0] + 5.0, abs=0.5)
    assert np.trace(pred_cov) > np.trace(cov)  # and grows less certain
    # Stateless: the inputs are not modified.
    again, _ = kf.predict(mean, cov)
    assert again == pytest.approx(pred)


def test_kalman_covariance_stays_symmetric_positive_definite():
    kf = KalmanFilter()
    mean, cov = kf.initiate(np.array([320.0, 240.0, 0.4, 300.0]))
    rng = np.random.default_rng(0)
    for _ in range(200):
        mean, cov = kf.predict(mean, cov)
        z = mean[:4] + rng.normal(0, [3, 3, 0.01, 3])
        mean, cov = kf.update(mean, cov, z)
    assert np.allclose(cov, cov.T)
    assert np.all(np.linalg.eigvalsh(cov) > 0)

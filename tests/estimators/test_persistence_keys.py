"""The persistence filter recursion and the GTSAM key allocator."""

import numpy as np
import pytest

from tmm_prob.estimators.persistence import detection_update, miss_update, survival_predict


def test_detection_and_miss_updates_match_bayes_by_hand():
    # prior 0.9, P_M = 0.2, P_F = 0.05
    # detection: 0.9*0.8 / (0.9*0.8 + 0.1*0.05) = 0.72 / 0.725
    assert detection_update(0.9, 0.2, 0.05) == pytest.approx(0.72 / 0.725)
    # miss: 0.9*0.2 / (0.9*0.2 + 0.1*0.95) = 0.18 / 0.275
    assert miss_update(0.9, 0.2, 0.05) == pytest.approx(0.18 / 0.275)


def test_miss_multiplies_odds_by_likelihood_ratio_and_is_vectorised():
    p = np.array([0.5, 0.9, 0.99])
    out = miss_update(p, 0.2, 0.01)
    odds_ratio = (out / (1 - out)) / (p / (1 - p))
    np.testing.assert_allclose(odds_ratio, 0.2 / 0.99)


def test_survival_prediction_is_exponential_and_ignores_negative_dt():
    assert survival_predict(0.8, 10.0, 0.01) == pytest.approx(0.8 * np.exp(-0.1))
    assert survival_predict(0.8, -5.0, 0.01) == pytest.approx(0.8)


def test_probabilities_stay_strictly_inside_unit_interval():
    p = np.array([1.0, 0.0])
    for _ in range(50):
        p = miss_update(p, 0.01, 0.0)
    assert np.all(p > 0) and np.all(p < 1)
    assert np.all(np.isfinite(np.log(p / (1 - p))))


def test_key_allocator_never_repeats_and_labels_are_readable():
    from tmm_prob.estimators.keys import KeyAllocator, key_label

    keys = KeyAllocator()
    lms = [keys.landmark() for _ in range(100)]
    poses = [keys.pose() for _ in range(100)]
    assert len(set(lms + poses)) == 200
    assert key_label(lms[3]) == "l3" and key_label(poses[7]) == "x7"
    assert keys.counts == (100, 100)

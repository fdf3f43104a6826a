"""The paper's Algorithm 1, checked against hand-worked examples."""

import numpy as np
import pytest

from tmm_prob.errors import InputTypeError, NotInitializedError
from tmm_prob.estimators import DeterministicEstimator, Estimator, FactorGraphEstimator, FactorGraphParams
from tmm_prob.estimators.synthetic import look_at
from tmm_prob.observation import Observation, SensorView

from ..conftest import make_belief
from .test_factor_graph_stateful import BAD_KINDS, CENTRE, CLASSES, EDGE_INPUTS, POSITIONS, VIEWPOINTS


def obs(cls, xyz):
    return Observation(cls, np.asarray(xyz, float), np.eye(3) * 1e-4)


def make_estimator():
    b = make_belief(
        ["mug", "mug", "plate"],
        positions=[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [5.0, 5.0, 0.0]],
    )
    est = DeterministicEstimator()
    est.initialize(b)
    return est


def test_satisfies_protocol():
    assert isinstance(DeterministicEstimator(), Estimator)


def test_hand_worked_hungarian_not_greedy():
    est = make_estimator()
    # Detections at x = 0.9 and x = 2.5.  Greedy (nearest first) would give mug_0 -> 0.9 (0.9)
    # then mug_1 -> 2.5 (0.5): total 1.4.  Both are the same here, so construct the classic
    # counter-example: detections at 1.1 and -1.0.  Greedy takes mug_1 -> 1.1 (0.9) first,
    # leaving mug_0 -> -1.0 (1.0): total 1.9; optimal is mug_0 -> 1.1 (1.1) + mug_1 -> -1.0 (3.0)
    # = 4.1 — worse, so greedy and optimal agree.  Use 1.2 and 3.5 instead:
    #   optimal: mug_0 -> 1.2 (1.2) + mug_1 -> 3.5 (1.5) = 2.7
    #   greedy:  mug_1 -> 1.2 (0.8) first, then mug_0 -> 3.5 (3.5) = 4.3
    r = est.update([obs("mug", [1.2, 0, 0]), obs("mug", [3.5, 0, 0])], t=1.0)
    b = est.belief()
    np.testing.assert_allclose(b["mug_0"].mean, [1.2, 0, 0])
    np.testing.assert_allclose(b["mug_1"].mean, [3.5, 0, 0])
    assert r.assignments == [("mug_0", "match"), ("mug_1", "match")]
    assert b["mug_0"].last_seen == 1.0 and b["mug_0"].n_obs == 1
    # the unobserved plate keeps its place
    np.testing.assert_allclose(b["plate_0"].mean, [5, 5, 0])
    assert b["plate_0"].n_obs == 0 and b.t == 1.0


def test_single_detection_takes_the_nearest_instance():
    est = make_estimator()
    est.update([obs("mug", [1.9, 0.3, 0])], t=0.5)
    b = est.belief()
    np.testing.assert_allclose(b["mug_1"].mean, [1.9, 0.3, 0])
    np.testing.assert_allclose(b["mug_0"].mean, [0, 0, 0])


def test_more_detections_than_objects_leaves_extras_unassigned():
    est = make_estimator()
    r = est.update([obs("plate", [9, 9, 0]), obs("plate", [5.1, 5, 0])], t=2.0)
    assert r.assignments == [(None, "false_positive"), ("plate_0", "match")]
    np.testing.assert_allclose(est.belief()["plate_0"].mean, [5.1, 5, 0])
    assert est.stats["unassigned"] == 1


def test_bad_detections_are_skipped_and_counted():
    est = make_estimator()
    before = est.belief()
    r = est.update(
        [obs("cupboard", [1, 1, 1]), Observation("mug", np.array([np.nan, 0, 0]), np.eye(3)), "not an observation"],
        t=1.0,
    )
    assert [a for a in r.assignments] == [(None, "skipped")] * 3
    assert est.stats["skipped_unknown_class"] == 1
    assert est.stats["skipped_nan"] == 1
    assert est.stats["skipped_not_observation"] == 1
    assert est.stats.skipped() == 3
    np.testing.assert_array_equal(est.belief().positions(), before.positions())


def test_empty_frame_is_a_no_op():
    est = make_estimator()
    before = est.belief()
    r = est.update([], t=3.0)
    assert r.assignments == []
    np.testing.assert_array_equal(est.belief().positions(), before.positions())


def test_covariance_is_none_and_queries_need_initialize():
    est = DeterministicEstimator()
    with pytest.raises(NotInitializedError, match="initialize"):
        est.belief()
    with pytest.raises(InputTypeError, match="BeliefState"):
        est.initialize([1, 2, 3])
    est = make_estimator()
    assert est.covariance("mug_0") is None
    assert all(o.cov is None for o in est.belief().objects())
    with pytest.raises(KeyError, match="nope"):
        est.covariance("nope")


def test_floor_plane_assignment():
    b = make_belief(["mug", "mug"], positions=[[0, 0, 0.0], [0.5, 0, 2.0]])
    est = DeterministicEstimator(dims=2)
    est.initialize(b)
    # in 3-D this detection is nearer mug_1 (z = 2); on the floor plane nearer mug_0
    est.update([obs("mug", [0.1, 0, 1.9])], t=0)
    np.testing.assert_allclose(est.belief()["mug_0"].mean, [0.1, 0, 1.9])


# ---------------------------------------------------------------- bad input, as the factor graph screens it
def _bad_inputs():
    """The bad observations of the factor graph's tests, by name (located at the first object's place)."""
    T, x = look_at(VIEWPOINTS[0], CENTRE), POSITIONS[0].copy()
    cases = {name: make(T, x.copy(), np.nan) for name, make in BAD_KINDS.items()}
    cases.update({name: o for name, (o, _) in EDGE_INPUTS.items()})
    return cases


#: The defects Algorithm 1 can see: it reads an observation's type, class and location, nothing else.
SHARED_DEFECTS = {
    "non-finite mean", "mean of shape (2,)", "mean of shape (4,)", "mean too large for a float", "unknown class",
    "class None", "class a list", "class an array", "not an Observation (None)", "not an Observation (str)",
    "not an Observation (dict)",
}


def _skip_keys(stats):
    return {k: v for k, v in stats.items() if k.startswith("skipped")}


@pytest.mark.parametrize("name", sorted(_bad_inputs()))
def test_bad_observations_are_skipped_under_the_factor_graphs_counters(name):
    """A defect in a field both estimators read is skipped and counted under the same key by both; a defect in a
    field only the factor graph reads (covariances, camera-frame measurement, pixel count) is no reason for
    Algorithm 1 to skip the observation, and it uses it."""
    bad = _bad_inputs()[name]
    fg = FactorGraphEstimator(FactorGraphParams(detection_area50_px=0.0))
    fg.initialize(make_belief(CLASSES, positions=POSITIONS, covs=0.05))
    det = DeterministicEstimator()
    det.initialize(make_belief(CLASSES, positions=POSITIONS))
    assert fg.update([bad], 1.0).assignments == [(None, "skipped")]
    fg_keys = _skip_keys(fg.stats)
    assert sum(fg_keys.values()) == 1
    r = det.update([bad], 1.0)  # never raises
    if name in SHARED_DEFECTS:
        assert r.assignments == [(None, "skipped")]
        assert _skip_keys(det.stats) == fg_keys and det.stats.skipped() == 1
    else:
        assert r.assignments[0][1] == "match" and det.stats.skipped() == 0


def test_a_sensor_view_of_any_kind_is_ignored():
    est = make_estimator()
    for sensor in (SensorView(None, "identity", None, "flat", "far"), "not a sensor view"):
        r = est.update([obs("mug", [0.1, 0, 0])], t=1.0, sensor=sensor)
        assert r.assignments == [("mug_0", "match")]
    assert est.stats.skipped() == 0


@pytest.mark.parametrize("t", [float("nan"), float("inf"), "soon", None])
def test_a_bad_time_skips_the_frame_in_both_estimators(t):
    """A frame with a non-finite or non-numeric ``t`` is skipped and counted the same way by both."""
    for est in (make_estimator(), FactorGraphEstimator()):
        if isinstance(est, FactorGraphEstimator):
            est.initialize(make_belief(["mug", "mug", "plate"], rng=np.random.default_rng(1)))
        before = est.belief().to_dict()
        r = est.update([obs("mug", [1.0, 1.0, 0.8])], t)
        assert r.assignments == [(None, "skipped")]
        assert est.stats["skipped_bad_time"] == 1 and est.stats["frames"] == 0
        assert est.belief().to_dict() == before


def test_a_late_frame_never_turns_the_belief_time_back_in_either_estimator():
    for est in (make_estimator(), FactorGraphEstimator()):
        if isinstance(est, FactorGraphEstimator):
            est.initialize(make_belief(["mug", "mug", "plate"], rng=np.random.default_rng(1), t=0.0))
        est.update([], 2.0)
        est.update([obs("mug", [1.0, 1.0, 0.8])], 1.0)
        assert est.belief().t == 2.0

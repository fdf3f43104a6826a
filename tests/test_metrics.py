import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tmm_prob.belief import BeliefState, GaussianComponent, ObjectBelief
from tmm_prob.errors import InputTypeError, ValidationError
from tmm_prob.metrics import (
    calibration_curve,
    class_assignment,
    coverage,
    detection_scores,
    expected_smcc,
    predicted_smcc,
    gospa,
    nees,
    nll,
    smcc,
    smcc_per_object,
)

from .conftest import make_belief

CLASSES = ["mug", "plate", "book"]


@st.composite
def belief_pairs(draw, max_per_class=4):
    """Two beliefs over the same classes and counts, random positions."""
    counts = [draw(st.integers(0, max_per_class)) for _ in CLASSES]
    if sum(counts) == 0:
        counts[0] = 1
    classes = [c for c, n in zip(CLASSES, counts) for _ in range(n)]
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    a = make_belief(classes, rng=rng)
    b = make_belief(classes, rng=rng)
    return a, b


def brute_force_smcc(a: BeliefState, b: BeliefState, dims=3) -> float:
    total = 0.0
    ga, gb = a.by_class(), b.by_class()
    for cls, objs in ga.items():
        pa = np.array([o.mean[:dims] for o in objs])
        pb = np.array([o.mean[:dims] for o in gb[cls]])
        total += min(
            sum(np.linalg.norm(pa[i] - pb[j]) for i, j in enumerate(perm))
            for perm in itertools.permutations(range(len(pb)))
        )
    return total


@settings(max_examples=60, deadline=None)
@given(belief_pairs())
def test_smcc_symmetric(pair):
    a, b = pair
    assert smcc(a, b) == pytest.approx(smcc(b, a), rel=1e-12, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(belief_pairs())
def test_smcc_zero_for_identical(pair):
    a, _ = pair
    assert smcc(a, a.copy()) == 0.0


@settings(max_examples=60, deadline=None)
@given(belief_pairs(), st.randoms(use_true_random=False))
def test_smcc_invariant_to_permuting_instances(pair, rnd):
    a, b = pair
    # permute the positions among instances of each class in b (ids keep their order)
    pos = b.positions()
    labels = b.class_labels()
    for cls in set(labels):
        idx = [k for k, c in enumerate(labels) if c == cls]
        shuffled = idx[:]
        rnd.shuffle(shuffled)
        pos[idx] = pos[shuffled]
    b2 = BeliefState.from_arrays(b.ids, labels, pos)
    assert smcc(a, b2) == pytest.approx(smcc(a, b), rel=1e-9, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(belief_pairs(), st.sampled_from([2, 3]))
def test_smcc_equals_brute_force(pair, dims):
    a, b = pair
    assert smcc(a, b, dims=dims) == pytest.approx(brute_force_smcc(a, b, dims), rel=1e-9, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(belief_pairs(), st.randoms(use_true_random=False))
def test_smcc_never_above_any_other_matching(pair, rnd):
    a, b = pair
    # any other 1:1 within-class matching: a random permutation per class
    other = 0.0
    gb = b.by_class()
    for cls, objs in a.by_class().items():
        cand = gb[cls][:]
        rnd.shuffle(cand)
        other += sum(float(np.linalg.norm(x.mean - y.mean)) for x, y in zip(objs, cand))
    assert smcc(a, b) <= other + 1e-9


def test_smcc_hand_example_and_per_object():
    a = make_belief(["mug", "mug", "plate"], positions=[[0, 0, 0], [1, 0, 0], [5, 5, 0]])
    b = make_belief(["mug", "mug", "plate"], positions=[[1, 0, 0], [0, 0, 3], [5, 5, 4]])
    # mugs: (0->(0,0,3)? no) best: a0->b1 (3) + a1->b0 (0) = 3, or a0->b0 (1) + a1->b1 (sqrt 10) = 4.16
    assert smcc(a, b) == pytest.approx(3.0 + 4.0)
    assert smcc_per_object(a, b) == pytest.approx(7.0 / 3)
    assert smcc(a, b, dims=2) == pytest.approx(0.0 + 0.0 + 1.0 * 0)  # floor plane: mugs match exactly
    assert class_assignment(a, b) == {"mug_0": "mug_1", "mug_1": "mug_0", "plate_0": "plate_0"}


def test_smcc_unequal_classes():
    a = make_belief(["mug", "mug", "plate"], positions=[[0, 0, 0], [1, 0, 0], [5, 5, 0]])
    b = make_belief(["mug", "book"], positions=[[0, 0, 0], [9, 9, 9]])
    with pytest.raises(ValidationError, match="class 'mug' has 2 objects in a and 1 in b"):
        smcc(a, b)
    # one mug unmatched, plate unmatched, book unmatched: 3 x 2 m
    assert smcc(a, b, unmatched_cost=2.0) == pytest.approx(6.0)
    with pytest.raises(ValidationError, match="unmatched_cost"):
        smcc(a, b, unmatched_cost=-1)
    with pytest.raises(ValidationError, match="dims"):
        smcc(a, a, dims=4)
    with pytest.raises(TypeError, match="BeliefState"):
        smcc(a, [1, 2])


def test_gospa_decomposition():
    est = make_belief(["mug", "mug", "plate"], positions=[[0, 0, 0], [10, 0, 0], [0, 0, 0]])
    truth = make_belief(["mug", "book"], positions=[[0.5, 0, 0], [3, 3, 3]])
    r = gospa(est, truth, c=2.0, p=2.0)
    # mug_0 <-> truth mug at 0.5 m; far mug is false; plate is false; book is missed
    assert r.n_assigned == 1 and r.n_false == 2 and r.n_missed == 1
    assert r.localisation == pytest.approx(0.25)
    assert r.false == pytest.approx(2 * 2.0**2 / 2)
    assert r.missed == pytest.approx(2.0**2 / 2)
    assert r.total == pytest.approx((0.25 + 4.0 + 2.0) ** 0.5)
    # identical sets: zero
    assert gospa(truth, truth.copy()).total == 0.0
    # beyond the cut-off a pair is missed + false
    far = make_belief(["mug"], positions=[[5, 0, 0]])
    near = make_belief(["mug"], positions=[[0, 0, 0]])
    r2 = gospa(far, near, c=1.0, p=1.0)
    assert (r2.n_assigned, r2.n_missed, r2.n_false) == (0, 1, 1) and r2.total == pytest.approx(1.0)
    with pytest.raises(ValidationError, match="p must"):
        gospa(far, near, p=0.5)


def _sampled_truth(est: BeliefState, rng) -> BeliefState:
    pos = np.array([rng.multivariate_normal(o.mean, o.cov) for o in est.objects()])
    return BeliefState.from_arrays(est.ids, est.class_labels(), pos)


def test_coverage_and_nees_of_a_calibrated_belief():
    rng = np.random.default_rng(3)
    n = 400
    covs = np.array([np.diag(rng.uniform(0.01, 0.1, 3)) for _ in range(n)])
    est = make_belief(["mug"] * n, covs=covs, rng=rng)
    truth = _sampled_truth(est, rng)
    cov95 = coverage(est, truth, 0.95)
    assert 0.92 <= cov95 <= 0.98
    assert 2.6 <= nees(est, truth) <= 3.4
    # an over-confident belief (covariances / 10) covers far less
    tight = BeliefState.from_arrays(est.ids, est.class_labels(), est.positions(), covs / 10)
    assert coverage(tight, truth, 0.95) < 0.6
    nominal, observed = calibration_curve(est, truth, levels=np.array([0.5, 0.9]))
    np.testing.assert_allclose(observed, nominal, atol=0.06)
    assert np.isfinite(nll(est, truth))


def test_mixture_coverage_uses_both_components():
    comp = (GaussianComponent(0.5, [0, 0, 0], np.eye(3) * 0.01), GaussianComponent(0.5, [5, 0, 0], np.eye(3) * 0.01))
    est = BeliefState([ObjectBelief("a", "mug", [0, 0, 0], np.eye(3) * 0.01, components=comp)])
    at_second = BeliefState([ObjectBelief("a", "mug", [5, 0.05, 0])])
    between = BeliefState([ObjectBelief("a", "mug", [2.5, 0, 0])])
    rng = np.random.default_rng(0)
    assert coverage(est, at_second, rng=rng) == 1.0
    assert coverage(est, between, rng=rng) == 0.0


def test_expected_smcc():
    rng = np.random.default_rng(1)
    est = make_belief(["mug", "plate"], positions=[[0, 0, 0], [1, 1, 1]], covs=1e-6)
    mean, std = expected_smcc(est, est.copy(), n_samples=50, rng=rng)
    assert mean < 1e-4 and std < 1e-4
    # deterministic belief: spread is zero and the value equals SMCC
    det = make_belief(["mug", "plate"], positions=[[0, 0, 0], [1, 1, 1]])
    truth = make_belief(["mug", "plate"], positions=[[1, 0, 0], [1, 1, 1]])
    m, s = expected_smcc(det, truth, n_samples=5)
    assert m == pytest.approx(smcc_per_object(det, truth)) and s == 0.0
    # a mixture half at the truth and half 4 m away: expected SMCC per object ~ 4 * 0.5 / 1
    comp = (GaussianComponent(0.5, [1, 0, 0], np.eye(3) * 1e-8), GaussianComponent(0.5, [5, 0, 0], np.eye(3) * 1e-8))
    mix = BeliefState([ObjectBelief("mug_0", "mug", [1, 0, 0], np.eye(3) * 1e-8, components=comp)])
    m, s = expected_smcc(mix, make_belief(["mug"], positions=[[1, 0, 0]]), n_samples=4000, rng=rng)
    assert m == pytest.approx(2.0, abs=0.15) and s == pytest.approx(2.0, abs=0.1)


def test_predicted_smcc_is_the_error_the_belief_expects_of_its_point_estimate():
    rng = np.random.default_rng(2)
    # a mixture 0.7 at the mean, 0.3 at 4 m: the point estimate is wrong by 4 m with probability 0.3
    comp = (GaussianComponent(0.7, [1, 0, 0], np.eye(3) * 1e-8), GaussianComponent(0.3, [5, 0, 0], np.eye(3) * 1e-8))
    mix = BeliefState([ObjectBelief("mug_0", "mug", [1, 0, 0], np.eye(3) * 1e-8, components=comp),
                       ObjectBelief("plate_0", "plate", [0, 0, 0], np.eye(3) * 1e-8)])
    m, s = predicted_smcc(mix, n_samples=4000, rng=rng)
    assert m == pytest.approx(4.0 * 0.3 / 2, abs=0.05)
    assert s == pytest.approx(2.0 * np.sqrt(0.3 * 0.7), abs=0.05)
    # an isotropic Gaussian of sigma 0.1 m: E|x - mu| = 0.1 * 2 sqrt(2 / pi) (the chi distribution with 3 dof)
    g = make_belief(["mug"], positions=[[0, 0, 0]], covs=0.1)
    m, _ = predicted_smcc(g, n_samples=20000, rng=rng)
    assert m == pytest.approx(0.1 * 2 * np.sqrt(2 / np.pi), rel=0.02)
    # no covariance: it predicts no error; objects of one class are interchangeable
    det = make_belief(["mug", "mug"], positions=[[0, 0, 0], [1, 0, 0]])
    assert predicted_smcc(det, n_samples=3) == (0.0, 0.0)
    with pytest.raises(InputTypeError, match="estimate"):
        predicted_smcc({"mug": 1})


def test_detection_scores():
    s = detection_scores({"a", "b", "c"}, {"b", "c", "d", "e"})
    assert (s.true_positives, s.false_positives, s.false_negatives) == (2, 1, 2)
    assert s.precision == pytest.approx(2 / 3) and s.recall == pytest.approx(0.5)
    assert s.f1 == pytest.approx(2 * (2 / 3) * 0.5 / (2 / 3 + 0.5))
    empty = detection_scores(set(), set())
    assert empty.precision == empty.recall == 1.0


def test_large_classes_use_the_assignment_solver_and_match_brute_force():
    rng = np.random.default_rng(7)
    a = make_belief(["mug"] * 6 + ["plate"] * 5, rng=rng)
    b = make_belief(["mug"] * 6 + ["plate"] * 5, rng=rng)
    assert smcc(a, b) == pytest.approx(brute_force_smcc(a, b), rel=1e-9)


def test_expected_smcc_equals_the_mean_over_its_own_samples():
    # the batched evaluation must agree with scoring each sample on its own
    rng = np.random.default_rng(5)
    est = make_belief(["mug", "mug", "mug", "plate", "book"], covs=0.3, rng=rng)
    truth = make_belief(["mug", "mug", "mug", "plate", "book"], rng=rng)
    m, s = expected_smcc(est, truth, n_samples=200, rng=np.random.default_rng(1), per_object=False)
    draw = np.random.default_rng(1)
    vals = []
    samples = np.repeat(est.positions()[None], 200, axis=0)
    for k, o in enumerate(est.objects()):
        samples[:, k] = o.mean + np.einsum(
            "nij,nj->ni", np.linalg.cholesky(np.repeat(o.cov[None], 200, 0)), draw.standard_normal((200, 3))
        )
    for smp in samples:
        vals.append(smcc(BeliefState.from_arrays(est.ids, est.class_labels(), smp), truth))
    assert m == pytest.approx(np.mean(vals), rel=1e-9) and s == pytest.approx(np.std(vals), rel=1e-9)

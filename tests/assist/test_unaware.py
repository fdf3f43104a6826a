import numpy as np
import pytest

from tmm_prob.assist.unaware import UnawareParams, probability_belief_wrong, unaware_objects
from tmm_prob.belief import BeliefState, GaussianComponent, ObjectBelief
from tmm_prob.errors import InputTypeError, ValidationError


def _b(rows, cov=None):
    return BeliefState([ObjectBelief(i, c, p, cov) for i, c, p in rows])


def test_deterministic_rule_hand_example():
    robot = _b([("mug_0", "mug", [0, 0, 0]), ("mug_1", "mug", [5, 0, 0]), ("book_0", "book", [2, 2, 0]),
                ("plate_0", "plate", [9, 9, 0])])
    # The person believes in one mug near mug_1 only, the book 0.5 m off, no plate at all.
    human = _b([("mug_0", "mug", [5.3, 0, 0]), ("mug_1", "mug", [8, 0, 0]), ("book_0", "book", [2.5, 2, 0])])
    out = unaware_objects(robot, human, UnawareParams(distance_threshold_m=1.0))
    assert [u.id for u in out] == ["mug_0", "plate_0"]
    assert out[0].nearest_believed_m == pytest.approx(5.3)
    assert out[1].nearest_believed_m == np.inf
    assert all(u.p_wrong == 1.0 for u in out)


def test_threshold_is_strict_and_missing_objects_are_skipped():
    robot = BeliefState([ObjectBelief("a", "mug", [1.0, 0, 0]), ObjectBelief("b", "cup", [0, 0, 0], status="missing")])
    human = _b([("a", "mug", [0, 0, 0])])
    assert unaware_objects(robot, human, UnawareParams(distance_threshold_m=1.0)) == []
    assert [u.id for u in unaware_objects(robot, human, UnawareParams(distance_threshold_m=0.99))] == ["a"]


def test_probabilistic_equals_deterministic_without_uncertainty(rng):
    classes = ["mug", "mug", "book", "plate", "towel"] * 3
    pos_r = rng.uniform(0, 6, (len(classes), 3))
    pos_h = pos_r + rng.normal(0, 1.2, pos_r.shape)
    robot = BeliefState([ObjectBelief(f"o{k}", c, p) for k, (c, p) in enumerate(zip(classes, pos_r))])
    human = BeliefState([ObjectBelief(f"o{k}", c, p) for k, (c, p) in enumerate(zip(classes, pos_h))])
    det = unaware_objects(robot, human, UnawareParams(rule="deterministic"))
    prob = unaware_objects(robot, human, UnawareParams(rule="probabilistic"))
    assert [u.id for u in det] == [u.id for u in prob]
    assert 0 < len(det) < len(classes)


def test_probabilistic_isotropic_matches_noncentral_chi2():
    from scipy.stats import ncx2

    d, s_r, s_h, off = 1.0, 0.3, 0.4, 0.8
    robot = ObjectBelief("m", "mug", [0, 0, 0], np.eye(3) * s_r**2)
    human = ObjectBelief("m", "mug", [off, 0, 0], np.eye(3) * s_h**2)
    z = np.random.default_rng(1).standard_normal((200_000, 3))
    s2 = s_r**2 + s_h**2
    expected = 1.0 - ncx2.cdf(d**2 / s2, df=3, nc=off**2 / s2)
    assert probability_belief_wrong(robot, [human], d, z) == pytest.approx(expected, abs=5e-3)


def test_covariance_and_p_seen_change_the_decision():
    robot = BeliefState([ObjectBelief("m", "mug", [0, 0, 0], np.eye(3) * 0.01)])
    # Mean 0.9 m away: inside 1 m, so deterministic says "aware" ...
    tight = BeliefState([ObjectBelief("m", "mug", [0.9, 0, 0], np.eye(3) * 0.01)])
    loose = BeliefState([ObjectBelief("m", "mug", [0.9, 0, 0], np.eye(3) * 1.0)])
    p = UnawareParams(rule="probabilistic", probability_threshold=0.5)
    assert unaware_objects(robot, tight, p) == []
    # ... but a person whose belief is that vague is probably wrong.
    out = unaware_objects(robot, loose, p)
    assert [u.id for u in out] == ["m"] and out[0].p_wrong > 0.5
    # A high p_seen (seen where the robot knows it is) makes the same vague belief right again.
    seen = BeliefState([ObjectBelief("m", "mug", [0.9, 0, 0], np.eye(3) * 1.0, p_seen=0.9)])
    assert unaware_objects(robot, seen, p) == []
    # The mixture form: weight 0.9 at the old place far away -> unaware.
    mix = BeliefState([ObjectBelief("m", "mug", [5, 0, 0], np.eye(3) * 0.01, p_seen=0.1, components=(
        GaussianComponent(0.9, [5, 0, 0], np.eye(3) * 0.01), GaussianComponent(0.1, [0, 0, 0], np.eye(3) * 0.01)))])
    out = unaware_objects(robot, mix, p)
    assert out and out[0].p_wrong == pytest.approx(0.9, abs=0.02)


def test_same_seed_same_result_and_input_checks():
    robot = BeliefState([ObjectBelief("m", "mug", [0, 0, 0], np.eye(3) * 0.2)])
    human = BeliefState([ObjectBelief("m", "mug", [1, 0, 0], np.eye(3) * 0.2)])
    p = UnawareParams(rule="probabilistic", probability_threshold=0.1, seed=3)
    assert unaware_objects(robot, human, p)[0].p_wrong == unaware_objects(robot, human, p)[0].p_wrong
    with pytest.raises(InputTypeError, match="robot must be a BeliefState"):
        unaware_objects([], human)
    with pytest.raises(ValidationError, match="rule must be one of"):
        UnawareParams(rule="fuzzy")
    with pytest.raises(ValidationError, match="distance_threshold_m"):
        UnawareParams(distance_threshold_m=-1)
    with pytest.raises(ValidationError, match="probability_threshold must be < 1"):
        UnawareParams(probability_threshold=1.0)

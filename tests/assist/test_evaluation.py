from collections import Counter

import numpy as np
import pytest

from tmm_prob.assist.activities import ActivityMap
from tmm_prob.assist.evaluation import (
    Query,
    SyntheticParams,
    checkpoint_indices,
    evaluate,
    fit_threshold,
    precision_recall_f1,
    queries_from_checkpoints,
    synthetic_checkpoints,
    synthetic_queries,
)
from tmm_prob.assist.reasoners import BaseReasoner, RandomReasoner
from tmm_prob.belief import BeliefState, ObjectBelief
from tmm_prob.errors import ValidationError

AMAP = ActivityMap(
    object_classes=("plate", "mug", "book", "remote", "towel"),
    display_names={},
    activities={"dishes": frozenset({"plate", "mug"}), "reading": frozenset({"book"}), "tv": frozenset({"remote"})},
)


class TableReasoner(BaseReasoner):
    """Scores from a fixed table (activity, class) -> score: the evaluation is tested, not a model."""

    name = "table"

    def __init__(self, table, threshold=0.5):
        super().__init__(threshold, AMAP)
        self.table = table

    def score(self, activity, objects):
        return np.array([self.table.get((activity, c), 0.0) for c in objects])


def test_precision_recall_f1_counts():
    assert precision_recall_f1(3, 1, 2) == pytest.approx((0.75, 0.6, 6 / 9))
    assert precision_recall_f1(0, 0, 0) == (0.0, 0.0, 0.0)
    with pytest.raises(ValidationError, match="fp must be >= 0"):
        precision_recall_f1(1, -1, 0)


def test_micro_average_over_queries_hand_computed():
    table = {("dishes", "plate"): 0.9, ("dishes", "mug"): 0.2, ("dishes", "towel"): 0.7,
             ("reading", "book"): 0.8, ("reading", "mug"): 0.6, ("tv", "remote"): 0.1}
    r = TableReasoner(table)
    queries = [
        Query("dishes", ("plate", "mug", "towel", "plate")),  # chosen plate, towel, plate: TP 2, FP 1, FN 1 (mug)
        Query("reading", ("book", "mug")),                   # chosen both: TP 1, FP 1
        Query("tv", ("remote", "towel")),                   # none chosen: FN 1
    ]
    res = evaluate(r, queries, AMAP, cross_validate=False)
    o = res.overall
    assert (o.tp, o.fp, o.fn, o.n_queries) == (3, 2, 2, 3)
    assert o.precision == pytest.approx(3 / 5) and o.recall == pytest.approx(3 / 5) and o.f1 == pytest.approx(0.6)
    assert (res.per_activity["dishes"].tp, res.per_activity["dishes"].fp, res.per_activity["dishes"].fn) == (2, 1, 1)
    assert res.per_activity["tv"].f1 == 0.0 and res.per_activity["reading"].precision == pytest.approx(0.5)
    assert not res.cross_validated and set(res.thresholds.values()) == {0.5}


def test_fit_threshold_maximises_f1():
    scores = [np.array([0.9, 0.8, 0.3, 0.1]), np.array([0.7, 0.2])]
    labels = [np.array([True, True, False, False]), np.array([True, False])]
    th = fit_threshold(scores, labels)
    assert 0.3 < th <= 0.7


def test_leave_one_activity_out_never_uses_the_scored_activity():
    # "tv" alone would want a threshold below 0.1; the other activities want ~0.5.
    table = {("dishes", "plate"): 0.9, ("dishes", "mug"): 0.8, ("dishes", "towel"): 0.3,
             ("reading", "book"): 0.7, ("reading", "mug"): 0.2, ("tv", "remote"): 0.05, ("tv", "towel"): 0.01}
    r = TableReasoner(table)
    queries = [Query("dishes", ("plate", "mug", "towel")), Query("reading", ("book", "mug")),
               Query("tv", ("remote", "towel"))]
    res = evaluate(r, queries, AMAP, cross_validate=True)
    assert res.cross_validated
    assert res.thresholds["tv"] > 0.2  # fitted on dishes + reading only
    assert res.per_activity["tv"].tp == 0 and res.per_activity["tv"].fn == 1
    # In-sample tuning would have been flattering: the honest score is lower.
    fitted_on_all = fit_threshold([r.score(q.activity, q.objects) for q in queries],
                                  [np.array([AMAP.relevant(q.activity, c) for c in q.objects]) for q in queries])
    in_sample = evaluate(TableReasoner(table, fitted_on_all), queries, AMAP, cross_validate=False)
    assert res.overall.f1 <= in_sample.overall.f1


def test_checkpoint_indices_evenly_spaced():
    assert checkpoint_indices(60, 6) == [9, 19, 29, 39, 49, 59]
    assert checkpoint_indices(3, 6) == [0, 1, 2]
    with pytest.raises(ValidationError):
        checkpoint_indices(0)


def test_queries_from_checkpoints_and_synthetic_generator_are_seeded(activity_map):
    robot = BeliefState([ObjectBelief("plate_0", "plate", [0, 0, 0]), ObjectBelief("book_0", "book", [3, 0, 0])])
    human = BeliefState([ObjectBelief("plate_0", "plate", [4, 0, 0]), ObjectBelief("book_0", "book", [3, 0, 0])])
    stats = Counter()
    qs = queries_from_checkpoints([(robot, human), (robot, robot)], ["dishes", "tv"], stats=stats)
    assert [(q.activity, q.objects) for q in qs] == [("dishes", ("plate",)), ("tv", ("plate",))]
    assert stats["empty_checkpoints"] == 1
    p = SyntheticParams(n_episodes=2, n_checkpoints=3)
    a = synthetic_queries(activity_map, p, seed=5)
    b = synthetic_queries(activity_map, p, seed=5)
    c = synthetic_queries(activity_map, p, seed=6)
    assert a == b and a != c
    assert {q.activity for q in a} == set(activity_map.activities)
    eps = synthetic_checkpoints(activity_map, p, seed=5)
    assert len(eps) == 2 and all(len(e) == 3 for e in eps)
    # unaware sets can only change as time goes on; by the last checkpoint some objects moved unseen
    assert sum(len(q.objects) for q in a) > 0


def test_random_reasoner_seeded_and_near_half(activity_map):
    qs = synthetic_queries(activity_map, SyntheticParams(n_episodes=2), seed=0)
    r1 = evaluate(RandomReasoner(seed=1, activity_map=activity_map), qs, activity_map)
    r2 = evaluate(RandomReasoner(seed=1, activity_map=activity_map), qs, activity_map)
    assert r1.overall == r2.overall and not r1.cross_validated
    assert 0.35 < r1.overall.recall < 0.65
    with pytest.raises(ValidationError, match="not in the activity map"):
        evaluate(RandomReasoner(seed=1, activity_map=activity_map), [Query("juggling", ("mug",))], activity_map)


def test_fit_threshold_equals_brute_force(rng):
    for _ in range(20):
        n = int(rng.integers(2, 40))
        s = np.round(rng.random(n), 2)  # ties on purpose
        y = rng.random(n) < 0.3
        y[0] = True
        th = fit_threshold([s[:n // 2], s[n // 2:]], [y[:n // 2], y[n // 2:]])
        best = max(precision_recall_f1(int(np.sum((s >= t) & y)), int(np.sum((s >= t) & ~y)),
                                       int(np.sum((s < t) & y)))[2] for t in np.r_[s, s.max() + 1])
        got = precision_recall_f1(int(np.sum((s >= th) & y)), int(np.sum((s >= th) & ~y)), int(np.sum((s < th) & y)))
        assert got[2] == pytest.approx(best)
    with pytest.raises(ValidationError, match="must match"):
        fit_threshold([np.array([0.1, 0.2])], [np.array([True])])

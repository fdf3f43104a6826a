"""Scoring relevance reasoners: queries from episode checkpoints, precision / recall / F1, honest tuning.

A *query* is one (checkpoint, activity) pair: the activity, and the classes of
the objects the person is unaware of at that checkpoint (one entry per
object, so two unaware mugs count twice).  A reasoner answers every query; an
answer is scored object by object against the activity map (an object is
relevant when its class is listed for the activity).  As in the paper's
Table II, true positives, false positives and false negatives are summed
over all queries (micro average) before precision, recall and F1 are formed;
the same is reported per activity.  ``0 / 0`` is reported as 0.

Honest tuning: a reasoner with a continuous score has its threshold chosen by
leave-one-activity-out cross-validation — for each activity, the threshold
that maximises micro-F1 on the queries of the *other* activities is applied to
that activity's queries.  No threshold is ever fitted on the activity it
scores.  Reasoners that answer yes/no (LLM, random) are not tuned.

Queries come either from real checkpoints — a sequence of
``(β_robot, β̂_human)`` pairs, e.g. those an episode run saves — or, until
simulated episodes exist, from :func:`synthetic_checkpoints`, a seeded
generator of household belief pairs in which objects are relocated and the
person sees some of the moves.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..belief import BeliefState, GaussianComponent, ObjectBelief
from ..errors import InputTypeError, ValidationError
from .activities import ActivityMap
from .reasoners import BaseReasoner, ReasonerError
from .unaware import UnawareParams, unaware_objects

__all__ = [
    "Query",
    "Scores",
    "EvaluationResult",
    "SyntheticParams",
    "precision_recall_f1",
    "checkpoint_indices",
    "queries_from_checkpoints",
    "synthetic_checkpoints",
    "synthetic_queries",
    "fit_threshold",
    "evaluate",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Query:
    """One query: an activity and the classes of the unaware objects (one entry per object)."""

    activity: str
    objects: tuple[str, ...]
    source: str = ""


@dataclass(frozen=True)
class Scores:
    """Micro-averaged counts and figures."""

    tp: int
    fp: int
    fn: int
    n_queries: int

    @property
    def precision(self) -> float:
        return precision_recall_f1(self.tp, self.fp, self.fn)[0]

    @property
    def recall(self) -> float:
        return precision_recall_f1(self.tp, self.fp, self.fn)[1]

    @property
    def f1(self) -> float:
        return precision_recall_f1(self.tp, self.fp, self.fn)[2]

    def to_dict(self) -> dict[str, Any]:
        return {
            "precision": self.precision,
            "recall": self.recall,
            "f1": self.f1,
            "tp": self.tp,
            "fp": self.fp,
            "fn": self.fn,
            "n_queries": self.n_queries,
        }


@dataclass
class EvaluationResult:
    """The evaluation of one reasoner.

    Attributes
    ----------
    reasoner : str
    overall : Scores
        Summed over all queries.
    per_activity : dict of str -> Scores
    thresholds : dict of str -> float
        The threshold applied to each activity's queries (fitted on the others
        under cross-validation; the reasoner's fixed threshold otherwise).
    cross_validated : bool
    stats : Counter
        E.g. the number of LLM replies that could not be parsed.
    """

    reasoner: str
    overall: Scores
    per_activity: dict[str, Scores]
    thresholds: dict[str, float]
    cross_validated: bool
    stats: Counter = field(default_factory=Counter)

    def to_dict(self) -> dict[str, Any]:
        return {
            "reasoner": self.reasoner,
            "cross_validated": self.cross_validated,
            "overall": self.overall.to_dict(),
            "per_activity": {a: s.to_dict() for a, s in self.per_activity.items()},
            "thresholds": dict(self.thresholds),
            "stats": dict(self.stats),
        }


def precision_recall_f1(tp: int, fp: int, fn: int) -> tuple[float, float, float]:
    """Precision, recall and F1 from counts (0 where the denominator is 0)."""
    for name, v in (("tp", tp), ("fp", fp), ("fn", fn)):
        if v < 0:
            raise ValidationError(f"{name} must be >= 0, got {v!r}")
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    f = 2 * tp / (2 * tp + fp + fn) if tp else 0.0
    return p, r, f


def checkpoint_indices(n_steps: int, n_checkpoints: int = 6) -> list[int]:
    """Evenly spaced checkpoint indices into an episode of ``n_steps`` frames, the last frame included.

    Checkpoint ``k`` (1-based) is at frame ``round(k * n_steps / n_checkpoints) - 1``,
    so the six default checkpoints sit at 1/6, 2/6, ..., 6/6 of the episode.
    """
    if n_steps < 1 or n_checkpoints < 1:
        raise ValidationError(f"n_steps and n_checkpoints must be >= 1, got {n_steps!r}, {n_checkpoints!r}")
    n = min(n_checkpoints, n_steps)
    return sorted({int(round(k * n_steps / n)) - 1 for k in range(1, n + 1)})


def queries_from_checkpoints(
    checkpoints: Iterable[tuple[BeliefState, BeliefState]],
    activities: Sequence[str],
    params: UnawareParams | None = None,
    source: str = "",
    stats: Counter | None = None,
) -> list[Query]:
    """Queries from ``(β_robot, β̂_human)`` checkpoints: per checkpoint, one per activity.

    Checkpoints with no unaware object give no query (counted in
    ``stats["empty_checkpoints"]`` when a Counter is passed).
    """
    out: list[Query] = []
    for k, pair in enumerate(checkpoints):
        if not (isinstance(pair, tuple) and len(pair) == 2):
            raise InputTypeError(f"checkpoints[{k}] must be a (robot, human) pair of BeliefState")
        robot, human = pair
        classes = tuple(u.cls for u in unaware_objects(robot, human, params))
        if not classes:
            if stats is not None:
                stats["empty_checkpoints"] += 1
            continue
        out.extend(Query(a, classes, f"{source}checkpoint_{k}") for a in activities)
    return out


@dataclass(frozen=True)
class SyntheticParams:
    """Parameters of :func:`synthetic_checkpoints` (a stand-in until simulated episodes exist).

    Attributes
    ----------
    n_episodes, n_checkpoints : int
    p_present : float
        Probability that a class is present in a household.
    max_instances : int
        A present class has 1..max_instances instances.
    p_moved : float
        Probability that an object is relocated during an episode (at a uniform time).
    p_seen : float
        Probability that the person sees a relocated object (at a uniform later time).
    extent_m : tuple of float
        Size of the house box (x, y, z), metres.
    robot_sigma_m, human_sigma_m : float
        Standard deviations of the belief covariances, metres.
    """

    n_episodes: int = 4
    n_checkpoints: int = 6
    p_present: float = 0.8
    max_instances: int = 2
    p_moved: float = 0.4
    p_seen: float = 0.4
    extent_m: tuple[float, float, float] = (10.0, 8.0, 1.5)
    robot_sigma_m: float = 0.1
    human_sigma_m: float = 0.3


def synthetic_checkpoints(
    activity_map: ActivityMap,
    params: SyntheticParams | None = None,
    seed: int | np.random.Generator = 0,
) -> list[list[tuple[BeliefState, BeliefState]]]:
    """Seeded synthetic episodes: per episode, its checkpoint ``(β_robot, β̂_human)`` pairs.

    Each household holds each class with probability ``p_present`` (1 to
    ``max_instances`` instances) at uniform places.  Each object is relocated
    with probability ``p_moved`` at a uniform time in the episode; the person
    sees a relocated object with probability ``p_seen``, at a uniform time
    after the move.  At each checkpoint the robot knows every location
    (``robot_sigma_m``); the person believes the old place of a move not yet
    seen (``human_sigma_m``), as a two-component mixture with ``p_seen`` 0.

    Returns
    -------
    list (episodes) of list (checkpoints) of (BeliefState, BeliefState)
    """
    params = SyntheticParams() if params is None else params
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    extent = np.asarray(params.extent_m, dtype=float)
    cov_r = np.eye(3) * params.robot_sigma_m**2
    cov_h = np.eye(3) * params.human_sigma_m**2
    episodes = []
    for _ in range(params.n_episodes):
        ids, classes = [], []
        for c in activity_map.object_classes:
            if rng.random() < params.p_present:
                for i in range(int(rng.integers(1, params.max_instances + 1))):
                    ids.append(f"{c}_{i}")
                    classes.append(c)
        n = len(ids)
        start = rng.uniform(0.0, 1.0, (n, 3)) * extent
        end = rng.uniform(0.0, 1.0, (n, 3)) * extent
        moved = rng.random(n) < params.p_moved
        t_move = rng.uniform(0.0, 1.0, n)
        seen = rng.random(n) < params.p_seen
        t_seen = t_move + rng.uniform(0.0, 1.0, n) * (1.0 - t_move)
        pairs = []
        for k in range(1, params.n_checkpoints + 1):
            t = k / params.n_checkpoints
            is_moved = moved & (t_move <= t)
            knows = ~is_moved | (seen & (t_seen <= t))
            robot_objs, human_objs = [], []
            for j in range(n):
                here = end[j] if is_moved[j] else start[j]
                robot_objs.append(ObjectBelief(ids[j], classes[j], here, cov_r))
                believed = here if knows[j] else start[j]
                p_seen = 1.0 if knows[j] else 0.0
                human_objs.append(
                    ObjectBelief(
                        ids[j],
                        classes[j],
                        believed,
                        cov_h,
                        p_seen=p_seen,
                        components=(GaussianComponent(1.0, believed, cov_h),),
                    )
                )
            pairs.append((BeliefState(robot_objs, t=t), BeliefState(human_objs, t=t)))
        episodes.append(pairs)
    return episodes


def synthetic_queries(
    activity_map: ActivityMap,
    params: SyntheticParams | None = None,
    seed: int = 0,
    unaware: UnawareParams | None = None,
    stats: Counter | None = None,
) -> list[Query]:
    """Queries from :func:`synthetic_checkpoints` (every activity of the map at every checkpoint)."""
    out: list[Query] = []
    for e, episode in enumerate(synthetic_checkpoints(activity_map, params, seed)):
        out.extend(
            queries_from_checkpoints(
                episode, list(activity_map.activities), unaware, source=f"synthetic_{seed}/episode_{e}/", stats=stats
            )
        )
    return out


def _counts(scores: Sequence[np.ndarray], labels: Sequence[np.ndarray], threshold: float) -> tuple[int, int, int]:
    tp = fp = fn = 0
    for s, y in zip(scores, labels):
        p = s >= threshold
        tp += int(np.sum(p & y))
        fp += int(np.sum(p & ~y))
        fn += int(np.sum(~p & y))
    return tp, fp, fn


def fit_threshold(scores: Sequence[np.ndarray], labels: Sequence[np.ndarray]) -> float:
    """The threshold that maximises micro-F1 over the given queries.

    Candidates are the midpoints between consecutive distinct scores (plus one
    below the lowest and one above the highest); among equally good
    candidates the median one is taken (the middle of the best plateau).
    O(n log n) in the number of scored objects.
    """
    s_all = np.concatenate([np.asarray(s, float).ravel() for s in scores]) if scores else np.zeros(0)
    y_all = np.concatenate([np.asarray(y, bool).ravel() for y in labels]) if labels else np.zeros(0, bool)
    if s_all.size == 0:
        raise ValidationError("fit_threshold needs at least one scored object")
    if s_all.shape != y_all.shape:
        raise ValidationError(f"scores and labels must match, got {s_all.size} scores and {y_all.size} labels")
    # Sort descending; predicting "relevant" for everything at or above the k-th distinct score.
    order = np.argsort(-s_all, kind="stable")
    s_sorted, y_sorted = s_all[order], y_all[order]
    tp_cum = np.cumsum(y_sorted)
    fp_cum = np.cumsum(~y_sorted)
    last = np.flatnonzero(np.r_[s_sorted[1:] != s_sorted[:-1], True])  # last index of each distinct score
    n_pos = int(y_all.sum())
    tp = np.r_[0, tp_cum[last]]
    fp = np.r_[0, fp_cum[last]]
    fn = n_pos - tp
    f1 = np.where(tp > 0, 2 * tp / np.maximum(2 * tp + fp + fn, 1), 0.0)
    distinct = s_sorted[last]  # descending
    # Candidate j chooses the j highest distinct scores: above the maximum, midpoints, below the minimum.
    m = len(distinct)
    cands = np.empty(m + 1)
    cands[0] = distinct[0] + 1e-6
    cands[1:m] = 0.5 * (distinct[:-1] + distinct[1:])
    cands[m] = distinct[-1] - 1e-6
    best = np.flatnonzero(np.isclose(f1, f1.max()))
    return float(cands[best[len(best) // 2]])


def evaluate(
    reasoner: BaseReasoner,
    queries: Sequence[Query],
    activity_map: ActivityMap,
    cross_validate: bool = True,
) -> EvaluationResult:
    """Precision, recall and F1 of ``reasoner`` on ``queries``, overall and per activity.

    Parameters
    ----------
    reasoner : BaseReasoner
    queries : sequence of Query
        Their activities must be in ``activity_map`` (the ground truth).
    activity_map : ActivityMap
    cross_validate : bool
        Choose the threshold of a tunable reasoner leave-one-activity-out
        (default).  False applies ``reasoner.threshold`` everywhere.

    Returns
    -------
    EvaluationResult
    """
    if not queries:
        raise ValidationError("queries must not be empty")
    stats: Counter = Counter()
    by_act: dict[str, list[int]] = {}
    scores, labels = [], []
    for k, q in enumerate(queries):
        if q.activity not in activity_map.activities:
            raise ValidationError(f"queries[{k}].activity {q.activity!r} is not in the activity map")
        if not q.objects:
            s, details = np.zeros(0), {}
        else:
            s, details = reasoner.score_with_details(q.activity, q.objects)
        s = np.asarray(s, dtype=float)
        if s.shape != (len(q.objects),):
            raise ReasonerError(f"{reasoner.name}: expected {len(q.objects)} scores, got shape {s.shape}")
        stats.update({key: v for key, v in details.items() if isinstance(v, int) and not isinstance(v, bool)})
        scores.append(s)
        labels.append(np.array([activity_map.relevant(q.activity, c) for c in q.objects], dtype=bool))
        by_act.setdefault(q.activity, []).append(k)
    cv = bool(cross_validate and reasoner.tunable and len(by_act) > 1)
    thresholds: dict[str, float] = {}
    per_activity: dict[str, Scores] = {}
    tot = np.zeros(3, dtype=int)
    for a, idx in by_act.items():
        if cv:
            train = [k for k in range(len(queries)) if queries[k].activity != a]
            th = fit_threshold([scores[k] for k in train], [labels[k] for k in train])
        else:
            th = reasoner.threshold
        thresholds[a] = th
        c = _counts([scores[k] for k in idx], [labels[k] for k in idx], th)
        per_activity[a] = Scores(*c, n_queries=len(idx))
        tot += c
    overall = Scores(int(tot[0]), int(tot[1]), int(tot[2]), n_queries=len(queries))
    log.info("%s: P=%.3f R=%.3f F1=%.3f over %d queries", reasoner.name, overall.precision, overall.recall,
             overall.f1, len(queries))
    return EvaluationResult(reasoner.name, overall, per_activity, thresholds, cv, stats)

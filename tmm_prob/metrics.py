"""Figures of merit: SMCC, GOSPA, calibration, expected SMCC, change detection.

SMCC — Summed Minimum Cost by Class (Kolb et al., section V)::

    SMCC(A, B) = Σ_c minCost(A_c, B_c)

``minCost`` is the optimal (Hungarian) assignment cost between the locations
of class ``c`` in A and in B, with Euclidean distance; objects within a class
are interchangeable.  The paper reports it divided by the number of objects
(:func:`smcc_per_object`, metres per object).

The probabilistic figures need correspondences between an estimate and the
truth.  Object ids are persistent (the object set is fixed and β_initial is
given), so they match by id by default; ``match="class"`` instead uses the
SMCC assignment within each class, which forgives swapped instances.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np

# scipy.optimize and scipy.stats cost most of a second to import, so they are
# imported inside the functions that use them: ``import tmm_prob`` stays light.
from .belief import BeliefState, ObjectBelief
from .errors import InputTypeError, ValidationError

__all__ = [
    "smcc",
    "smcc_per_object",
    "class_assignment",
    "gospa",
    "GospaResult",
    "coverage",
    "nees",
    "nll",
    "calibration_curve",
    "expected_smcc",
    "predicted_smcc",
    "detection_scores",
    "DetectionScores",
]


def _check_beliefs(a: BeliefState, b: BeliefState) -> None:
    for name, x in (("a", a), ("b", b)):
        if not isinstance(x, BeliefState):
            raise InputTypeError(f"{name} must be a BeliefState, got {type(x).__name__}")


def _check_dims(dims: int) -> int:
    if dims not in (2, 3):
        raise ValidationError(f"dims must be 2 or 3, got {dims!r}")
    return dims


def _class_groups(belief: BeliefState, positions: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Indices of the objects of each class."""
    groups: dict[str, list[int]] = {}
    for k, cls in enumerate(belief.class_labels()):
        groups.setdefault(cls, []).append(k)
    return {c: np.array(v) for c, v in groups.items()}


def _batched_costs(
    pa: np.ndarray, pb: np.ndarray, ga: dict[str, np.ndarray], gb: dict[str, np.ndarray], dims: int,
    unmatched_cost: float | None,
) -> tuple[np.ndarray, int]:
    """Σ over classes of the min-cost assignment for a batch of position sets.

    ``pa`` has shape (S, N, 3) (S samples of the first set), ``pb`` (M, 3).
    Classes of up to four instances per side with equal counts are solved
    exactly by enumerating all matchings, vectorised over the samples and over
    all classes of one size (one instance: the distance; two: the cheaper of
    two pairings; ...); larger or unequal classes go through
    ``linear_sum_assignment`` per sample.  The classes' costs are added up in
    class order, so the total does not depend on how they were batched.

    Returns the totals, shape (S,), and the number of unmatched objects.
    """
    from scipy.optimize import linear_sum_assignment

    S = pa.shape[0]
    n_unmatched = 0
    singles_a: list[int] = []
    singles_b: list[int] = []
    terms: list[float | int] = []  # per class in order: an unmatched charge (float) and/or a cost row (int)
    n_rows = 0
    by_size: dict[int, list[tuple[np.ndarray, np.ndarray, int]]] = {}
    general: list[tuple[np.ndarray, np.ndarray, int]] = []
    empty = np.zeros(0, dtype=int)
    for cls in dict.fromkeys([*ga, *gb]):
        ia = ga.get(cls, empty)
        ib = gb.get(cls, empty)
        if len(ia) != len(ib) and unmatched_cost is None:
            raise ValidationError(
                f"class {cls!r} has {len(ia)} objects in a and {len(ib)} in b; "
                "pass unmatched_cost=<metres per unmatched object> to score unequal sets"
            )
        extra = abs(len(ia) - len(ib))
        if extra:
            n_unmatched += extra
            terms.append(extra * float(unmatched_cost))  # type: ignore[arg-type]
        if not (len(ia) and len(ib)):
            continue
        if len(ia) == len(ib) == 1:
            singles_a.append(int(ia[0]))
            singles_b.append(int(ib[0]))
            continue
        row = n_rows
        n_rows += 1
        terms.append(row)
        if len(ia) == len(ib) and len(ia) <= 4:
            by_size.setdefault(len(ia), []).append((ia, ib, row))
        else:
            general.append((ia, ib, row))
    costs = np.empty((n_rows, S))
    for n, items in by_size.items():
        IA = np.array([ia for ia, _, _ in items])  # (C, n)
        IB = np.array([ib for _, ib, _ in items])
        d = np.linalg.norm(pa[:, IA][:, :, :, None, :dims] - pb[IB][None, :, None, :, :dims], axis=4)  # (S, C, n, n)
        perms = _PERMUTATIONS[n]
        rows = np.arange(n)
        costs[[r for _, _, r in items]] = d[:, :, rows[None, :], perms].sum(axis=3).min(axis=2).T
    for ia, ib, r in general:
        d = np.linalg.norm(pa[:, ia, None, :dims] - pb[None, None, ib, :dims], axis=3)  # (S, na, nb)
        for k in range(S):
            rr, cc = linear_sum_assignment(d[k])
            costs[r, k] = float(d[k][rr, cc].sum())
    total = np.zeros(S)
    for x in terms:
        total += x if isinstance(x, float) else costs[x]
    if singles_a:
        sa, sb = np.array(singles_a), np.array(singles_b)
        total += np.linalg.norm(pa[:, sa, :dims] - pb[None, sb, :dims], axis=2).sum(axis=1)
    return total, n_unmatched


#: Every matching of n instances, n = 1..4 (rows of column indices), for the enumerated assignments.
_PERMUTATIONS = {n: np.array(list(itertools.permutations(range(n)))) for n in range(1, 5)}


def _pair_costs(
    pa: np.ndarray, pb: np.ndarray, ga: dict[str, np.ndarray], gb: dict[str, np.ndarray], dims: int,
    unmatched_cost: float | None,
) -> tuple[float, int]:
    """Σ over classes of the min-cost assignment; returns (total, n_unmatched)."""
    totals, n_unmatched = _batched_costs(pa[None], pb, ga, gb, dims, unmatched_cost)
    return float(totals[0]), n_unmatched


def smcc(a: BeliefState, b: BeliefState, dims: int = 3, unmatched_cost: float | None = None) -> float:
    """Summed Minimum Cost by Class between two belief states, metres.

    Parameters
    ----------
    a, b : BeliefState
        The two states (their point estimates ``mean`` are compared).
    dims : {3, 2}
        3-D distance, or floor-plane (x, y) distance.
    unmatched_cost : float, optional
        Metres charged per object left unmatched when a class is present on one
        side only or has unequal counts.  By default such input raises.

    Returns
    -------
    float

    Raises
    ------
    ValidationError
        On unequal class counts without ``unmatched_cost``, or a bad ``dims``.
    """
    _check_beliefs(a, b)
    dims = _check_dims(dims)
    if unmatched_cost is not None and not (np.isfinite(unmatched_cost) and unmatched_cost >= 0):
        raise ValidationError(f"unmatched_cost must be finite and >= 0, got {unmatched_cost!r}")
    total, _ = _pair_costs(a.positions(), b.positions(), _class_groups(a), _class_groups(b), dims, unmatched_cost)
    return total


def smcc_per_object(a: BeliefState, b: BeliefState, dims: int = 3, unmatched_cost: float | None = None) -> float:
    """:func:`smcc` divided by the number of objects (the larger side): metres per object, the paper's unit."""
    n = max(len(a), len(b))
    if n == 0:
        raise ValidationError("smcc_per_object needs at least one object, got two empty beliefs")
    return smcc(a, b, dims=dims, unmatched_cost=unmatched_cost) / n


def class_assignment(a: BeliefState, b: BeliefState, dims: int = 3) -> dict[str, str]:
    """The SMCC correspondence: for each id in ``a``, the id in ``b`` it is matched to (within its class)."""
    from scipy.optimize import linear_sum_assignment

    _check_beliefs(a, b)
    dims = _check_dims(dims)
    pa, pb = a.positions(), b.positions()
    ga, gb = _class_groups(a), _class_groups(b)
    ids_a, ids_b = a.ids, b.ids
    out: dict[str, str] = {}
    for cls, ia in ga.items():
        ib = gb.get(cls)
        if ib is None:
            continue
        cost = np.linalg.norm(pa[ia, None, :dims] - pb[None, ib, :dims], axis=2)
        r, c = linear_sum_assignment(cost)
        out.update({ids_a[ia[i]]: ids_b[ib[j]] for i, j in zip(r, c)})
    return out


@dataclass(frozen=True)
class GospaResult:
    """GOSPA and its decomposition.

    ``total = (localisation + missed + false) ** (1 / p)``; the three parts
    are the p-th-power contributions (localisation: Σ dᵖ over assigned pairs;
    missed / false: cᵖ/2 per missed truth / false estimate).
    """

    total: float
    localisation: float
    missed: float
    false: float
    n_assigned: int
    n_missed: int
    n_false: int


def gospa(estimate: BeliefState, truth: BeliefState, c: float = 1.0, p: float = 2.0, dims: int = 3) -> GospaResult:
    """Generalised optimal sub-pattern assignment metric (α = 2), assignments within each class.

    Parameters
    ----------
    estimate, truth : BeliefState
        Sets of any sizes.
    c : float
        Cut-off distance, metres: a pair farther apart than ``c`` counts as one
        missed and one false object.
    p : float
        Order, >= 1.
    dims : {3, 2}

    References
    ----------
    A. S. Rahmathullah, Á. F. García-Fernández, L. Svensson, "Generalized
    optimal sub-pattern assignment metric", FUSION 2017.
    """
    from scipy.optimize import linear_sum_assignment

    _check_beliefs(estimate, truth)
    dims = _check_dims(dims)
    if not (np.isfinite(c) and c > 0):
        raise ValidationError(f"c must be finite and > 0, got {c!r}")
    if not (np.isfinite(p) and p >= 1):
        raise ValidationError(f"p must be finite and >= 1, got {p!r}")
    pe, pt = estimate.positions(), truth.positions()
    ge, gt = _class_groups(estimate), _class_groups(truth)
    loc = 0.0
    n_assigned = n_missed = n_false = 0
    for cls in dict.fromkeys([*ge, *gt]):
        ie = ge.get(cls, np.zeros(0, dtype=int))
        it = gt.get(cls, np.zeros(0, dtype=int))
        assigned = 0
        if len(ie) and len(it):
            d = np.linalg.norm(pe[ie, None, :dims] - pt[None, it, :dims], axis=2)
            cost = np.minimum(d, c) ** p
            r, k = linear_sum_assignment(cost)
            keep = d[r, k] < c
            loc += float((d[r, k][keep] ** p).sum())
            assigned = int(keep.sum())
        n_assigned += assigned
        n_false += len(ie) - assigned
        n_missed += len(it) - assigned
    half = c**p / 2.0
    missed, false = half * n_missed, half * n_false
    total = (loc + missed + false) ** (1.0 / p)
    return GospaResult(total, loc, missed, false, n_assigned, n_missed, n_false)


# --------------------------------------------------------------------------
# Calibration
# --------------------------------------------------------------------------
def _pairs(estimate: BeliefState, truth: BeliefState, match: str) -> list[tuple[ObjectBelief, np.ndarray]]:
    _check_beliefs(estimate, truth)
    if match == "id":
        return [(o, truth[o.id].mean) for o in estimate.objects() if o.id in truth]
    if match == "class":
        m = class_assignment(estimate, truth)
        return [(estimate[i], truth[j].mean) for i, j in m.items()]
    raise ValidationError(f"match must be 'id' or 'class', got {match!r}")


def _mixture_arrays(obj: ObjectBelief) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    comps = [c for c in obj.mixture() if c.weight > 0]
    if any(c.cov is None for c in comps):
        return None
    w = np.array([c.weight for c in comps])
    return w / w.sum(), np.array([c.mean for c in comps]), np.array([c.cov for c in comps])


def _log_density(x: np.ndarray, w: np.ndarray, mu: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Log density of a Gaussian mixture at points x (N, 3)."""
    x = np.atleast_2d(x)
    d = x[:, None, :] - mu[None]
    inv = np.linalg.inv(cov)
    m2 = np.einsum("nki,kij,nkj->nk", d, inv, d)
    _, logdet = np.linalg.slogdet(cov)
    logp = np.log(w)[None] - 0.5 * (m2 + logdet[None] + 3 * np.log(2 * np.pi))
    top = logp.max(axis=1, keepdims=True)
    return (top + np.log(np.exp(logp - top).sum(axis=1, keepdims=True)))[:, 0]


def _hpd_level(obj: ObjectBelief, x: np.ndarray, rng: np.random.Generator, n_samples: int) -> float | None:
    """Mass of the smallest region of highest density that contains x (0 at the mode, → 1 far away)."""
    return _hpd_levels([(obj, x)], rng, n_samples)[0]


def _hpd_levels(pairs: list[tuple[ObjectBelief, np.ndarray]], rng: np.random.Generator,
                n_samples: int) -> list[float | None]:
    """:func:`_hpd_level` of many (belief, point) pairs; single Gaussians in closed form, all at once."""
    out: list[float | None] = [None] * len(pairs)
    single_idx, single_d, single_cov = [], [], []
    for i, (obj, x) in enumerate(pairs):
        arr = _mixture_arrays(obj)
        if arr is None:
            continue
        w, mu, cov = arr
        if len(w) == 1:
            single_idx.append(i)
            single_d.append(x - mu[0])
            single_cov.append(cov[0])
            continue
        k = rng.choice(len(w), size=n_samples, p=w)
        # one Cholesky factor per component, indexed per sample (the same factors as factorising every sample's)
        samples = mu[k] + np.einsum("nij,nj->ni", np.linalg.cholesky(cov)[k], rng.standard_normal((n_samples, 3)))
        out[i] = float(np.mean(_log_density(samples, w, mu, cov) >= _log_density(x, w, mu, cov)[0]))
    if single_idx:
        from ._chi2 import chi2_cdf

        d = np.array(single_d)
        m2 = np.einsum("ni,ni->n", d, np.linalg.solve(np.array(single_cov), d[..., None])[..., 0])
        for i, v in zip(single_idx, chi2_cdf(m2, 3)):
            out[i] = float(v)
    return out


def coverage(
    estimate: BeliefState,
    truth: BeliefState,
    level: float = 0.95,
    match: Literal["id", "class"] = "id",
    rng: np.random.Generator | None = None,
    n_samples: int = 2000,
    statuses: tuple[str, ...] = ("tracked", "missing"),
) -> float:
    """Fraction of objects whose true position lies inside their ``level`` credible region.

    For a Gaussian belief the region is the ellipsoid ``d² <= χ²₃(level)``; for
    a mixture it is the highest-density region of the whole mixture (Monte
    Carlo, ``n_samples`` draws from ``rng``).  Objects without a covariance
    and objects whose status is not in ``statuses`` are left out.  NaN when no
    object qualifies.
    """
    if not 0.0 < level < 1.0:
        raise ValidationError(f"level must be in (0, 1), got {level!r}")
    rng = np.random.default_rng(0) if rng is None else rng
    pairs = [(o, x) for o, x in _pairs(estimate, truth, match) if o.status in statuses]
    levels = [v for v in _hpd_levels(pairs, rng, n_samples) if v is not None]
    return float(np.mean(np.array(levels) <= level)) if levels else float("nan")


def calibration_curve(
    estimate: BeliefState | list[BeliefState],
    truth: BeliefState | list[BeliefState],
    levels: np.ndarray | None = None,
    match: Literal["id", "class"] = "id",
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Nominal vs observed coverage, pooled over one or several (estimate, truth) pairs.

    Returns
    -------
    nominal, observed : ndarray, shape (L,)
    """
    levels = np.linspace(0.05, 0.95, 19) if levels is None else np.asarray(levels, dtype=float)
    ests = estimate if isinstance(estimate, list) else [estimate]
    truths = truth if isinstance(truth, list) else [truth]
    if len(ests) != len(truths):
        raise ValidationError(f"estimate and truth lists must have equal length, got {len(ests)} and {len(truths)}")
    rng = np.random.default_rng(0) if rng is None else rng
    hpd = [
        v
        for e, t in zip(ests, truths)
        for v in _hpd_levels(_pairs(e, t, match), rng, 2000)
        if v is not None
    ]
    if not hpd:
        return levels, np.full_like(levels, np.nan)
    hpd_arr = np.array(hpd)
    return levels, np.array([np.mean(hpd_arr <= lv) for lv in levels])


def nees(estimate: BeliefState, truth: BeliefState, match: Literal["id", "class"] = "id") -> float:
    """Mean normalised estimation error squared over objects with a covariance (3 when consistent).

    Uses each object's point estimate ``(mean, cov)``.  NaN when no object has a covariance.
    """
    vals = [
        float((x - o.mean) @ np.linalg.solve(o.cov, x - o.mean))
        for o, x in _pairs(estimate, truth, match)
        if o.cov is not None
    ]
    return float(np.mean(vals)) if vals else float("nan")


def nll(estimate: BeliefState, truth: BeliefState, match: Literal["id", "class"] = "id") -> float:
    """Mean negative log-likelihood of the true positions under each object's (mixture) belief, nats."""
    vals = []
    for o, x in _pairs(estimate, truth, match):
        arr = _mixture_arrays(o)
        if arr is not None:
            vals.append(-float(_log_density(x, *arr)[0]))
    return float(np.mean(vals)) if vals else float("nan")


def expected_smcc(
    estimate: BeliefState,
    truth: BeliefState,
    n_samples: int = 200,
    rng: np.random.Generator | None = None,
    dims: int = 3,
    per_object: bool = True,
) -> tuple[float, float]:
    """SMCC with uncertainty: mean and standard deviation of SMCC(sample, truth) under the belief.

    Each sample draws every object's position from its (mixture) belief;
    objects without a covariance stay at their mean.

    Returns
    -------
    mean, std : float
        Metres (per object when ``per_object``).
    """
    _check_beliefs(estimate, truth)
    dims = _check_dims(dims)
    samples = _sample_positions(estimate, n_samples, rng)
    ge, gt = _class_groups(estimate), _class_groups(truth)
    vals, _ = _batched_costs(samples, truth.positions(), ge, gt, dims, None)
    if per_object:
        vals = vals / max(len(estimate), len(truth))
    return float(vals.mean()), float(vals.std())


def predicted_smcc(
    estimate: BeliefState,
    n_samples: int = 200,
    rng: np.random.Generator | None = None,
    dims: int = 3,
    per_object: bool = True,
) -> tuple[float, float]:
    """The error a belief predicts for its own point estimate: mean and sd of SMCC(point, x), x drawn from it.

    Needs no truth, so it is what a running system can report beside its estimate.  If the belief is
    calibrated at the set level, the realised SMCC(point estimate, truth) is a draw from this
    distribution: its mean matches the realised error on average.  (:func:`expected_smcc` instead
    measures a random draw from the belief against the truth.)  The point estimate is each object's
    ``mean`` (the heavier component of a mixture).

    Returns
    -------
    mean, std : float
        Metres (per object when ``per_object``).
    """
    if not isinstance(estimate, BeliefState):
        raise InputTypeError(f"estimate must be a BeliefState, got {type(estimate).__name__}")
    dims = _check_dims(dims)
    samples = _sample_positions(estimate, n_samples, rng)
    groups = _class_groups(estimate)
    vals, _ = _batched_costs(samples, estimate.positions(), groups, groups, dims, None)
    if per_object:
        vals = vals / max(len(estimate), 1)
    return float(vals.mean()), float(vals.std())


def _sample_positions(estimate: BeliefState, n_samples: int, rng: np.random.Generator | None) -> np.ndarray:
    """(n_samples, n, 3): every object's position drawn from its (mixture) belief; no covariance: its mean."""
    if n_samples < 1:
        raise ValidationError(f"n_samples must be >= 1, got {n_samples!r}")
    rng = np.random.default_rng(0) if rng is None else rng
    objs = estimate.objects()
    samples = np.repeat(estimate.positions()[None], n_samples, axis=0)
    for k, o in enumerate(objs):
        arr = _mixture_arrays(o)
        if arr is None:
            continue
        w, mu, cov = arr
        comp = rng.choice(len(w), size=n_samples, p=w) if len(w) > 1 else np.zeros(n_samples, dtype=int)
        samples[:, k] = mu[comp] + np.einsum(
            "nij,nj->ni", np.linalg.cholesky(cov[comp]), rng.standard_normal((n_samples, 3))
        )
    return samples


# --------------------------------------------------------------------------
# Change detection (scored like Khronos: precision and recall of a flagged set)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class DetectionScores:
    """Precision, recall and F1 of a set of flagged items against the true set."""

    precision: float
    recall: float
    f1: float
    true_positives: int
    false_positives: int
    false_negatives: int


def detection_scores(predicted: set | list, actual: set | list) -> DetectionScores:
    """Precision / recall / F1 of ``predicted`` (e.g. objects flagged "moved") against ``actual``.

    Precision is 1 when nothing is predicted and recall is 1 when nothing is
    actual (no error was made); F1 is their harmonic mean (0 when both are 0).
    """
    p, a = set(predicted), set(actual)
    tp, fp, fn = len(p & a), len(p - a), len(a - p)
    precision = tp / (tp + fp) if tp + fp else 1.0
    recall = tp / (tp + fn) if tp + fn else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return DetectionScores(precision, recall, f1, tp, fp, fn)

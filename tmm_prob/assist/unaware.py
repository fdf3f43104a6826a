"""O_unaware: the objects whose location the person (as the robot infers it) has wrong.

Two rules, both comparing the robot's belief ``β_robot`` with the inferred
human belief ``β̂_human`` class by class (objects of one class are
interchangeable, as in SMCC):

* deterministic (the paper's rule): an object of ``β_robot`` is unaware when
  its mean is farther than ``distance_threshold_m`` from the mean of every
  same-class object in ``β̂_human``;
* probabilistic: the probability that the person's belief is wrong — that no
  same-class object the person believes in lies within
  ``distance_threshold_m`` of where the object actually is — exceeds
  ``probability_threshold``.  The object's true location is distributed as the
  robot belief ``N(μ_r, Σ_r)``; each human belief is its Gaussian mixture
  (whose weights already carry ``p_seen``).  A human belief with a ``p_seen``
  but no mixture components is read as "with probability ``p_seen`` the
  person has seen the object where the robot knows it is, otherwise
  ``N(mean, cov)``".  ``cov=None`` means a point (zero covariance).

The probability ``P(||x_r - x_h|| <= d)`` for Gaussian ``x_r - x_h`` (a
generalised non-central chi-square) is computed by Monte Carlo with a fixed,
explicit seed, so the result is deterministic.  With every covariance ``None``
and no ``p_seen`` the probabilistic rule equals the deterministic one.

Objects that the robot itself marks ``"missing"`` are never reported: the
robot does not know where they are, so it has nothing to tell.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..belief import BeliefState, ObjectBelief
from ..errors import InputTypeError, ValidationError
from ..validation import check_int, check_positive, check_probability

__all__ = ["UnawareParams", "UnawareObject", "unaware_objects", "probability_belief_wrong"]

log = logging.getLogger(__name__)

_RULES = ("deterministic", "probabilistic")


@dataclass(frozen=True)
class UnawareParams:
    """Parameters of :func:`unaware_objects`.

    Attributes
    ----------
    rule : {"deterministic", "probabilistic"}
        Which rule decides that the person is unaware of an object.
    distance_threshold_m : float
        Metres.  A believed location within this distance of the object counts
        as "right" (default 1.0 m: the person would find it by looking around).
    probability_threshold : float
        Probabilistic rule only: report the object when the probability that
        the person's belief is wrong exceeds this (default 0.5).
    n_samples : int
        Monte Carlo samples per (robot object, human component) pair.
    seed : int
        Seed of the Monte Carlo generator (same seed -> same result).
    """

    rule: str = "deterministic"
    distance_threshold_m: float = 1.0
    probability_threshold: float = 0.5
    n_samples: int = 2000
    seed: int = 0

    def __post_init__(self) -> None:
        if self.rule not in _RULES:
            raise ValidationError(f"rule must be one of {_RULES}, got {self.rule!r}")
        check_positive(self.distance_threshold_m, "distance_threshold_m")
        p = check_probability(self.probability_threshold, "probability_threshold")
        if p >= 1.0:
            raise ValidationError(f"probability_threshold must be < 1, got {self.probability_threshold!r}")
        check_int(self.n_samples, "n_samples", 1)


@dataclass(frozen=True)
class UnawareObject:
    """One object the person is (probably) unaware of.

    Attributes
    ----------
    id, cls : str
        The object of ``β_robot``.
    location : ndarray, shape (3,)
        Where the robot believes it is, metres, world frame.
    nearest_believed_m : float
        Distance from ``location`` to the nearest same-class mean in
        ``β̂_human``, metres; ``inf`` when the person knows no object of the class.
    p_wrong : float
        Probability that the person's belief is wrong (1 or 0 under the
        deterministic rule).
    """

    id: str
    cls: str
    location: np.ndarray
    nearest_believed_m: float
    p_wrong: float


def _cov(c: np.ndarray | None) -> np.ndarray:
    return np.zeros((3, 3)) if c is None else np.asarray(c, dtype=float)


def _human_components(obj: ObjectBelief, robot_obj: ObjectBelief) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(weight, mean, cov) of the person's belief about ``obj`` (see the module docstring)."""
    if obj.components:
        return [(c.weight, c.mean, _cov(c.cov)) for c in obj.components]
    if obj.p_seen is not None and obj.p_seen > 0.0:
        return [
            (obj.p_seen, robot_obj.mean, _cov(robot_obj.cov)),
            (1.0 - obj.p_seen, obj.mean, _cov(obj.cov)),
        ]
    return [(1.0, obj.mean, _cov(obj.cov))]


def _p_within(delta: np.ndarray, cov: np.ndarray, d: float, z: np.ndarray) -> float:
    """P(||delta + L z|| <= d) with L L^T = cov, by the fixed standard-normal samples ``z`` (n, 3)."""
    if not np.any(cov):
        return float(np.linalg.norm(delta) <= d)
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    L = v * np.sqrt(np.clip(w, 0.0, None))
    x = delta + z @ L.T
    return float(np.mean(np.einsum("ij,ij->i", x, x) <= d * d))


def probability_belief_wrong(
    robot_obj: ObjectBelief,
    human_same_class: list[ObjectBelief],
    distance_threshold_m: float,
    z: np.ndarray,
) -> float:
    """Probability that no same-class human belief lies within ``distance_threshold_m`` of the object.

    Parameters
    ----------
    robot_obj : ObjectBelief
        The object in ``β_robot`` (mean, metres; cov, metres squared or None).
    human_same_class : list of ObjectBelief
        The person's beliefs of the same class (possibly empty -> 1.0).
    distance_threshold_m : float
        Metres.
    z : ndarray, shape (n, 3)
        Standard-normal samples (the caller seeds them).

    Returns
    -------
    float
        In [0, 1].  The human beliefs are treated as independent:
        ``prod_j (1 - P(||x_r - x_j|| <= d))``.
    """
    p_all_far = 1.0
    cov_r = _cov(robot_obj.cov)
    for h in human_same_class:
        p_close = 0.0
        for weight, mean, cov in _human_components(h, robot_obj):
            if weight <= 0.0:
                continue
            p_close += weight * _p_within(robot_obj.mean - mean, cov_r + cov, distance_threshold_m, z)
        p_all_far *= 1.0 - min(p_close, 1.0)
    return float(min(max(p_all_far, 0.0), 1.0))


def unaware_objects(
    robot: BeliefState,
    human: BeliefState,
    params: UnawareParams | None = None,
) -> list[UnawareObject]:
    """The objects of ``robot`` that the person, as inferred in ``human``, is unaware of.

    Parameters
    ----------
    robot : BeliefState
        ``β_robot``: where the objects are (metres, world frame).
    human : BeliefState
        ``β̂_human``: where the robot infers the person believes they are.
    params : UnawareParams, optional
        Rule and thresholds; defaults to ``UnawareParams()`` (deterministic, 1 m).

    Returns
    -------
    list of UnawareObject
        In the order of ``robot``.

    Raises
    ------
    InputTypeError
        If ``robot`` or ``human`` is not a BeliefState, or ``params`` not UnawareParams.

    References
    ----------
    Kolb et al., "Inferring World Belief States in Dynamic Real-World
    Environments", active assistance (O_unaware).
    """
    for name, value in (("robot", robot), ("human", human)):
        if not isinstance(value, BeliefState):
            raise InputTypeError(f"{name} must be a BeliefState, got {type(value).__name__}")
    params = UnawareParams() if params is None else params
    if not isinstance(params, UnawareParams):
        raise InputTypeError(f"params must be UnawareParams, got {type(params).__name__}")
    d = float(params.distance_threshold_m)
    human_by_class = human.by_class()
    z = np.random.default_rng(params.seed).standard_normal((params.n_samples, 3))
    out: list[UnawareObject] = []
    for obj in robot.objects():
        if obj.status == "missing":
            continue
        same = human_by_class.get(obj.cls, [])
        nearest = min((float(np.linalg.norm(obj.mean - h.mean)) for h in same), default=float("inf"))
        if params.rule == "deterministic":
            p_wrong = 1.0 if nearest > d else 0.0
            report = nearest > d
        else:
            p_wrong = probability_belief_wrong(obj, same, d, z)
            report = p_wrong > params.probability_threshold
        if report:
            out.append(UnawareObject(obj.id, obj.cls, obj.mean.copy(), nearest, p_wrong))
    log.debug("%d of %d objects unaware (%s rule)", len(out), len(robot), params.rule)
    return out

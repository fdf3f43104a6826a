"""Existence (persistence) probability of mapped objects: the persistence filter with an exponential survival prior.

Rosen et al. model a feature of a semi-static map as present until an
unknown *survival time* ``T`` and absent for ever after; a detector reports
it with probability ``1 - P_M`` while it is present (``P_M`` the missed
detection probability) and with probability ``P_F`` once it is gone (a false
alarm).  The posterior ``p(X_t = 1 | y_1..y_N)`` is the persistence
probability.

With the exponential survival prior ``p(T > t) = exp(-λ t)`` the model is a
two-state Markov chain with an absorbing "gone" state, and the filter is an
exact two-step recursion, vectorised here over objects:

* predict over ``dt`` seconds: ``p ← p exp(-λ dt)``;
* update with a detection ``y = 1``: ``p ← p (1 - P_M) / (p (1 - P_M) + (1 - p) P_F)``;
* update with a miss ``y = 0`` (the object *should* have been seen — in
  view, in range, not occluded — but was not): ``p ← p P_M / (p P_M + (1 - p) (1 - P_F))``.

The factor-graph estimator uses the detector recall ``1 - P_M`` as the
likelihood of its negative information and marks an object ``missing`` when
its persistence probability drops below a threshold.

References
----------
D. M. Rosen, J. Mason, J. J. Leonard, "Towards Lifelong Feature-Based
Mapping in Semi-Static Environments", ICRA 2016 (the persistence filter).
"""

from __future__ import annotations

import numpy as np

__all__ = ["survival_predict", "detection_update", "miss_update"]

#: Keeps probabilities strictly inside (0, 1) so that log-odds stay finite.
_EPS = 1e-12


def _clip(p: np.ndarray) -> np.ndarray:
    return np.clip(p, _EPS, 1.0 - _EPS)


def survival_predict(p: np.ndarray | float, dt_s: np.ndarray | float, rate_per_s: float) -> np.ndarray:
    """Prediction step: the object may have disappeared during ``dt_s`` seconds.

    Parameters
    ----------
    p : ndarray, shape (N,), or float
        Persistence probabilities.
    dt_s : ndarray or float
        Elapsed time, seconds (negative values are treated as 0).
    rate_per_s : float
        Rate ``λ`` of the exponential survival prior, 1/second.

    Returns
    -------
    ndarray
        ``p exp(-λ max(dt, 0))``.
    """
    dt = np.maximum(np.asarray(dt_s, dtype=float), 0.0)
    return _clip(np.asarray(p, dtype=float) * np.exp(-float(rate_per_s) * dt))


def detection_update(p: np.ndarray | float, p_miss: float, p_false_alarm: float) -> np.ndarray:
    """Update with a detection of the object (``y = 1``).

    Parameters
    ----------
    p : ndarray or float
        Prior persistence probabilities.
    p_miss : float
        ``P_M``: probability of not detecting a present, visible object.
    p_false_alarm : float
        ``P_F``: probability of a detection being explained by this object once it is gone.
    """
    p = np.asarray(p, dtype=float)
    num = p * (1.0 - p_miss)
    return _clip(num / (num + (1.0 - p) * p_false_alarm))


def miss_update(p: np.ndarray | float, p_miss: float, p_false_alarm: float) -> np.ndarray:
    """Update with a missed detection of an object that should have been seen (``y = 0``).

    The likelihood ratio present/absent is ``P_M / (1 - P_F)``: each miss
    multiplies the odds of presence by it (about 0.2 for a detector with 80 %
    recall).
    """
    p = np.asarray(p, dtype=float)
    num = p * p_miss
    return _clip(num / (num + (1.0 - p) * (1.0 - p_false_alarm)))

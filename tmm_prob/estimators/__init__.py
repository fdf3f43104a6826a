"""Belief estimators behind one protocol: the GTSAM factor graph (the product) and Algorithm 1 (the baseline).

``FactorGraphEstimator`` is imported lazily (it loads gtsam).
"""

from __future__ import annotations

from typing import Any

from .base import Estimator, EstimatorStats, UpdateResult
from .deterministic import DeterministicEstimator

__all__ = [
    "Estimator",
    "EstimatorStats",
    "UpdateResult",
    "DeterministicEstimator",
    "FactorGraphEstimator",
    "FactorGraphParams",
]


def __getattr__(name: str) -> Any:
    if name in ("FactorGraphEstimator", "FactorGraphParams"):
        from . import factor_graph

        return getattr(factor_graph, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""A small end-to-end example: initialise a belief, update it from noisy detections, score it with SMCC.

Used by ``tmm-prob demo --quick`` and the README; the full demo (simulated
episode, both estimators, report folder) lives in :mod:`tmm_prob.experiments`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .belief import BeliefState, ObjectBelief
from .estimators.deterministic import DeterministicEstimator
from .metrics import smcc_per_object
from .observation import Observation

__all__ = ["QuickstartResult", "run_quickstart"]


@dataclass(frozen=True)
class QuickstartResult:
    """SMCC per object (metres) of the initial and the updated belief against the truth."""

    n_objects: int
    n_moved: int
    smcc_initial: float
    smcc_updated: float


def run_quickstart(seed: int = 0, n_objects: int = 12, n_frames: int = 5, noise_m: float = 0.03) -> QuickstartResult:
    """Move some objects, observe them with noise, update the deterministic estimator, score it."""
    rng = np.random.default_rng(seed)
    classes = ["mug", "plate", "book", "apple"]
    ids = [f"{classes[k % len(classes)]}_{k // len(classes)}" for k in range(n_objects)]
    cls = [i.rsplit("_", 1)[0] for i in ids]
    initial = rng.uniform([0, 0, 0.4], [6, 5, 1.2], size=(n_objects, 3))
    truth_pos = initial.copy()
    moved = rng.choice(n_objects, size=n_objects // 2, replace=False)
    truth_pos[moved] = rng.uniform([0, 0, 0.4], [6, 5, 1.2], size=(len(moved), 3))
    belief0 = BeliefState(ObjectBelief(i, c, p) for i, c, p in zip(ids, cls, initial))
    truth = BeliefState(ObjectBelief(i, c, p) for i, c, p in zip(ids, cls, truth_pos))
    est = DeterministicEstimator()
    est.initialize(belief0)
    for f in range(n_frames):
        seen = rng.random(n_objects) < 0.6
        obs = [
            Observation(cls[k], truth_pos[k] + rng.normal(0, noise_m, 3), np.eye(3) * noise_m**2, t=float(f))
            for k in np.flatnonzero(seen)
        ]
        est.update(obs, t=float(f))
    return QuickstartResult(
        n_objects, len(moved), smcc_per_object(belief0, truth), smcc_per_object(est.belief(), truth)
    )

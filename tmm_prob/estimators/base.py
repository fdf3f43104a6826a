"""The protocol both estimators implement, and what an update reports.

Every experiment, plot and metric works on either estimator through this
small interface (DESIGN section 3)::

    est.initialize(objects)                       # β_initial
    est.update(observations, t, sensor=None)      # one frame
    est.belief() -> BeliefState                   # means, covariances, status
    est.covariance(object_id) -> (3, 3) or None   # the "query covariances" use
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ..belief import BeliefState
from ..observation import Observation, SensorView

__all__ = ["Estimator", "UpdateResult", "EstimatorStats", "ASSIGNMENT_KINDS", "screen_observations"]

#: How a detection can be explained by an update.
ASSIGNMENT_KINDS = ("match", "relocation", "false_positive", "skipped")


@dataclass
class UpdateResult:
    """What one ``update`` did.

    Attributes
    ----------
    t : float
        Time of the frame, seconds.
    assignments : list of (str or None, str)
        One entry per input observation, in input order: the object id it was
        assigned to (``None`` if none) and how (one of :data:`ASSIGNMENT_KINDS`).
    relocated : list of str
        Objects judged relocated in this frame (a new segment was started).
    missing : list of str
        Objects that became ``missing`` in this frame.
    """

    t: float
    assignments: list[tuple[str | None, str]] = field(default_factory=list)
    relocated: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)

    def assigned_id(self, index: int) -> str | None:
        """Object id the ``index``-th observation was assigned to."""
        return self.assignments[index][0]


class EstimatorStats(Counter):
    """Counters of what a streaming estimator skipped or did (``stats["skipped_nan"]`` etc.).

    A streaming ``update`` never raises on one bad detection: it skips it and
    counts it here under a key that says why.
    """

    def skipped(self) -> int:
        """Total skipped detections and frames."""
        return sum(v for k, v in self.items() if k.startswith("skipped"))


@runtime_checkable
class Estimator(Protocol):
    """A belief estimator over a fixed set of objects."""

    stats: EstimatorStats

    def initialize(self, objects: BeliefState) -> None:
        """Set β_initial: the known objects, their classes and locations."""
        ...

    def update(
        self, observations: Sequence[Observation], t: float, sensor: SensorView | None = None
    ) -> UpdateResult:
        """Fuse one frame of observations taken at time ``t``.

        ``sensor`` describes what the camera could have seen (for negative information);
        estimators that do not use negative information ignore it.
        """
        ...

    def belief(self) -> BeliefState:
        """The current belief (a copy the caller may keep)."""
        ...

    def covariance(self, object_id: str) -> np.ndarray | None:
        """3x3 location covariance of one object, or None for a deterministic estimator."""
        ...


def screen_observations(
    observations: Sequence[Observation], known_classes: set[str] | frozenset[str], stats: EstimatorStats,
    need_cov: bool = False,
) -> list[int]:
    """Indices of the observations fit to use; the others are counted in ``stats``.

    A detection is skipped (never raised on) when it is not an
    :class:`Observation`, has a non-finite location, is of an unknown class, or
    — with ``need_cov`` — has a covariance that is not symmetric positive
    definite.  The keys counted are ``skipped_not_observation``,
    ``skipped_nan``, ``skipped_unknown_class`` and ``skipped_bad_cov``.
    """
    from ..validation import is_finite_vector, is_valid_covariance

    keep: list[int] = []
    for i, obs in enumerate(observations):
        if not isinstance(obs, Observation):
            stats["skipped_not_observation"] += 1
        elif not is_finite_vector(obs.mean):
            stats["skipped_nan"] += 1
        elif obs.cls not in known_classes:
            stats["skipped_unknown_class"] += 1
        elif need_cov and not is_valid_covariance(obs.cov):
            stats["skipped_bad_cov"] += 1
        else:
            keep.append(i)
    return keep

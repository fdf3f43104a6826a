"""The paper's deterministic belief update (Kolb et al., Algorithm 1): the baseline.

For every frame and every class ``c`` observed in it, the observed objects of
class ``c`` are assigned to the known objects of class ``c`` by the minimum
total Euclidean distance (Hungarian algorithm, not greedy), and every assigned
object takes its observed location.  There is no gating, no notion of
uncertainty, and no negative information: an object that is not seen keeps
its last location.  Covariances are reported as ``None``.

With more detections of a class than known objects of that class, the extra
detections are left unassigned (reported as ``false_positive``) — the only
sensible reading of a 1:1 assignment when the object set is fixed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..association import min_cost_assignment
from ..belief import BeliefState, ObjectBelief
from ..errors import InputTypeError, NotInitializedError, ValidationError
from ..observation import Observation, SensorView
from .base import EstimatorStats, UpdateResult, screen_observations

__all__ = ["DeterministicEstimator"]


class DeterministicEstimator:
    """Algorithm 1 of the paper: per-class minimum-distance assignment, observed locations adopted.

    Parameters
    ----------
    dims : {2, 3}
        Distance used for the assignment: 3-D (default) or floor-plane.

    Attributes
    ----------
    stats : EstimatorStats
        Counters of frames, matches, unassigned and skipped detections, under the keys of
        :func:`~tmm_prob.estimators.base.screen_observations` (``skipped_not_observation``,
        ``skipped_nan``, ``skipped_unknown_class``), the same keys the factor graph uses.  Only an
        observation's class and location are read, so a bad covariance or camera-frame field is no
        reason to skip it.
    """

    def __init__(self, dims: int = 3) -> None:
        if dims not in (2, 3):
            raise ValidationError(f"dims must be 2 or 3, got {dims!r}")
        self.dims = dims
        self.stats = EstimatorStats()
        self._belief: BeliefState | None = None

    def initialize(self, objects: BeliefState) -> None:
        """Set β_initial (copied; covariances dropped)."""
        if not isinstance(objects, BeliefState):
            raise InputTypeError(f"objects must be a BeliefState, got {type(objects).__name__}")
        self._belief = BeliefState(
            (
                ObjectBelief(o.id, o.cls, o.mean.copy(), None, o.status, o.last_seen, o.n_obs)
                for o in objects.objects()
            ),
            t=objects.t,
        )
        self._classes = frozenset(objects.classes)
        self.stats = EstimatorStats()

    def _require(self) -> BeliefState:
        if self._belief is None:
            raise NotInitializedError("DeterministicEstimator: call initialize(objects) before using it")
        return self._belief

    def update(
        self, observations: Sequence[Observation], t: float, sensor: SensorView | None = None
    ) -> UpdateResult:
        """Apply Algorithm 1 to one frame.  ``sensor`` is ignored (no negative information).

        A frame whose ``t`` is not a finite number is skipped and counted (``skipped_bad_time``), as in
        the factor graph."""
        belief = self._require()
        try:
            t = float(t)
        except (TypeError, ValueError, OverflowError):
            t = float("nan")
        result = UpdateResult(t=t, assignments=[(None, "skipped")] * len(observations))
        if not math.isfinite(t):
            self.stats["skipped_bad_time"] += 1
            return result
        self.stats["frames"] += 1
        keep = screen_observations(observations, self._classes, self.stats)
        by_class: dict[str, list[int]] = {}
        for i in keep:
            by_class.setdefault(observations[i].cls, []).append(i)
        groups = belief.by_class()
        d = self.dims
        for cls, det_idx in by_class.items():
            known = groups[cls]
            det = np.array([observations[i].mean for i in det_idx])
            pos = np.array([o.mean for o in known])
            cost = np.linalg.norm(det[:, None, :d] - pos[None, :, :d], axis=2)
            rows, cols = min_cost_assignment(cost)
            for r, c in zip(rows, cols):
                obj = known[c]
                obj.mean = det[r].copy()
                obj.last_seen = float(t)
                obj.n_obs += 1
                result.assignments[det_idx[r]] = (obj.id, "match")
                self.stats["matches"] += 1
            for r in set(range(len(det_idx))) - set(rows.tolist()):
                result.assignments[det_idx[r]] = (None, "false_positive")
                self.stats["unassigned"] += 1
        belief.t = t if belief.t is None else max(belief.t, t)  # a late frame never turns time back
        return result

    def belief(self) -> BeliefState:
        """The current belief (a copy); every ``cov`` is None."""
        return self._require().copy()

    def _shared_belief(self) -> BeliefState:
        """:meth:`belief` without the copy, for the package's own readers
        (:func:`~tmm_prob.estimators.base.read_belief`; read it before the next update, never change it)."""
        return self._require()

    def covariance(self, object_id: str) -> None:
        """Always None: Algorithm 1 carries no uncertainty (raises KeyError for an unknown id)."""
        self._require()[object_id]
        return None

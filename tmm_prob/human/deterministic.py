"""The deterministic human-belief baseline: a binary view cone + the grid ray cast + Algorithm 1.

It shares everything upstream with :class:`~tmm_prob.human.inference.HumanBeliefInference`
— the track, the trajectory mode, the path planner, the move bookkeeping and
the visibility model's geometry (:meth:`VisibilityModel.visible`: the same
``fov_deg`` / ``vfov_deg`` / per-class range, hard-edged, and the same ray
cast) — so the two are compared on identical inputs.  On every sighting,
pose by pose along the inferred path, the objects visible from that pose are fed to
:class:`~tmm_prob.estimators.DeterministicEstimator` (the paper's Algorithm 1:
per class, the minimum-distance assignment; assigned objects take the
observed — here the ``β_robot`` — locations).  The belief has no
covariances; ``p_seen`` is binary (1 once an object was in view since it
last moved).
"""

from __future__ import annotations

import numpy as np

from ..belief import BeliefState, ObjectBelief
from ..estimators.base import read_belief
from ..estimators.deterministic import DeterministicEstimator
from ..observation import Observation
from .inference import SightingPipeline

__all__ = ["DeterministicHumanBelief"]


class DeterministicHumanBelief(SightingPipeline):
    """The paper's human-belief update on the shared pipeline (see the module docstring).

    Same constructor as :class:`~tmm_prob.human.inference.SightingPipeline`.

    Attributes
    ----------
    estimator : DeterministicEstimator
    """

    def _on_initialize(self, person_initial: BeliefState) -> None:
        self.estimator = DeterministicEstimator()
        objs = [ObjectBelief(oid, c, self._old_mean[k]) for k, (oid, c) in enumerate(zip(self.ids, self.cls))]
        self.estimator.initialize(BeliefState(objs, t=person_initial.t))
        self._seen = np.zeros(len(self.ids), dtype=bool)

    def _process(self, traj, pos, cov, missing, moved, t) -> None:
        if len(moved):
            self._seen[moved] = False
            self._ref[moved] = pos[moved]
            self._moved[moved] = True
        if traj is None:
            return
        vis = self.visibility.visible(traj.eyes, traj.headings, pos, object_range_m=self._range)
        vis &= ~missing[None, :]
        self._seen |= vis.any(axis=0)
        sigma2 = self.params.perception_sigma_m**2
        # Algorithm 1 runs pose by pose, in time order, on what is in view at each pose
        for i in np.flatnonzero(vis.any(axis=1)):
            t_i = float(traj.times[i])
            obs = [Observation(self.cls[k], pos[k].copy(), np.eye(3) * sigma2, 1.0, t_i)
                   for k in np.flatnonzero(vis[i])]
            self.estimator.update(obs, t_i)
            self.stats["observations"] += len(obs)

    def p_seen(self) -> dict[str, float]:
        """Per object: 1.0 if it was in the binary view since it last moved, else 0.0."""
        self._require()
        return {oid: float(self._seen[k]) for k, oid in enumerate(self.ids)}

    def belief(self) -> BeliefState:
        """β̂_human of Algorithm 1 (``cov`` None, binary ``p_seen``)."""
        self._require()
        b = read_belief(self.estimator)  # read here; the returned belief has arrays of its own
        return BeliefState(
            (ObjectBelief(o.id, o.cls, o.mean.copy(), None, o.status, o.last_seen, o.n_obs, float(self._seen[k]))
             for k, o in enumerate(b.objects())),
            t=b.t,
        )

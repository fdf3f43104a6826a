"""The protocol both estimators implement, and what an update reports.

Every experiment, plot and metric works on either estimator through this
small interface (DESIGN section 3)::

    est.initialize(objects)                       # β_initial
    est.update(observations, t, sensor=None)      # one frame
    est.belief() -> BeliefState                   # means, covariances, status
    est.covariance(object_id) -> (3, 3) or None   # the "query covariances" use
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..belief import BeliefState
from ..observation import Observation, SensorView
from ..validation import is_finite_vector, is_valid_covariance
from ..world.geometry import CameraIntrinsics

__all__ = [
    "ASSIGNMENT_KINDS",
    "Estimator",
    "EstimatorStats",
    "UpdateResult",
    "is_finite_point",
    "is_known_class",
    "is_rigid_transform",
    "is_usable_covariance",
    "is_usable_sensor_view",
    "is_valid_point_count",
    "screen_observations",
]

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


def read_belief(estimator: Any) -> BeliefState:
    """``estimator``'s current belief for reading at once: the library's own readers (the human pipelines, the
    per-frame metrics) call this on every sighting and frame.

    An estimator of this package answers with the belief it holds (``_shared_belief()``, no copy); it must be
    read before the estimator's next update and never changed.  Any other estimator answers with ``belief()``.
    """
    shared = getattr(estimator, "_shared_belief", None)
    return shared() if shared is not None else estimator.belief()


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


def is_known_class(cls: Any, known_classes: set[str] | frozenset[str]) -> bool:
    """True when ``cls`` is one of ``known_classes``; an unhashable label (a list, an array) is not."""
    try:
        return cls in known_classes
    except TypeError:
        return False


def is_finite_point(value: Any) -> bool:
    """True when ``value`` converts to a finite float vector of length 3; never raises (an int too large
    for a float is not finite)."""
    try:
        return is_finite_vector(value)
    except OverflowError:
        return False


def is_usable_covariance(cov: Any, size: int = 3) -> bool:
    """True when ``cov`` converts to a ``(size, size)`` float matrix that is finite, symmetric and positive definite.

    Never raises: a string, an object or a ragged list is simply not usable, and neither is a
    square matrix of another size.
    """
    try:
        arr = np.asarray(cov, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    if arr.shape != (size, size):
        return False
    try:
        return is_valid_covariance(arr)
    except OverflowError:
        # a power of the largest entry overflowed inside the check (1e200 I); definiteness and the
        # condition number do not depend on the scale, so the normalised matrix gives the verdict
        return is_valid_covariance(arr / np.abs(arr).max())


def is_valid_point_count(n_points: Any) -> bool:
    """True when ``n_points`` (``Observation.n_points``) is a finite number >= 0; a string is not a number."""
    if isinstance(n_points, (str, bytes)):
        return False
    try:
        x = float(n_points)
    except (TypeError, ValueError, OverflowError):
        return False
    return math.isfinite(x) and x >= 0.0


def is_rigid_transform(T: np.ndarray) -> bool:
    """True when the float array ``T`` is a finite 4x4 rigid transform (rotation orthonormal to 1e-5, det > 0)."""
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return bool(
        np.all(np.abs(R @ R.T - np.eye(3)) <= 1e-5)
        and np.linalg.det(R) > 0
        and T[3, 0] == 0.0 and T[3, 1] == 0.0 and T[3, 2] == 0.0 and T[3, 3] == 1.0
    )


def is_usable_sensor_view(sensor: Any) -> bool:
    """True when ``sensor`` is a :class:`SensorView` fit for negative information.

    That is: its ``camera`` is a :class:`~tmm_prob.world.geometry.CameraIntrinsics`, ``T_world_cam`` a
    rigid transform, ``max_range_m`` a finite number > 0 and ``depth`` None or an array of the image's
    shape that converts to floats.  Never raises; an estimator that gets an unusable view counts it as
    ``skipped_bad_sensor`` and uses the frame's observations without negative information.
    """
    if not isinstance(sensor, SensorView) or not isinstance(sensor.camera, CameraIntrinsics):
        return False
    if isinstance(sensor.max_range_m, (str, bytes)):
        return False
    try:
        T = np.asarray(sensor.T_world_cam, dtype=float)
        max_range_m = float(sensor.max_range_m)
        depth = None if sensor.depth is None else np.asarray(sensor.depth)
        if depth is not None and depth.dtype.kind not in "biuf":
            depth = np.asarray(depth, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    if not is_rigid_transform(T) or not (math.isfinite(max_range_m) and max_range_m > 0):
        return False
    return depth is None or depth.shape == (sensor.camera.height, sensor.camera.width)


def screen_observations(
    observations: Sequence[Observation], known_classes: set[str] | frozenset[str], stats: EstimatorStats,
    need_cov: bool = False,
) -> list[int]:
    """Indices of the observations fit to use; the others are counted in ``stats``.

    A detection is skipped (never raised on) when it is not an
    :class:`Observation`, its location is not a finite vector of length 3, its
    class is not one of ``known_classes`` (an unhashable label included), or
    — with ``need_cov`` — its covariance is not a finite symmetric positive
    definite (3, 3) matrix (:func:`is_usable_covariance`).  The keys counted
    are ``skipped_not_observation``, ``skipped_nan``,
    ``skipped_unknown_class`` and ``skipped_bad_cov``.  An estimator that
    reads more fields screens them itself, with the helpers of this module and
    its own ``skipped_*`` keys.
    """
    keep: list[int] = []
    for i, obs in enumerate(observations):
        if not isinstance(obs, Observation):
            stats["skipped_not_observation"] += 1
        elif not is_finite_point(obs.mean):
            stats["skipped_nan"] += 1
        elif not is_known_class(obs.cls, known_classes):
            stats["skipped_unknown_class"] += 1
        elif need_cov and not is_usable_covariance(obs.cov):
            stats["skipped_bad_cov"] += 1
        else:
            keep.append(i)
    return keep

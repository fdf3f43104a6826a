"""The perception interface every back end implements, and its stream-safe frame screening.

One interface, several back ends (DESIGN section 7)::

    observations, sightings = perception.perceive(frame)

``observations`` are :class:`~tmm_prob.observation.Observation` s (objects,
located in 3-D with covariances), ``sightings`` are
:class:`~tmm_prob.observation.PersonSighting` s.  A back end is anything with a
``perceive`` method and a ``stats`` counter (:class:`Perception`).  The
ground-truth and noise-model back ends derive from :class:`PerceptionBase`,
which screens each frame (bad pose, bad depth, wrong type) and never lets one
bad frame raise in a streaming loop; a learned back end (detector +
segmenter + pose network) plugs in the same way by implementing
:meth:`PerceptionBase._perceive_frame` — the mask → depth → 3-D projection
(:func:`~tmm_prob.perception.projection.project_mask`) and the keypoint lifting
(:func:`~tmm_prob.perception.person.sighting_from_keypoints`) are shared
functions it can call with its own masks and 2-D keypoints.
"""

from __future__ import annotations

import logging
from collections import Counter
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import TmmProbError
from ..observation import Frame, Observation, PersonSighting

__all__ = ["Perception", "PerceptionBase", "PerceptionStats", "screen_frame", "valid_depth_mask"]

logger = logging.getLogger(__name__)


class PerceptionStats(Counter):
    """Counters of what perception skipped or did.

    Keys starting with ``skipped_`` count whole frames that produced nothing
    (``skipped_bad_pose``, ``skipped_bad_pose_cov``, ``skipped_bad_depth``,
    ``skipped_no_valid_depth``, ``skipped_not_frame``, ``skipped_error``).
    The other keys count events inside good frames: ``frames``,
    ``observations``, ``person_sightings``, ``object_too_few_pixels``,
    ``object_too_few_depth_points``, ``object_unlabelled_instance``,
    ``person_too_few_keypoints``, ``person_no_keypoints``, and for the noise
    model ``missed_detection``, ``false_positive``, ``class_confused``,
    ``person_missed``, ``false_positive_unplaced``.
    """

    def skipped(self) -> int:
        """Total skipped frames."""
        return sum(v for k, v in self.items() if k.startswith("skipped"))


@runtime_checkable
class Perception(Protocol):
    """Anything that turns a :class:`~tmm_prob.observation.Frame` into observations and person sightings."""

    stats: PerceptionStats

    def perceive(self, frame: Frame) -> tuple[list[Observation], list[PersonSighting]]:
        """Detect and locate the objects and the person in one frame.

        Never raises on a bad frame: it returns two empty lists and counts
        the reason in :attr:`stats`.
        """
        ...


def valid_depth_mask(depth: np.ndarray, min_depth_m: float = 0.0, max_depth_m: float = np.inf) -> np.ndarray:
    """Pixels with a usable depth return: finite, ``> 0`` and within ``[min_depth_m, max_depth_m]``.

    Parameters
    ----------
    depth : ndarray, shape (H, W)
        Metric z-depth, metres; 0 or non-finite = no return.

    Returns
    -------
    ndarray of bool, shape (H, W)
    """
    d = np.asarray(depth)
    with np.errstate(invalid="ignore"):
        return np.isfinite(d) & (d > 0.0) & (d >= min_depth_m) & (d <= max_depth_m)


def screen_frame(frame: Any, stats: Counter) -> str | None:
    """Why ``frame`` cannot be perceived (a ``skipped_*`` key, also counted in ``stats``), or None if it can.

    Checks: it is a :class:`Frame`; ``T_world_cam`` is a finite rigid 4x4
    transform; ``pose_cov`` (if given) is a finite symmetric positive
    semi-definite 6x6 matrix; ``depth`` is a 2-D array of the camera's size
    with at least one valid return; an ``instance`` image (if given) has the
    same size.
    """
    reason = _screen(frame)
    if reason is not None:
        stats[reason] += 1
    return reason


def _screen(frame: Any) -> str | None:
    if not isinstance(frame, Frame):
        return "skipped_not_frame"
    try:
        T = np.asarray(frame.T_world_cam, dtype=float)
    except (TypeError, ValueError):
        return "skipped_bad_pose"
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return "skipped_bad_pose"
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0.0 or not np.allclose(T[3], [0, 0, 0, 1]):
        return "skipped_bad_pose"
    if frame.pose_cov is not None:
        try:
            C = np.asarray(frame.pose_cov, dtype=float)
        except (TypeError, ValueError):
            return "skipped_bad_pose_cov"
        if C.shape != (6, 6) or not np.all(np.isfinite(C)) or not np.allclose(C, C.T, atol=1e-9):
            return "skipped_bad_pose_cov"
        if np.min(np.linalg.eigvalsh(0.5 * (C + C.T))) < -1e-12 * max(1.0, float(np.max(np.abs(C)))):
            return "skipped_bad_pose_cov"
    cam = frame.camera
    try:
        depth = np.asarray(frame.depth, dtype=float)
    except (TypeError, ValueError):
        return "skipped_bad_depth"
    if depth.ndim != 2 or depth.shape != (cam.height, cam.width):
        return "skipped_bad_depth"
    if frame.instance is not None and np.shape(frame.instance) != depth.shape:
        return "skipped_bad_instance"
    if not np.any(valid_depth_mask(depth)):
        return "skipped_no_valid_depth"
    return None


class PerceptionBase:
    """Shared frame screening for back ends: subclasses implement :meth:`_perceive_frame`.

    :meth:`perceive` screens the frame (:func:`screen_frame`), calls
    ``_perceive_frame`` on a good one, and turns a library error raised on
    one frame (a :class:`~tmm_prob.errors.TmmProbError`, ``ValueError`` or
    ``numpy.linalg.LinAlgError``) into ``stats["skipped_error"]`` and a
    logged warning; programming errors (``TypeError``, ``AttributeError``,
    ...) still raise.
    """

    def __init__(self) -> None:
        self.stats = PerceptionStats()

    def perceive(self, frame: Frame) -> tuple[list[Observation], list[PersonSighting]]:
        """Detect and locate the objects and the person in one frame (see :class:`Perception`)."""
        self.stats["frames"] += 1
        if screen_frame(frame, self.stats) is not None:
            return [], []
        try:
            observations, sightings = self._perceive_frame(frame)
        except (TmmProbError, ValueError, np.linalg.LinAlgError) as exc:
            self.stats["skipped_error"] += 1
            logger.warning("perception skipped the frame at t=%s: %s", getattr(frame, "t", "?"), exc)
            return [], []
        self.stats["observations"] += len(observations)
        self.stats["person_sightings"] += len(sightings)
        return observations, sightings

    def _perceive_frame(self, frame: Frame) -> tuple[list[Observation], list[PersonSighting]]:
        raise NotImplementedError


def annotation_pose(frame: Frame) -> np.ndarray:
    """The pose that projects the frame's ground-truth annotations (person keypoints) into its image.

    The renderer's true pose ``T_world_cam_true`` where the frame carries a finite
    one, else ``T_world_cam``: a detector sees the keypoints where the renderer drew
    them, not where the localiser's (perturbed) pose would put them.
    """
    T_true = getattr(frame, "T_world_cam_true", None)
    if T_true is not None:
        T_true = np.asarray(T_true, dtype=float)
        if T_true.shape == (4, 4) and np.all(np.isfinite(T_true)):
            return T_true
    return np.asarray(frame.T_world_cam, dtype=float)


def frame_pose_cov(frame: Frame) -> np.ndarray | None:
    """The (screened) frame's pose covariance (6, 6), symmetrised, or None when it has none."""
    if frame.pose_cov is None:
        return None
    C = np.asarray(frame.pose_cov, dtype=float)
    return 0.5 * (C + C.T)

"""The relevance-reasoner interface, its result type, and the random baseline.

Every reasoner answers one question: of these objects the person is unaware
of, which matter for this activity?  ``select(activity, objects)`` returns a
:class:`Selection` — every queried object with its score and whether it was
chosen.  A reasoner with a continuous score (embedding, NLI) chooses by a
threshold, which :mod:`tmm_prob.assist.evaluation` re-fits by
leave-one-activity-out cross-validation; reasoners that answer yes/no (an LLM)
score 1.0 / 0.0 and are not tuned.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import InputTypeError, TmmProbError, ValidationError
from .activities import ActivityMap, load_activity_map

__all__ = [
    "ReasonerError",
    "Selection",
    "Reasoner",
    "BaseReasoner",
    "RandomReasoner",
    "as_classes",
]

log = logging.getLogger(__name__)


class ReasonerError(TmmProbError, RuntimeError):
    """A reasoner could not answer (model missing, server unreachable, timeout)."""


@dataclass(frozen=True)
class Selection:
    """The answer of a reasoner to one query.

    Attributes
    ----------
    activity : str
    objects : tuple of str
        The queried classes, in query order (duplicates allowed: one entry per object).
    scores : ndarray, shape (n,)
        Relevance scores (reasoner-specific scale; higher = more relevant).
    mask : ndarray of bool, shape (n,)
        Which objects were chosen.
    details : dict
        Reasoner-specific extras (e.g. the LLM's raw replies, parse failures).
    """

    activity: str
    objects: tuple[str, ...]
    scores: np.ndarray
    mask: np.ndarray
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def chosen(self) -> list[tuple[str, float]]:
        """The chosen objects with their scores, highest score first."""
        pairs = [(o, float(s)) for o, s, m in zip(self.objects, self.scores, self.mask) if m]
        return sorted(pairs, key=lambda p: -p[1])

    def ranked(self) -> list[tuple[str, float, bool]]:
        """Every queried object as (class, score, chosen), highest score first."""
        rows = [(o, float(s), bool(m)) for o, s, m in zip(self.objects, self.scores, self.mask)]
        return sorted(rows, key=lambda r: -r[1])


@runtime_checkable
class Reasoner(Protocol):
    """What every relevance reasoner provides."""

    name: str

    def select(self, activity: str, objects: Sequence[Any]) -> Selection:  # pragma: no cover - protocol
        ...


def as_classes(objects: Sequence[Any]) -> tuple[str, ...]:
    """Class names of ``objects``: strings, or anything with a ``cls`` attribute (UnawareObject, ObjectBelief)."""
    if isinstance(objects, str):
        raise InputTypeError("objects must be a sequence of class names or objects, got a single string")
    out = []
    for k, o in enumerate(objects):
        c = o if isinstance(o, str) else getattr(o, "cls", None)
        if not isinstance(c, str) or not c:
            raise InputTypeError(f"objects[{k}] must be a class name or have a 'cls' attribute, got {o!r}")
        out.append(c)
    return tuple(out)


def _check_activity(activity: Any) -> str:
    if not isinstance(activity, str) or not activity.strip():
        raise InputTypeError(f"activity must be a non-empty string, got {activity!r}")
    return activity.strip()


class BaseReasoner:
    """Shared plumbing: input checks, display names, and threshold selection.

    Subclasses implement :meth:`score`; :meth:`select` chooses the objects
    whose score is at least :attr:`threshold`.

    Parameters
    ----------
    threshold : float
        Decision threshold on the score.
    activity_map : ActivityMap, optional
        For the spoken names of classes; defaults to the shipped map.
    """

    name = "base"
    #: Whether the threshold is a tunable calibration (continuous scores).
    tunable = True

    def __init__(self, threshold: float, activity_map: ActivityMap | None = None) -> None:
        t = float(threshold)
        if not np.isfinite(t):
            raise ValidationError(f"threshold must be finite, got {threshold!r}")
        self.threshold = t
        self.activity_map = load_activity_map() if activity_map is None else activity_map

    def display(self, cls: str) -> str:
        """The spoken name of a class."""
        return self.activity_map.name(cls)

    def score(self, activity: str, objects: Sequence[str]) -> np.ndarray:  # pragma: no cover - abstract
        """Relevance scores, shape (n,), of the classes ``objects`` for ``activity``."""
        raise NotImplementedError

    def score_with_details(self, activity: str, objects: tuple[str, ...]) -> tuple[np.ndarray, dict[str, Any]]:
        """Scores, shape (n,), and reasoner-specific details (ints among them are counted by the evaluation)."""
        return np.asarray(self.score(activity, objects), dtype=float), {}

    def select(self, activity: str, objects: Sequence[Any], threshold: float | None = None) -> Selection:
        """Choose the relevant objects.

        Parameters
        ----------
        activity : str
            E.g. ``"washing the dishes"``.
        objects : sequence of str or objects with ``cls``
            The unaware objects (class names; duplicates allowed).
        threshold : float, optional
            Overrides :attr:`threshold` for this call.

        Returns
        -------
        Selection
        """
        activity = _check_activity(activity)
        classes = as_classes(objects)
        if not classes:
            return Selection(activity, (), np.zeros(0), np.zeros(0, dtype=bool))
        scores, details = self.score_with_details(activity, classes)
        if scores.shape != (len(classes),):
            raise ReasonerError(f"{self.name}: expected {len(classes)} scores, got shape {scores.shape}")
        th = self.threshold if threshold is None else float(threshold)
        return Selection(activity, classes, scores, scores >= th, details)


class RandomReasoner(BaseReasoner):
    """Chooses each object independently with probability ``p`` (the paper's random row).

    Parameters
    ----------
    p : float
        Probability of choosing an object (default 0.5).
    seed : int or numpy.random.Generator
        Same seed -> same sequence of answers.
    """

    name = "random"
    tunable = False

    def __init__(self, p: float = 0.5, seed: int | np.random.Generator = 0, activity_map: ActivityMap | None = None):
        p = float(p)
        if not 0.0 <= p <= 1.0:
            raise ValidationError(f"p must be in [0, 1], got {p!r}")
        super().__init__(threshold=1.0 - p, activity_map=activity_map)
        self.p = p
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    def score(self, activity: str, objects: Sequence[str]) -> np.ndarray:
        """Uniform [0, 1) draws; an object is chosen when its draw is >= 1 - p."""
        return self.rng.random(len(objects))

"""The portable belief state: every object instance, its class, location and uncertainty.

A :class:`BeliefState` is what both estimators return and what every metric,
plot and downstream consumer (active assistance, a planner) reads.  It is a
plain, explicit data structure — an ordered mapping from object id to
:class:`ObjectBelief` — that serialises to JSON with a schema version.

Conventions: positions are metres in the world frame (x east, y north, z up);
covariances are 3x3 in the same frame.  A deterministic estimator has no
covariance and reports ``cov=None`` (never a made-up number).

A belief about what a *person* believes can be a mixture: the place where the
person last knew the object (weight ``1 - p_seen``) and the place where the
robot knows it is now (weight ``p_seen``).  ``mean``/``cov`` are then the most
probable component (the point estimate used for SMCC — never an average of
two places) and ``components`` holds the whole mixture.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError, InputTypeError, ValidationError
from .validation import check_array, check_covariance, check_int, check_vector

__all__ = [
    "SCHEMA_VERSION",
    "STATUSES",
    "GaussianComponent",
    "ObjectBelief",
    "BeliefState",
    "save_belief",
    "load_belief",
]

#: Version of the JSON layout written by :func:`save_belief`.
SCHEMA_VERSION = 1

#: Allowed values of :attr:`ObjectBelief.status`.
STATUSES = ("tracked", "missing")


@dataclass(frozen=True)
class GaussianComponent:
    """One weighted Gaussian of a mixture belief.

    Attributes
    ----------
    weight : float
        Mixture weight in [0, 1].
    mean : ndarray, shape (3,)
        Metres, world frame.
    cov : ndarray, shape (3, 3) or None
        Metres squared, world frame.
    """

    weight: float
    mean: np.ndarray
    cov: np.ndarray | None = None

    def copy(self) -> GaussianComponent:
        """A deep copy (not validated again)."""
        out = object.__new__(GaussianComponent)
        object.__setattr__(out, "weight", self.weight)
        object.__setattr__(out, "mean", self.mean.copy())
        object.__setattr__(out, "cov", None if self.cov is None else self.cov.copy())
        return out

    def __post_init__(self) -> None:
        w = float(self.weight)
        if not 0.0 <= w <= 1.0:
            raise ValidationError(f"component weight must be in [0, 1], got {self.weight!r}")
        object.__setattr__(self, "weight", w)
        object.__setattr__(self, "mean", check_vector(self.mean, "component mean"))
        if self.cov is not None:
            object.__setattr__(self, "cov", check_covariance(self.cov, "component cov"))


@dataclass
class ObjectBelief:
    """What is believed about one object instance.

    Attributes
    ----------
    id : str
        Unique, persistent object id (object permanence: it survives relocations).
    cls : str
        Object class, e.g. ``"mug"``.
    mean : ndarray, shape (3,)
        Location, metres, world frame.
    cov : ndarray, shape (3, 3) or None
        Location covariance, metres squared; ``None`` for a deterministic belief.
    status : {"tracked", "missing"}
        ``"missing"`` once negative information says the object is no longer
        where it was believed to be.
    last_seen : float or None
        Time of the last observation, seconds; ``None`` if never observed.
    n_obs : int
        Number of observations associated with the object.
    p_seen : float or None
        Human belief only: probability that the person has seen the object
        since it last moved.
    components : tuple of GaussianComponent
        Human belief only: the whole mixture; empty for a single Gaussian.
    """

    id: str
    cls: str
    mean: np.ndarray
    cov: np.ndarray | None = None
    status: str = "tracked"
    last_seen: float | None = None
    n_obs: int = 0
    p_seen: float | None = None
    components: tuple[GaussianComponent, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise InputTypeError(f"id must be a non-empty string, got {self.id!r}")
        if not isinstance(self.cls, str) or not self.cls:
            raise InputTypeError(f"cls of object {self.id!r} must be a non-empty string, got {self.cls!r}")
        self.mean = check_vector(self.mean, f"mean of object {self.id!r}")
        if self.cov is not None:
            self.cov = check_covariance(self.cov, f"cov of object {self.id!r}")
        if self.status not in STATUSES:
            raise ValidationError(f"status of object {self.id!r} must be one of {STATUSES}, got {self.status!r}")
        if self.last_seen is not None:
            self.last_seen = float(self.last_seen)
            if not math.isfinite(self.last_seen):
                raise ValidationError(f"last_seen of object {self.id!r} must be finite, got {self.last_seen!r}")
        self.n_obs = check_int(self.n_obs, f"n_obs of object {self.id!r}")
        if self.p_seen is not None:
            p = float(self.p_seen)
            if not 0.0 <= p <= 1.0:
                raise ValidationError(f"p_seen of object {self.id!r} must be in [0, 1], got {self.p_seen!r}")
            self.p_seen = p
        self.components = tuple(self.components)
        if self.components:
            total = sum(c.weight for c in self.components)
            if not math.isclose(total, 1.0, abs_tol=1e-6):
                raise ValidationError(f"component weights of object {self.id!r} must sum to 1, got {total:.6f}")

    def copy(self) -> ObjectBelief:
        """A deep copy (arrays copied; the validated fields are not checked again)."""
        out = object.__new__(ObjectBelief)
        out.__dict__.update(self.__dict__)
        out.mean = self.mean.copy()
        out.cov = None if self.cov is None else self.cov.copy()
        out.components = tuple(c.copy() for c in self.components)
        return out

    def mixture(self) -> tuple[GaussianComponent, ...]:
        """The belief as a mixture: ``components``, or the single Gaussian ``(mean, cov)``."""
        return self.components or (GaussianComponent(1.0, self.mean, self.cov),)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        d: dict[str, Any] = {
            "id": self.id,
            "cls": self.cls,
            "mean": self.mean.tolist(),
            "cov": None if self.cov is None else self.cov.tolist(),
            "status": self.status,
            "last_seen": self.last_seen,
            "n_obs": self.n_obs,
        }
        if self.p_seen is not None:
            d["p_seen"] = self.p_seen
        if self.components:
            d["components"] = [
                {"weight": c.weight, "mean": c.mean.tolist(), "cov": None if c.cov is None else c.cov.tolist()}
                for c in self.components
            ]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "object") -> ObjectBelief:
        """Build from :meth:`to_dict` output; a missing or bad field raises :class:`FormatError` naming it."""
        if not isinstance(d, Mapping):
            raise FormatError(f"{where} must be a JSON object, got {type(d).__name__}")
        for key in ("id", "cls", "mean"):
            if key not in d:
                raise FormatError(f"{where} is missing the field {key!r}")
        where = f"{where} (id {d['id']!r})"
        try:
            components = tuple(
                GaussianComponent(c["weight"], c["mean"], c.get("cov")) for c in d.get("components", ())
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(f"{where}: field 'components' is malformed: {exc}") from exc
        try:
            return cls(
                id=d["id"],
                cls=d["cls"],
                mean=d["mean"],
                cov=d.get("cov"),
                status=d.get("status", "tracked"),
                last_seen=d.get("last_seen"),
                n_obs=d.get("n_obs", 0),
                p_seen=d.get("p_seen"),
                components=components,
            )
        except (TypeError, ValueError) as exc:
            raise FormatError(f"{where}: {exc}") from exc


class BeliefState(Mapping[str, ObjectBelief]):
    """An ordered collection of object beliefs keyed by id.

    Parameters
    ----------
    objects : iterable of ObjectBelief
        In the order they should be reported.  Ids must be unique.
    t : float, optional
        The time the belief refers to, seconds.

    Examples
    --------
    >>> import numpy as np
    >>> b = BeliefState([ObjectBelief("mug_0", "mug", np.zeros(3))])
    >>> b.positions().shape
    (1, 3)
    """

    def __init__(self, objects: Iterable[ObjectBelief] = (), t: float | None = None) -> None:
        self._objects: dict[str, ObjectBelief] = {}
        for obj in objects:
            if not isinstance(obj, ObjectBelief):
                raise InputTypeError(f"objects must be ObjectBelief instances, got {type(obj).__name__}")
            if obj.id in self._objects:
                raise ValidationError(f"duplicate object id {obj.id!r}")
            self._objects[obj.id] = obj
        self.t = None if t is None else float(t)

    # Mapping interface ---------------------------------------------------
    def __getitem__(self, object_id: str) -> ObjectBelief:
        try:
            return self._objects[object_id]
        except KeyError:
            raise KeyError(f"no object with id {object_id!r} in the belief") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._objects)

    def __len__(self) -> int:
        return len(self._objects)

    def __repr__(self) -> str:
        return f"BeliefState({len(self)} objects, {len(self.classes)} classes, t={self.t})"

    # Queries -------------------------------------------------------------
    @property
    def ids(self) -> list[str]:
        """Object ids in order."""
        return list(self._objects)

    @property
    def classes(self) -> list[str]:
        """Distinct classes, in order of first appearance."""
        return list(dict.fromkeys(o.cls for o in self._objects.values()))

    def objects(self) -> list[ObjectBelief]:
        """The object beliefs in order."""
        return list(self._objects.values())

    def by_class(self) -> dict[str, list[ObjectBelief]]:
        """Object beliefs grouped by class, each group in order."""
        groups: dict[str, list[ObjectBelief]] = {}
        for obj in self._objects.values():
            groups.setdefault(obj.cls, []).append(obj)
        return groups

    def positions(self, ids: Iterable[str] | None = None) -> np.ndarray:
        """Means as an array, shape (N, 3), in order (or in the order of ``ids``)."""
        objs = self._select(ids)
        return np.array([o.mean for o in objs], dtype=float).reshape(len(objs), 3)

    def covariances(self, ids: Iterable[str] | None = None) -> np.ndarray:
        """Covariances as an array, shape (N, 3, 3); NaN where an object has none."""
        objs = self._select(ids)
        out = np.full((len(objs), 3, 3), np.nan)
        for i, o in enumerate(objs):
            if o.cov is not None:
                out[i] = o.cov
        return out

    def class_labels(self, ids: Iterable[str] | None = None) -> list[str]:
        """Classes in order (or in the order of ``ids``)."""
        return [o.cls for o in self._select(ids)]

    def _select(self, ids: Iterable[str] | None) -> list[ObjectBelief]:
        if ids is None:
            return list(self._objects.values())
        return [self[i] for i in ids]

    # Construction --------------------------------------------------------
    def copy(self) -> BeliefState:
        """A deep copy."""
        return BeliefState((o.copy() for o in self._objects.values()), t=self.t)

    def replace_object(self, obj: ObjectBelief) -> BeliefState:
        """A new state with the object of ``obj.id`` replaced (order kept)."""
        if obj.id not in self._objects:
            raise KeyError(f"no object with id {obj.id!r} in the belief")
        return BeliefState((obj if o.id == obj.id else o for o in self._objects.values()), t=self.t)

    @classmethod
    def from_arrays(
        cls,
        ids: Iterable[str],
        classes: Iterable[str],
        positions: Any,
        covariances: Any | None = None,
        t: float | None = None,
    ) -> BeliefState:
        """Build from parallel arrays: ids, classes, positions (N, 3), optional covariances (N, 3, 3)."""
        ids = list(ids)
        classes = list(classes)
        pos = check_array(positions, "positions", shape=(len(ids), 3))
        if len(classes) != len(ids):
            raise ValidationError(f"classes must have {len(ids)} entries (one per id), got {len(classes)}")
        covs = None if covariances is None else check_array(covariances, "covariances", shape=(len(ids), 3, 3))
        return cls(
            (
                ObjectBelief(i, c, pos[k], None if covs is None else covs[k])
                for k, (i, c) in enumerate(zip(ids, classes))
            ),
            t=t,
        )

    # Serialisation -------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict with the schema version."""
        return {
            "schema": "tmm_prob.belief",
            "schema_version": SCHEMA_VERSION,
            "t": self.t,
            "objects": [o.to_dict() for o in self._objects.values()],
        }

    @classmethod
    def from_dict(cls, d: Any) -> BeliefState:
        """Build from :meth:`to_dict` output; a malformed input raises :class:`FormatError` naming the field."""
        if not isinstance(d, Mapping):
            raise FormatError(f"a belief must be a JSON object, got {type(d).__name__}")
        version = d.get("schema_version")
        if version is None:
            raise FormatError("belief is missing the field 'schema_version'")
        if version != SCHEMA_VERSION:
            raise FormatError(f"field 'schema_version' must be {SCHEMA_VERSION}, got {version!r}")
        objects = d.get("objects")
        if not isinstance(objects, list):
            raise FormatError(f"field 'objects' must be a list, got {type(objects).__name__}")
        t = d.get("t")
        if t is not None and not isinstance(t, (int, float)):
            raise FormatError(f"field 't' must be a number or null, got {t!r}")
        beliefs = [ObjectBelief.from_dict(o, where=f"objects[{k}]") for k, o in enumerate(objects)]
        try:
            return cls(beliefs, t=t)
        except ValueError as exc:
            raise FormatError(f"field 'objects': {exc}") from exc


def save_belief(belief: BeliefState, path: str | Path) -> Path:
    """Write ``belief`` to ``path`` as JSON and return the path."""
    path = Path(path)
    path.write_text(json.dumps(belief.to_dict(), indent=1))
    return path


def load_belief(path: str | Path) -> BeliefState:
    """Read a belief written by :func:`save_belief`.

    Raises
    ------
    FormatError
        If the file is not JSON or a field is missing or malformed (the message names it).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path} is not valid JSON: {exc}") from exc
    return BeliefState.from_dict(data)

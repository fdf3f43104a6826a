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
from .io.files import read_json, write_text_atomic
from .validation import check_array, check_covariance, check_int, check_vector, describe, file_number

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

    @classmethod
    def _unchecked(cls, weight: float, mean: np.ndarray, cov: np.ndarray | None) -> GaussianComponent:
        """A component from values valid by construction (an estimator's own), without validation: ``weight``
        a float in [0, 1], ``mean`` a float (3,) array, ``cov`` a symmetric positive-definite (3, 3) array or None.
        Arrays are taken as given (not copied).  For the library's estimators only."""
        out = object.__new__(cls)
        object.__setattr__(out, "weight", float(weight))
        object.__setattr__(out, "mean", mean)
        object.__setattr__(out, "cov", cov)
        return out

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

    @classmethod
    def _unchecked(cls, oid: str, obj_cls: str, mean: np.ndarray, cov: np.ndarray | None, status: str = "tracked",
                   last_seen: float | None = None, n_obs: int = 0, p_seen: float | None = None,
                   components: tuple[GaussianComponent, ...] = ()) -> ObjectBelief:
        """An ``ObjectBelief`` from values valid by construction (an estimator's own), without validation.

        For the library's estimators only: ``mean`` a float (3,) array, ``cov`` a symmetric positive-definite
        float (3, 3) array or None, ``status`` one of :data:`STATUSES`, ``last_seen`` a finite float or None,
        ``n_obs`` an int, ``p_seen`` a float in [0, 1] or None, ``components`` a tuple of components whose
        weights sum to 1 (or empty).  Arrays are taken as given (not copied).
        """
        out = object.__new__(cls)
        out.__dict__.update(id=oid, cls=obj_cls, mean=mean, cov=cov, status=status, last_seen=last_seen,
                            n_obs=n_obs, p_seen=p_seen, components=components)
        return out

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
    def from_dict(cls, d: Any, where: str = "object") -> ObjectBelief:
        """Build from :meth:`to_dict` output; a missing or bad field raises :class:`FormatError` naming it.

        The JSON types are checked strictly: numbers must be JSON numbers (not strings, not booleans)
        and finite, ``mean`` a list of 3 and ``cov`` a 3x3 nested list, ``components`` a list of objects.
        """
        if not isinstance(d, Mapping):
            raise FormatError(f"{where} must be a JSON object, got {type(d).__name__}")
        for key in ("id", "cls", "mean"):
            if key not in d:
                raise FormatError(f"{where} is missing the field {key!r}")
        oid = _json_string(d["id"], where, "id")
        where = f"{where} (id {describe(oid)})"
        obj_cls = _json_string(d["cls"], where, "cls")
        mean = _json_array(d["mean"], where, "mean", (3,))
        cov = None if d.get("cov") is None else _json_cov(d["cov"], where, "cov")
        status = d.get("status", "tracked")
        if not isinstance(status, str) or status not in STATUSES:
            raise FormatError(f"{where}: field 'status' must be one of {STATUSES}, got {describe(status)}")
        last_seen = None if d.get("last_seen") is None else _json_number(d["last_seen"], where, "last_seen")
        n_obs = d.get("n_obs", 0)
        if isinstance(n_obs, bool) or not isinstance(n_obs, int) or not 0 <= n_obs <= _MAX_COUNT:
            raise FormatError(f"{where}: field 'n_obs' must be an integer in [0, {_MAX_COUNT}], got {describe(n_obs)}")
        p_seen = None if d.get("p_seen") is None else _json_number(d["p_seen"], where, "p_seen", 0.0, 1.0)
        raw_components = d.get("components", [])
        if not isinstance(raw_components, list):
            raise FormatError(f"{where}: field 'components' must be a list, got {type(raw_components).__name__}")
        components = []
        for k, c in enumerate(raw_components):
            name = f"components[{k}]"
            if not isinstance(c, Mapping):
                raise FormatError(f"{where}: field {name!r} must be a JSON object, got {type(c).__name__}")
            for key in ("weight", "mean"):
                if key not in c:
                    raise FormatError(f"{where}: field {name!r} is missing the field {key!r}")
            weight = _json_number(c["weight"], where, f"{name}.weight", 0.0, 1.0)
            c_mean = _json_array(c["mean"], where, f"{name}.mean", (3,))
            c_cov = None if c.get("cov") is None else _json_cov(c["cov"], where, f"{name}.cov")
            try:
                components.append(GaussianComponent(weight, c_mean, c_cov))
            except (TypeError, ValueError, ArithmeticError) as exc:
                raise FormatError(f"{where}: field {name!r}: {_one_line(exc)}") from exc
        try:
            return cls(id=oid, cls=obj_cls, mean=mean, cov=cov, status=status, last_seen=last_seen, n_obs=n_obs,
                       p_seen=p_seen, components=tuple(components))
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise FormatError(f"{where}: {_one_line(exc)}") from exc


# Strict readers of untrusted JSON values (used by the from_dict methods) ----
#: Largest count (``n_obs``) a belief file may hold: what fits an int64.
_MAX_COUNT = 2**63 - 1


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _json_string(value: Any, where: str, name: str) -> str:
    if not isinstance(value, str) or not value:
        raise FormatError(f"{where}: field {name!r} must be a non-empty string, got {describe(value)}")
    return value


def _json_number(value: Any, where: str, name: str, lo: float | None = None, hi: float | None = None) -> float:
    """``value`` as a finite float (a JSON number, not a bool or a string), optionally in ``[lo, hi]``."""
    return file_number(value, f"{where}: field {name!r}", lo, hi)


def _json_array(value: Any, where: str, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A nested JSON list of finite numbers of exactly ``shape``, as a float array."""

    def walk(v: Any, field_name: str, dims: tuple[int, ...]) -> Any:
        if not dims:
            return _json_number(v, where, field_name)
        if not isinstance(v, list) or len(v) != dims[0]:
            what = "numbers" if len(dims) == 1 else f"lists of {dims[1]} numbers"
            raise FormatError(f"{where}: field {field_name!r} must be a list of {dims[0]} {what}, "
                              f"got {describe(v)}")
        return [walk(x, f"{field_name}[{k}]", dims[1:]) for k, x in enumerate(v)]

    return np.array(walk(value, name, shape), dtype=float)


#: Largest covariance entry a belief file may hold, m² (a 1-sigma of 1000 km; anything larger is corrupt).
MAX_COV_ENTRY_M2 = 1e12


def _json_cov(value: Any, where: str, name: str) -> np.ndarray:
    """A 3x3 nested JSON list that is a symmetric positive-definite covariance of a sensible size."""
    cov = _json_array(value, where, name, (3, 3))
    if np.abs(cov).max() > MAX_COV_ENTRY_M2:
        raise FormatError(f"{where}: field {name!r} has an entry of {np.abs(cov).max():.3g} m², out of range "
                          f"(at most {MAX_COV_ENTRY_M2:g})")
    try:
        return check_covariance(cov, repr(name))
    except ValueError as exc:
        raise FormatError(f"{where}: field {_one_line(exc)}") from exc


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
        schema = d.get("schema", "tmm_prob.belief")
        if schema != "tmm_prob.belief":
            raise FormatError(f"field 'schema' must be 'tmm_prob.belief', got {describe(schema)}")
        version = d.get("schema_version")
        if version is None:
            raise FormatError("belief is missing the field 'schema_version'")
        if isinstance(version, bool) or not isinstance(version, int) or version != SCHEMA_VERSION:
            raise FormatError(f"field 'schema_version' must be {SCHEMA_VERSION}, got {describe(version)}")
        objects = d.get("objects")
        if not isinstance(objects, list):
            raise FormatError(f"field 'objects' must be a list, got {type(objects).__name__}")
        t = d.get("t")
        if t is not None:
            if isinstance(t, bool) or not isinstance(t, (int, float)):
                raise FormatError(f"field 't' must be a number or null, got {describe(t)}")
            t = _json_number(t, "belief", "t")
        beliefs = [ObjectBelief.from_dict(o, where=f"objects[{k}]") for k, o in enumerate(objects)]
        try:
            return cls(beliefs, t=t)
        except ValueError as exc:
            raise FormatError(f"field 'objects': {_one_line(exc)}") from exc


def save_belief(belief: BeliefState, path: str | Path) -> Path:
    """Write ``belief`` to ``path`` as JSON (atomically: a reader never sees a half-written file).

    Raises
    ------
    ValidationError
        If the belief's time ``t`` is not finite (such a file could not be read back).
    """
    if belief.t is not None and not math.isfinite(belief.t):
        raise ValidationError(f"belief t must be finite to be saved, got {belief.t!r}")
    return write_text_atomic(Path(path), json.dumps(belief.to_dict(), indent=1))


def load_belief(path: str | Path) -> BeliefState:
    """Read a belief written by :func:`save_belief`.

    Raises
    ------
    FormatError
        If the file is missing, a folder, not UTF-8 text, not JSON, or a field is missing or malformed
        (a one-line message naming the file and the field).
    """
    path = Path(path)
    data = read_json(path, "belief file")
    try:
        return BeliefState.from_dict(data)
    except FormatError as exc:
        raise FormatError(f"belief file {path}: {exc}") from exc

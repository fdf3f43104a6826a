"""The activity → relevant-classes ground truth shipped as package data (``tmm_prob/data/activities.json``)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import FormatError

__all__ = ["ActivityMap", "load_activity_map", "display_name"]


@dataclass(frozen=True)
class ActivityMap:
    """Object classes, their spoken names, and the relevant classes of each activity.

    Attributes
    ----------
    object_classes : tuple of str
        Simulator class names (VirtualHome naming, no spaces).
    display_names : dict
        Class -> spoken form used in prompts and embeddings (missing -> the class name).
    activities : dict
        Activity (e.g. ``"washing the dishes"``) -> frozenset of relevant classes.
    paper_reference : dict
        The published figures (Kolb et al., Tables I and II), as stored in the file.
    """

    object_classes: tuple[str, ...]
    display_names: dict[str, str]
    activities: dict[str, frozenset[str]]
    paper_reference: dict[str, Any] = field(default_factory=dict)

    def name(self, cls: str) -> str:
        """Spoken form of ``cls``."""
        return self.display_names.get(cls, cls)

    def relevant(self, activity: str, cls: str) -> bool:
        """Whether ``cls`` is relevant to ``activity`` (KeyError naming the activity if unknown)."""
        try:
            return cls in self.activities[activity]
        except KeyError:
            raise KeyError(f"no activity {activity!r} in the activity map; known: {sorted(self.activities)}") from None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "activity map") -> ActivityMap:
        """Build from the JSON layout of ``activities.json``; a bad field raises FormatError naming it."""
        for key in ("object_classes", "activities"):
            if key not in d:
                raise FormatError(f"{where} is missing the field {key!r}")
        classes = tuple(d["object_classes"])
        if not all(isinstance(c, str) and c for c in classes):
            raise FormatError(f"{where}: field 'object_classes' must be a list of non-empty strings")
        acts = d["activities"]
        if not isinstance(acts, Mapping):
            raise FormatError(f"{where}: field 'activities' must be an object, got {type(acts).__name__}")
        known = set(classes)
        activities: dict[str, frozenset[str]] = {}
        for a, rel in acts.items():
            unknown = sorted(set(rel) - known)
            if unknown:
                raise FormatError(f"{where}: activity {a!r} lists classes not in 'object_classes': {unknown}")
            activities[str(a)] = frozenset(rel)
        names = dict(d.get("display_names", {}))
        return cls(classes, names, activities, dict(d.get("paper_reference", {})))


def load_activity_map(path: str | Path | None = None) -> ActivityMap:
    """Load the activity map: ``path``, or the copy shipped with the package."""
    if path is None:
        text = resources.files("tmm_prob").joinpath("data/activities.json").read_text()
        where = "tmm_prob/data/activities.json"
    else:
        text = Path(path).read_text()
        where = str(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{where} is not valid JSON: {exc}") from exc
    return ActivityMap.from_dict(data, where=where)


def display_name(cls: str, activity_map: ActivityMap | None = None) -> str:
    """Spoken form of a class: from the map when given, else the class name."""
    return cls if activity_map is None else activity_map.name(cls)

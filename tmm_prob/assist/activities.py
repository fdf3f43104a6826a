"""The activity → relevant-classes ground truth shipped as package data (``tmm_prob/data/activities.json``)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import FormatError
from ..io.files import read_json
from ..validation import describe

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
    def from_dict(cls, d: Any, where: str = "activity map") -> ActivityMap:
        """Build from the JSON layout of ``activities.json``; a bad field raises FormatError naming it.

        ``object_classes`` must be a list of distinct non-empty strings, ``activities`` an object mapping
        each activity to a list of those classes, ``display_names`` (optional) an object of strings and
        ``paper_reference`` (optional) an object.
        """
        if not isinstance(d, Mapping):
            raise FormatError(f"{where} must be a JSON object, got {type(d).__name__}")
        for key in ("object_classes", "activities"):
            if key not in d:
                raise FormatError(f"{where} is missing the field {key!r}")
        raw_classes = d["object_classes"]
        if not isinstance(raw_classes, list) or not all(isinstance(c, str) and c for c in raw_classes):
            raise FormatError(f"{where}: field 'object_classes' must be a list of non-empty strings, "
                              f"got {describe(raw_classes)}")
        classes = tuple(raw_classes)
        if len(set(classes)) != len(classes):
            dup = sorted({c for c in classes if classes.count(c) > 1})
            raise FormatError(f"{where}: field 'object_classes' lists classes twice: {describe(dup, 200)}")
        acts = d["activities"]
        if not isinstance(acts, Mapping):
            raise FormatError(f"{where}: field 'activities' must be an object, got {type(acts).__name__}")
        known = set(classes)
        activities: dict[str, frozenset[str]] = {}
        for a, rel in acts.items():
            if not isinstance(rel, list) or not all(isinstance(c, str) for c in rel):
                raise FormatError(f"{where}: field 'activities.{a}' must be a list of class names, "
                                  f"got {describe(rel)}")
            unknown = sorted(set(rel) - known)
            if unknown:
                raise FormatError(f"{where}: activity {a!r} lists classes not in 'object_classes': "
                                  f"{describe(unknown, 200)}")
            activities[str(a)] = frozenset(rel)
        names = d.get("display_names", {})
        if not isinstance(names, Mapping) or not all(isinstance(v, str) for v in names.values()):
            raise FormatError(f"{where}: field 'display_names' must be an object of strings, got {describe(names)}")
        reference = d.get("paper_reference", {})
        if not isinstance(reference, Mapping):
            raise FormatError(f"{where}: field 'paper_reference' must be an object, got {type(reference).__name__}")
        return cls(classes, dict(names), activities, dict(reference))


def load_activity_map(path: str | Path | None = None) -> ActivityMap:
    """Load the activity map: ``path``, or the copy shipped with the package.

    Raises
    ------
    FormatError
        The file is missing, a folder, not UTF-8 text, not JSON (or nested too deeply), or a field is
        missing or malformed (a one-line message naming the file and the field).
    """
    if path is None:
        where = "tmm_prob/data/activities.json"
        data = json.loads(resources.files("tmm_prob").joinpath("data/activities.json").read_text())
    else:
        where = f"activity map {path}"
        data = read_json(path, "activity map")
    return ActivityMap.from_dict(data, where=where)


def display_name(cls: str, activity_map: ActivityMap | None = None) -> str:
    """Spoken form of a class: from the map when given, else the class name."""
    return cls if activity_map is None else activity_map.name(cls)

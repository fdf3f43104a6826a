"""tmm_prob — probabilistic inference of a person's world belief from a following robot.

Importing the package is light: the public names below are loaded on first
use (PEP 562), so ``import tmm_prob`` imports neither numpy nor scipy, and
``from tmm_prob import smcc`` imports numpy but not scipy (scipy.optimize and
scipy.stats are imported inside the functions that need them).  torch,
transformers, open3d and gtsam are imported where they are used.
"""

from __future__ import annotations

import importlib
import logging
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .belief import BeliefState, GaussianComponent, ObjectBelief, load_belief, save_belief
    from .errors import FormatError, InputTypeError, NotInitializedError, TmmProbError, ValidationError
    from .metrics import gospa, smcc, smcc_per_object
    from .observation import Frame, Observation, PersonSighting, SensorView

__version__ = "0.1.0"

# Public name -> the submodule that defines it.
_LAZY = {
    "BeliefState": "belief",
    "GaussianComponent": "belief",
    "ObjectBelief": "belief",
    "load_belief": "belief",
    "save_belief": "belief",
    "Frame": "observation",
    "Observation": "observation",
    "PersonSighting": "observation",
    "SensorView": "observation",
    "smcc": "metrics",
    "smcc_per_object": "metrics",
    "gospa": "metrics",
    "TmmProbError": "errors",
    "ValidationError": "errors",
    "InputTypeError": "errors",
    "FormatError": "errors",
    "NotInitializedError": "errors",
}

__all__ = [
    "BeliefState",
    "GaussianComponent",
    "ObjectBelief",
    "load_belief",
    "save_belief",
    "Frame",
    "Observation",
    "PersonSighting",
    "SensorView",
    "smcc",
    "smcc_per_object",
    "gospa",
    "TmmProbError",
    "ValidationError",
    "InputTypeError",
    "FormatError",
    "NotInitializedError",
    "__version__",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


logging.getLogger(__name__).addHandler(logging.NullHandler())

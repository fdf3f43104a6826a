"""tmm_prob — probabilistic inference of a person's world belief from a following robot.

Importing the package is light: numpy and scipy only.  torch, transformers,
open3d and gtsam are imported where they are used.
"""

from __future__ import annotations

import logging

from .belief import BeliefState, GaussianComponent, ObjectBelief, load_belief, save_belief
from .errors import FormatError, InputTypeError, NotInitializedError, TmmProbError, ValidationError
from .metrics import gospa, smcc, smcc_per_object
from .observation import Frame, Observation, PersonSighting, SensorView

__version__ = "0.1.0"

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

logging.getLogger(__name__).addHandler(logging.NullHandler())

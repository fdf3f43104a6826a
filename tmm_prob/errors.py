"""The exception family of tmm_prob.

Every error the library raises on purpose derives from :class:`TmmProbError`,
so that the command line can turn known errors into a one-line message and
keep tracebacks for real bugs (the pattern of evo's ``EvoException``).
Validation errors also derive from the built-in ``ValueError`` / ``TypeError``
so that ordinary ``except ValueError`` code keeps working.
"""

from __future__ import annotations

__all__ = [
    "TmmProbError",
    "ValidationError",
    "InputTypeError",
    "FormatError",
    "NotInitializedError",
]


class TmmProbError(Exception):
    """Base class of every error raised on purpose by tmm_prob."""


class ValidationError(TmmProbError, ValueError):
    """A value at a public boundary is invalid (the message names the field and the value)."""


class InputTypeError(TmmProbError, TypeError):
    """A value at a public boundary has the wrong type."""


class FormatError(TmmProbError, ValueError):
    """A file (belief, map, episode, household) is malformed; the message names the bad field."""


class NotInitializedError(TmmProbError, RuntimeError):
    """An estimator was queried before ``initialize`` was called."""

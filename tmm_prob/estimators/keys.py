"""GTSAM keys of the factor-graph estimator, built in one place.

Two kinds of variables live in the graph:

* ``l<n>`` — a ``Point3`` landmark: one object *segment* (an object gets a
  new segment when it is judged relocated, and a new key every time the
  segment is re-inserted into a fresh window of the incremental solver);
* ``x<n>`` — a ``Pose3`` camera pose of one frame.

``n`` is a running counter owned by :class:`KeyAllocator`, so a key is never
reused within one estimator, whatever windows come and go.  The keys are
``gtsam.symbol_shorthand`` symbols, so GTSAM prints them readably.
"""

from __future__ import annotations

import gtsam
from gtsam.symbol_shorthand import L, X

__all__ = ["KeyAllocator", "landmark_key", "pose_key", "key_label"]


def landmark_key(n: int) -> int:
    """Key of the ``n``-th landmark variable (``l<n>``)."""
    return int(L(int(n)))


def pose_key(n: int) -> int:
    """Key of the ``n``-th pose variable (``x<n>``)."""
    return int(X(int(n)))


def key_label(key: int) -> str:
    """Readable name of a key, e.g. ``"l12"``."""
    return gtsam.Symbol(int(key)).string()


class KeyAllocator:
    """Hands out fresh landmark and pose keys (never the same twice)."""

    def __init__(self) -> None:
        self._n_landmarks = 0
        self._n_poses = 0

    def landmark(self) -> int:
        """A new landmark key."""
        key = landmark_key(self._n_landmarks)
        self._n_landmarks += 1
        return key

    def pose(self) -> int:
        """A new pose key."""
        key = pose_key(self._n_poses)
        self._n_poses += 1
        return key

    @property
    def counts(self) -> tuple[int, int]:
        """(landmark keys, pose keys) handed out so far."""
        return self._n_landmarks, self._n_poses

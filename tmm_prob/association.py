"""Per-class assignment of detections to known objects, shared by both estimators.

Two solvers live here:

* :func:`min_cost_assignment` — the plain minimum-total-cost 1:1 assignment
  (Hungarian, via ``scipy.optimize.linear_sum_assignment``) of a rectangular
  cost matrix.  The deterministic baseline (the paper's Algorithm 1) uses it
  on Euclidean distances.
* :func:`gated_assignment` — the probabilistic association of the factor
  graph: a match block (squared Mahalanobis costs, gated), a relocation
  column per object, and a false-positive column per detection, solved
  jointly on the augmented matrix::

                 objects (m)        relocations (m)      false positives (n)
      det 1  [ c11 .. c1m   |   r1  ..  rm        |   f1   BIG ..  BIG ]
      ...    [              |                     |                     ]
      det n  [ cn1 .. cnm   |   r1  ..  rm        |   BIG ..  BIG  fn  ]

  A gated-out match costs ``BIG`` (never chosen while any alternative
  exists).  Every detection can always be explained as a false positive, so
  the problem is always feasible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["min_cost_assignment", "gated_assignment", "Assignment", "BIG_COST"]

#: Cost standing in for "not allowed" (finite, so the solver never meets an infeasible matrix).
BIG_COST = 1e12


def min_cost_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-total-cost 1:1 assignment of rows to columns of a rectangular matrix.

    With more rows than columns some rows stay unassigned (and vice versa).

    Parameters
    ----------
    cost : ndarray, shape (n, m)

    Returns
    -------
    rows, cols : ndarray of int
        Matched pairs, ``min(n, m)`` of them, sorted by row.
    """
    cost = np.asarray(cost, dtype=float)
    if cost.ndim != 2:
        raise ValueError(f"cost must be a 2-D matrix, got shape {cost.shape}")
    if cost.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    from scipy.optimize import linear_sum_assignment  # lazy: keeps `import tmm_prob` and --help light

    rows, cols = linear_sum_assignment(cost)
    return rows, cols


@dataclass(frozen=True)
class Assignment:
    """The outcome of :func:`gated_assignment` for one detection.

    Attributes
    ----------
    detection : int
        Row index.
    kind : {"match", "relocation", "false_positive"}
    target : int or None
        Column index of the object (for a match or a relocation).
    cost : float
        The cost paid.
    """

    detection: int
    kind: str
    target: int | None
    cost: float


def gated_assignment(
    match_cost: np.ndarray,
    relocation_cost: np.ndarray | None,
    false_positive_cost: float | np.ndarray,
) -> list[Assignment]:
    """Jointly assign detections to matches, relocations or false positives.

    Parameters
    ----------
    match_cost : ndarray, shape (n, m)
        Cost of detection i being object j where it is believed to be; ``inf``
        (or anything >= :data:`BIG_COST`) where the pair is gated out.
    relocation_cost : ndarray, shape (m,) or (n, m), or None
        Cost of object j having moved to where detection i is: one value per
        object (the same for every detection) or one per pair; ``None``
        disables relocation.
    false_positive_cost : float or ndarray, shape (n,)
        Cost of detection i being spurious.

    Returns
    -------
    list of Assignment
        One per detection, in row order.
    """
    C = np.asarray(match_cost, dtype=float)
    if C.ndim != 2:
        raise ValueError(f"match_cost must be a 2-D matrix, got shape {C.shape}")
    n, m = C.shape
    if n == 0:
        return []
    C = np.where(np.isfinite(C), np.minimum(C, BIG_COST), BIG_COST)
    fp = np.broadcast_to(np.asarray(false_positive_cost, dtype=float), (n,))
    blocks = [C]
    if relocation_cost is not None and m > 0:
        r = np.asarray(relocation_cost, dtype=float)
        if r.shape not in ((m,), (n, m)):
            raise ValueError(f"relocation_cost must have shape ({m},) or ({n}, {m}), got {r.shape}")
        r = np.where(np.isfinite(r), np.minimum(r, BIG_COST), BIG_COST)
        blocks.append(np.broadcast_to(r, (n, m)))
    F = np.full((n, n), BIG_COST)
    np.fill_diagonal(F, fp)
    blocks.append(F)
    A = np.hstack(blocks)
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(A)
    out: list[Assignment] = []
    n_reloc = m if len(blocks) == 3 else 0
    for i, j in zip(rows, cols):
        cost = float(A[i, j])
        if j < m and cost < BIG_COST:
            out.append(Assignment(int(i), "match", int(j), cost))
        elif m <= j < m + n_reloc and cost < BIG_COST:
            out.append(Assignment(int(i), "relocation", int(j - m), cost))
        else:
            out.append(Assignment(int(i), "false_positive", None, float(fp[i])))
    return sorted(out, key=lambda a: a.detection)

"""Shortest 8-connected paths on an occupancy grid (used by the simulator's agents and the human-trajectory inference).

The search is scikit-image's :class:`~skimage.graph.MCP_Geometric` — a
compiled Dijkstra over the 8-connected grid whose move costs are the
Euclidean step lengths (1 or √2 cells), so the returned path is exactly the
optimal octile path an A* with an octile heuristic would find.  Blocked and
unknown cells are impassable.  Start and goal are snapped to the nearest free
cell; an unreachable goal yields a straight-line fallback flagged as such,
never an exception (a streaming caller must not die on one bad sighting).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..validation import check_array
from .occupancy import OccupancyGrid

__all__ = ["GridPath", "shortest_path", "snap_to_free", "path_length"]


@dataclass(frozen=True)
class GridPath:
    """A path in the world frame.

    Attributes
    ----------
    points : ndarray, shape (N, 2)
        Waypoints (cell centres, then the snapped goal), metres, world frame; N >= 2.
    reachable : bool
        False when no free path existed and ``points`` is the straight-line fallback.
    snapped_start, snapped_goal : bool
        Whether start / goal had to be moved to the nearest free cell.
    """

    points: np.ndarray
    reachable: bool
    snapped_start: bool = False
    snapped_goal: bool = False

    @property
    def length(self) -> float:
        """Path length, metres."""
        return path_length(self.points)


def path_length(points: np.ndarray) -> float:
    """Sum of segment lengths of a polyline (N, 2), metres."""
    p = np.asarray(points, dtype=float)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def snap_to_free(grid: OccupancyGrid, xy: np.ndarray) -> tuple[np.ndarray, bool]:
    """The centre of the free cell nearest to ``xy`` (and whether it moved).

    A point already in a free cell is returned unchanged.  Points off the map
    are snapped onto it.
    """
    from scipy import ndimage

    xy = check_array(xy, "xy", shape=(2,))
    cell = grid.world_to_cell(xy)
    free = ~grid.blocked
    if grid.in_bounds(cell) and free[cell[1], cell[0]]:
        return xy.copy(), False
    if not free.any():
        return xy.copy(), False
    # nearest free cell: distance transform of the blocked mask returns the nearest zero (free) index
    _, (iy, ix) = ndimage.distance_transform_edt(~free, return_indices=True)
    h, w = grid.shape
    cx, cy = int(np.clip(cell[0], 0, w - 1)), int(np.clip(cell[1], 0, h - 1))
    target = np.array([ix[cy, cx], iy[cy, cx]])
    return grid.cell_to_world(target), True


def shortest_path(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray) -> GridPath:
    """Optimal 8-connected path from ``start`` to ``goal`` (world (x, y), metres) on ``grid``.

    Parameters
    ----------
    grid : OccupancyGrid
        Inflate it by the body radius first (:meth:`OccupancyGrid.inflate`) for a body of non-zero size.
    start, goal : array_like, shape (2,) (a third coordinate is ignored)

    Returns
    -------
    GridPath
        The path from the (snapped) start to the (snapped) goal.
    """
    from skimage.graph import MCP_Geometric

    s_raw = check_array(start, "start")[:2]
    g_raw = check_array(goal, "goal")[:2]
    s, s_snapped = snap_to_free(grid, s_raw)
    g, g_snapped = snap_to_free(grid, g_raw)
    cs, cg = grid.world_to_cell(s), grid.world_to_cell(g)
    if not (grid.in_bounds(cs) and grid.in_bounds(cg)):
        return GridPath(np.stack([s_raw, g_raw]), False, s_snapped, g_snapped)
    if np.array_equal(cs, cg):
        return GridPath(np.stack([s, g]), True, s_snapped, g_snapped)
    costs = np.where(grid.blocked, np.inf, 1.0)
    mcp = MCP_Geometric(costs, fully_connected=True)
    start_rc, goal_rc = (int(cs[1]), int(cs[0])), (int(cg[1]), int(cg[0]))
    cum, _ = mcp.find_costs([start_rc], [goal_rc], find_all_ends=True)
    if not np.isfinite(cum[goal_rc]):
        return GridPath(np.stack([s, g]), False, s_snapped, g_snapped)
    rc = np.asarray(mcp.traceback(goal_rc))
    pts = grid.cell_to_world(rc[:, ::-1])
    pts[0], pts[-1] = s, g
    return GridPath(pts, True, s_snapped, g_snapped)

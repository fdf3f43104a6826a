"""The person's path between two sightings: an optimal grid path, time-parameterised, with headings.

Between two sightings the robot does not see the person; the most probable
route is the shortest one through free space for a body of radius
``body_radius_m`` (DESIGN section 5).  :class:`PathPlanner` finds it with
scikit-image's compiled Dijkstra (:class:`~skimage.graph.MCP_Geometric`,
8-connected, step costs 1 and √2, i.e. exactly the octile path an A* with an
octile heuristic returns) and keeps what can be reused between queries: the
inflated grid, the nearest-free-cell index (for snapping) and the MCP objects.

Speed.  A Dijkstra across a 400 x 400 grid (20 m at 0.05 m) costs ~40 ms
here.  By default the search runs on cells of about ``search_cell_m`` = 0.1 m
(the inflated grid pooled 2 x 2, a pooled cell blocked when any of its cells
is): four times fewer cells, ~10 ms, plus ~3 ms for the lower bound below.  The result is optimal on the pooled
grid and *near-optimal* on the fine one: the pooled obstacles are up to one
pooled cell fatter, so the path can be longer by about a cell per obstacle it
skirts.  Two checks keep it honest.  Reachability stays exact: when the
pooled grid closes a passage the fine grid leaves open, the fine search runs.
And a detour forced by a passage the pooling closed is caught by comparing
with a lower bound — the optimum on an *optimistic* pooling (free where any
cell is free) at twice the pooling factor, minus its discretisation — and
replaced by the fine search when the pooled path exceeds it by more than
``tolerance`` (5 %) plus two cells.  Over 40 random queries on the benchmark
house the result is 1-1.5 % longer than the exact optimum at the median and
at most ~3 % (``benchmarks/bench_human.py`` measures it).
``search_cell_m=None`` gives the exact fine-grid optimum.

:func:`trajectory_between` turns a path into a :class:`Trajectory` — times,
eye positions, headings and heading uncertainties at regularly spaced
samples — under a constant-speed assumption: the person left the first
sighting at its time and reached the second at its time.  The heading
follows the path tangent and blends into the measured gaze near each
sighting; far from a sighting its uncertainty is ``path_heading_sigma_rad``
(people look around as they walk).  An unreachable goal gives a straight
line flagged ``reachable=False``, never an exception.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..errors import InputTypeError, ValidationError
from ..observation import PersonSighting
from ..validation import check_array, check_int, check_positive
from ..world.occupancy import OccupancyGrid
from ..world.planning import GridPath, path_length

__all__ = [
    "TrajectoryParams",
    "Trajectory",
    "FreeSpace",
    "PathPlanner",
    "trajectory_between",
    "trajectory_from_poses",
    "trajectory_at_sighting",
    "sample_speeds",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrajectoryParams:
    """Parameters of the path inference.

    Attributes
    ----------
    body_radius_m : float
        Walls and furniture are inflated by this radius before planning, metres.
    search_cell_m : float or None
        Plan on cells of about this size (the grid pooled by
        ``round(search_cell_m / resolution)``); ``None`` plans on the grid
        itself (exactly optimal, slower).  Metres.
    sample_dt_s : float
        Time between trajectory samples, seconds.
    max_spacing_m : float
        Samples are also at most this far apart along the path, metres.
    max_samples : int
        Upper bound on samples per trajectory (a long gap is sampled coarser).
    heading_window_m : float
        The path tangent at a sample is the direction over this arc length, metres.
    gaze_blend_m : float
        Within this path length of a sighting the heading blends into its measured gaze, metres.
    path_heading_sigma_rad : float
        Heading uncertainty far from a sighting, radians.
    eye_height_m : float
        Eye height used when a sighting has no head position, metres above the floor.
    """

    body_radius_m: float = 0.2
    search_cell_m: float | None = 0.1
    sample_dt_s: float = 0.25
    max_spacing_m: float = 0.5
    max_samples: int = 400
    heading_window_m: float = 0.6
    gaze_blend_m: float = 1.0
    path_heading_sigma_rad: float = 0.7
    eye_height_m: float = 1.6

    def __post_init__(self) -> None:
        check_positive(self.body_radius_m, "body_radius_m", allow_zero=True)
        if self.search_cell_m is not None:
            check_positive(self.search_cell_m, "search_cell_m")
        for name in ("sample_dt_s", "max_spacing_m", "heading_window_m", "path_heading_sigma_rad",
                     "eye_height_m"):
            check_positive(getattr(self, name), name)
        check_positive(self.gaze_blend_m, "gaze_blend_m", allow_zero=True)
        check_int(self.max_samples, "max_samples", 1)


@dataclass(frozen=True)
class Trajectory:
    """Poses of the person at sample times.

    Attributes
    ----------
    times : ndarray, shape (N,)
        Seconds, increasing.
    eyes : ndarray, shape (N, 3)
        Eye points, metres, world frame.
    headings : ndarray, shape (N,)
        Gaze yaw, radians about +z from +x.
    heading_sigma : ndarray, shape (N,)
        1-sigma of the heading, radians.
    dwell_s : ndarray, shape (N,)
        Time each sample stands for, seconds (sums to the covered interval).
    reachable : bool
        False when no free path existed and the positions follow a straight line.
    mode : str
        ``"astar"``, ``"ground_truth"`` or ``"none"``.
    snapped : bool
        Whether the planner had to move the start or the goal to free space.
    length_m : float
        Length of the path, metres.
    speed_m_s : ndarray, shape (N,), or None
        Walking speed at each sample, metres per second (None: from the positions and times).
    branch : ndarray of int, shape (N,), or None
        With several path hypotheses on common times (:func:`~tmm_prob.human.prism.merge_branches`):
        the hypothesis each sample belongs to.  None: one path.
    branch_weights : ndarray, shape (M,), or None
        The weights of those hypotheses (sum to 1).
    """

    times: np.ndarray
    eyes: np.ndarray
    headings: np.ndarray
    heading_sigma: np.ndarray
    dwell_s: np.ndarray
    reachable: bool = True
    mode: str = "astar"
    snapped: bool = False
    length_m: float = 0.0
    speed_m_s: np.ndarray | None = None
    branch: np.ndarray | None = None
    branch_weights: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.times)

    @property
    def positions(self) -> np.ndarray:
        """Floor-plane positions, shape (N, 2), metres."""
        return self.eyes[:, :2]


class FreeSpace:
    """Nearest-free-cell lookup on a grid, computed once (one distance transform).

    Parameters
    ----------
    grid : OccupancyGrid
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise InputTypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        self.grid = grid
        self._free = ~grid.blocked
        self._index: tuple[np.ndarray, np.ndarray] | None = None

    def _nearest_index(self) -> tuple[np.ndarray, np.ndarray]:
        if self._index is None:
            from scipy import ndimage

            _, (iy, ix) = ndimage.distance_transform_edt(~self._free, return_indices=True)
            self._index = (iy, ix)
        return self._index

    def is_free(self, xy: np.ndarray) -> bool:
        """Whether the point ``xy`` (2,) lies in a free cell of the grid."""
        cell = self.grid.world_to_cell(np.asarray(xy, dtype=float)[:2])
        return bool(self.grid.in_bounds(cell) and self._free[cell[1], cell[0]])

    def snap(self, xy: np.ndarray) -> tuple[np.ndarray, bool]:
        """The point itself when it is in a free cell, else the centre of the nearest free cell; and whether it moved.

        A point off the map goes to the free cell nearest to the border cell below it.
        With no free cell at all the point is returned unchanged (and not flagged).
        """
        xy = np.asarray(xy, dtype=float)[:2]
        if self.is_free(xy) or not self._free.any():
            return xy.copy(), False
        iy, ix = self._nearest_index()
        h, w = self.grid.shape
        cell = self.grid.world_to_cell(xy)
        cx, cy = int(np.clip(cell[0], 0, w - 1)), int(np.clip(cell[1], 0, h - 1))
        return self.grid.cell_to_world(np.array([ix[cy, cx], iy[cy, cx]])), True


class PathPlanner:
    """Shortest 8-connected paths on one grid, with everything reusable cached.

    Parameters
    ----------
    grid : OccupancyGrid
        The map (not inflated: the planner inflates it by ``body_radius_m``).
    body_radius_m : float
        Metres.
    search_cell_m : float or None
        See :class:`TrajectoryParams`.
    tolerance : float
        A pooled path longer than ``(1 + tolerance)`` x the optimistic lower
        bound (plus two pooled cells of discretisation) is replaced by the
        exact fine search.

    Attributes
    ----------
    inflated : OccupancyGrid
        The grid the person's centre must stay in.
    factor : int
        Pooling factor of the search grid (1: the inflated grid itself).
    stats : Counter
        ``paths``, ``coarse``, ``coarse_detour``, ``fine``, ``fine_fallback``, ``unreachable``, ``snapped``.
    """

    def __init__(
        self, grid: OccupancyGrid, body_radius_m: float = 0.2, search_cell_m: float | None = 0.1,
        tolerance: float = 0.05,
    ) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise InputTypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        self.grid = grid
        self.body_radius_m = check_positive(body_radius_m, "body_radius_m", allow_zero=True)
        self.tolerance = check_positive(tolerance, "tolerance", allow_zero=True)
        self.inflated = grid.inflate(self.body_radius_m)
        if self.inflated.blocked.all() and not grid.blocked.all():
            log.warning("inflating by %.2f m closes every free cell; planning on the grid itself", body_radius_m)
            self.inflated = grid
        self.free = FreeSpace(self.inflated)
        if search_cell_m is None:
            self.factor = 1
        else:
            self.factor = max(1, int(round(check_positive(search_cell_m, "search_cell_m") / grid.resolution)))
        self.coarse: OccupancyGrid | None = None
        self.coarse_free: FreeSpace | None = None
        if self.factor > 1:
            f = self.factor
            b = self.inflated.blocked
            h, w = b.shape
            hp, wp = -(-h // f) * f, -(-w // f) * f
            padded = np.ones((hp, wp), dtype=bool)
            padded[:h, :w] = b
            blocks = padded.reshape(hp // f, f, wp // f, f)
            self.coarse = OccupancyGrid(blocks.any(axis=(1, 3)), grid.resolution * f, grid.origin)
            self.coarse_free = FreeSpace(self.coarse)
            # optimistic pooling (free where any cell is free) at twice the pooling: its optimum bounds the
            # fine one from below (up to the discretisation) and costs a quarter of the pooled search
            f2 = 2 * f
            hp2, wp2 = -(-h // f2) * f2, -(-w // f2) * f2
            padded2 = np.ones((hp2, wp2), dtype=bool)
            padded2[:h, :w] = b
            self._optimistic = OccupancyGrid(padded2.reshape(hp2 // f2, f2, wp2 // f2, f2).all(axis=(1, 3)),
                                             grid.resolution * f2, grid.origin)
        self._mcp: dict[str, object] = {}
        self.stats: Counter = Counter()

    def _search(self, which: str, grid: OccupancyGrid, cs: np.ndarray, cg: np.ndarray) -> np.ndarray | None:
        """Cells (ix, iy) of the optimal path on ``grid`` between two free cells, or None when unreachable."""
        from skimage.graph import MCP_Geometric

        mcp = self._mcp.get(which)
        if mcp is None:
            mcp = MCP_Geometric(np.where(grid.blocked, np.inf, 1.0), fully_connected=True)
            self._mcp[which] = mcp
        start_rc, goal_rc = (int(cs[1]), int(cs[0])), (int(cg[1]), int(cg[0]))
        cum, _ = mcp.find_costs([start_rc], [goal_rc])
        if not np.isfinite(cum[goal_rc]):
            return None
        return np.asarray(mcp.traceback(goal_rc))[:, ::-1]

    def plan(self, start: np.ndarray, goal: np.ndarray) -> GridPath:
        """The shortest free path from ``start`` to ``goal`` (world (x, y), metres; a z is ignored).

        Returns
        -------
        GridPath
            Waypoints from the (snapped) start to the (snapped) goal; ``reachable=False``
            with a straight segment when no free path exists.
        """
        s_raw = check_array(start, "start")[:2]
        g_raw = check_array(goal, "goal")[:2]
        if s_raw.shape != (2,) or g_raw.shape != (2,):
            raise ValidationError(f"start and goal must have 2 or 3 coordinates, got {start!r} and {goal!r}")
        self.stats["paths"] += 1
        s, s_snapped = self.free.snap(s_raw)
        g, g_snapped = self.free.snap(g_raw)
        if s_snapped or g_snapped:
            self.stats["snapped"] += 1
        fine = self.inflated
        cs, cg = fine.world_to_cell(s), fine.world_to_cell(g)
        if not (fine.in_bounds(cs) and fine.in_bounds(cg)) or not (self.free.is_free(s) and self.free.is_free(g)):
            self.stats["unreachable"] += 1
            return GridPath(np.stack([s, g]), False, s_snapped, g_snapped)
        if np.array_equal(cs, cg):
            return GridPath(np.stack([s, g]), True, s_snapped, g_snapped)
        if self.coarse is not None:
            pts = self._plan_coarse(s, g)
            if pts is not None:
                self.stats["coarse"] += 1
                return GridPath(pts, True, s_snapped, g_snapped)
            self.stats["fine_fallback"] += 1
        cells = self._search("fine", fine, cs, cg)
        if cells is None:
            self.stats["unreachable"] += 1
            return GridPath(np.stack([s, g]), False, s_snapped, g_snapped)
        self.stats["fine"] += 1
        pts = fine.cell_to_world(cells)
        pts[0], pts[-1] = s, g
        return GridPath(pts, True, s_snapped, g_snapped)

    def _plan_coarse(self, s: np.ndarray, g: np.ndarray) -> np.ndarray | None:
        """Waypoints via the pooled grid, or None when it cannot certify a free path (then the fine search runs)."""
        coarse, cfree = self.coarse, self.coarse_free
        cs_pt, _ = cfree.snap(s)
        cg_pt, _ = cfree.snap(g)
        cs, cg = coarse.world_to_cell(cs_pt), coarse.world_to_cell(cg_pt)
        if not (cfree.is_free(cs_pt) and cfree.is_free(cg_pt)):
            return None
        if np.array_equal(cs, cg):
            cells = cs[None]
        else:
            cells = self._search("coarse", coarse, cs, cg)
            if cells is None:
                return None
        mid = coarse.cell_to_world(cells)
        # attach the exact end points; the links to the pooled path must be free on the fine grid
        links = self.inflated.segments_blocked(np.stack([s, mid[-1]]), np.stack([mid[0], g]))
        if links.any():
            return None
        pts = np.vstack([s, mid, g])
        # near-optimality check against the optimistic pooled grid: a detour forced by a passage that the
        # conservative pooling closed shows as a gap between the two, and the fine search runs instead
        opt = self._optimistic
        cs_o, cg_o = opt.world_to_cell(s), opt.world_to_cell(g)
        if not np.array_equal(cs_o, cg_o):
            low = self._search("optimistic", opt, cs_o, cg_o)
            if low is not None:
                lower = path_length(opt.cell_to_world(low)) - 2.0 * opt.resolution * math.sqrt(2.0)
                if path_length(pts) > (1.0 + self.tolerance) * lower + 2.0 * opt.resolution:
                    self.stats["coarse_detour"] += 1
                    return None
        return pts


# --------------------------------------------------------------------------
# Time parameterisation
# --------------------------------------------------------------------------
def _wrap(a: np.ndarray | float) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _eye_height(s: PersonSighting, params: TrajectoryParams) -> float:
    hp = s.head_position
    if hp is not None:
        hp = np.asarray(hp, dtype=float)
        if hp.shape == (3,) and np.all(np.isfinite(hp)):
            return float(hp[2])
    return params.eye_height_m


def _sample_count(duration: float, length: float, params: TrajectoryParams) -> int:
    n = max(math.ceil(duration / params.sample_dt_s - 1e-9), math.ceil(length / params.max_spacing_m - 1e-9), 1)
    return int(min(n, params.max_samples))


def _headings_along(points: np.ndarray, s: np.ndarray, window: float) -> np.ndarray:
    """Tangent yaw of a polyline at arc lengths ``s``."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    total = cum[-1]
    lo = np.clip(s - window / 2, 0.0, total)
    hi = np.clip(s + window / 2, 0.0, total)
    p_lo = np.stack([np.interp(lo, cum, points[:, 0]), np.interp(lo, cum, points[:, 1])], axis=1)
    p_hi = np.stack([np.interp(hi, cum, points[:, 0]), np.interp(hi, cum, points[:, 1])], axis=1)
    d = p_hi - p_lo
    return np.arctan2(d[:, 1], d[:, 0])


def trajectory_between(
    path: GridPath,
    start: PersonSighting,
    end: PersonSighting,
    params: TrajectoryParams | None = None,
) -> Trajectory:
    """Time-parameterise ``path`` between two sightings.

    Samples are at times ``t0 + (k + 1) * dt`` for ``k = 0..N-1`` (the last
    is the second sighting; the first sighting itself belongs to the previous
    interval), at constant speed along the path.  The heading is the path
    tangent, blended (as unit vectors) into the measured gaze within
    ``gaze_blend_m`` of either sighting; its uncertainty blends from the
    sighting's ``gaze_sigma_rad`` to ``path_heading_sigma_rad``.  When the
    person barely moved, the heading turns from the first gaze to the second
    along the shorter arc.

    Parameters
    ----------
    path : GridPath
        From the first sighting's position to the second's.
    start, end : PersonSighting
        Already screened (finite, unit gaze), ``end.t >= start.t``.
    params : TrajectoryParams, optional

    Returns
    -------
    Trajectory
    """
    params = params or TrajectoryParams()
    t0, t1 = float(start.t), float(end.t)
    if not t1 >= t0:
        raise ValidationError(f"end.t must be >= start.t, got {t1!r} < {t0!r}")
    pts = np.asarray(path.points, dtype=float)
    length = path_length(pts)
    n = _sample_count(t1 - t0, length, params)
    frac = np.arange(1, n + 1) / n
    times = t0 + frac * (t1 - t0)
    s = frac * length
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if length > 0:
        xy = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=1)
    else:
        xy = np.repeat(pts[-1:], n, axis=0)
    z0, z1 = _eye_height(start, params), _eye_height(end, params)
    eyes = np.column_stack([xy, z0 + frac * (z1 - z0)])
    h0, h1 = start.heading, end.heading
    sig0, sig1 = float(start.gaze_sigma_rad), float(end.gaze_sigma_rad)
    sig_path = params.path_heading_sigma_rad
    if length < 0.5 * params.heading_window_m:
        headings = h0 + frac * _wrap(h1 - h0)
        sigma = np.maximum(sig0 + frac * (sig1 - sig0), np.minimum(sig_path, np.sin(np.pi * frac) * sig_path))
    else:
        tangent = _headings_along(pts, s, params.heading_window_m)
        blend = max(params.gaze_blend_m, 1e-9)
        a1 = np.clip(1.0 - (length - s) / blend, 0.0, 1.0)
        a0 = np.clip(1.0 - s / blend, 0.0, 1.0) * (1.0 - a1)
        ap = 1.0 - a0 - a1
        vx = ap * np.cos(tangent) + a0 * np.cos(h0) + a1 * np.cos(h1)
        vy = ap * np.sin(tangent) + a0 * np.sin(h0) + a1 * np.sin(h1)
        headings = np.arctan2(vy, vx)
        sigma = ap * sig_path + a0 * sig0 + a1 * sig1
    dwell = np.full(n, (t1 - t0) / n)
    return Trajectory(times, eyes, _wrap(headings), sigma, dwell, bool(path.reachable), "astar",
                      bool(path.snapped_start or path.snapped_goal), length)


def sample_speeds(traj, fallback_m_s: float = 0.0) -> np.ndarray:
    """Per sample, the walking speed ``traj`` carries (``speed_m_s``), else the one its positions and strictly
    increasing times give, else ``fallback_m_s``; metres per second."""
    speed = getattr(traj, "speed_m_s", None)
    if speed is not None:
        return np.asarray(speed, dtype=float)
    if len(traj) > 1 and np.all(np.diff(traj.times) > 0):
        return np.hypot(*np.gradient(traj.eyes[:, :2], traj.times, axis=0).T)
    return np.full(len(traj), float(fallback_m_s))


def trajectory_at_sighting(
    sighting: PersonSighting, dwell_s: float, params: TrajectoryParams | None = None
) -> Trajectory:
    """A one-sample trajectory: the person at the sighting, for ``dwell_s`` seconds (the ``none`` mode)."""
    params = params or TrajectoryParams()
    dwell_s = check_positive(dwell_s, "dwell_s", allow_zero=True)
    eye = np.array([[sighting.position[0], sighting.position[1], _eye_height(sighting, params)]])
    return Trajectory(np.array([float(sighting.t)]), eye, np.array([sighting.heading]),
                      np.array([float(sighting.gaze_sigma_rad)]), np.array([dwell_s]), True, "none", False, 0.0)


def trajectory_from_poses(
    times: np.ndarray,
    eyes: np.ndarray,
    headings: np.ndarray,
    heading_sigma_rad: float = 0.05,
    t_start: float | None = None,
) -> Trajectory:
    """A trajectory from known poses (the ``ground_truth`` mode of the ablation).

    Parameters
    ----------
    times : array_like, shape (N,)
        Seconds, non-decreasing.
    eyes : array_like, shape (N, 3) or (N, 2)
        Eye points (a 2-column input gets a zero height), metres.
    headings : array_like, shape (N,)
        Gaze yaw, radians.
    heading_sigma_rad : float
        Heading uncertainty given to every pose, radians.
    t_start : float, optional
        Start of the covered interval (the dwell of the first pose is
        ``times[0] - t_start``); by default the first pose gets the median step.
    """
    times = check_array(times, "times")
    n = len(times)
    if times.ndim != 1 or n == 0:
        raise ValidationError(f"times must be a non-empty 1-D array, got shape {times.shape}")
    if np.any(np.diff(times) < 0):
        raise ValidationError("times must be non-decreasing")
    eyes = check_array(eyes, "eyes")
    if eyes.ndim != 2 or eyes.shape[0] != n or eyes.shape[1] not in (2, 3):
        raise ValidationError(f"eyes must have shape ({n}, 3) or ({n}, 2), got {eyes.shape}")
    if eyes.shape[1] == 2:
        eyes = np.column_stack([eyes, np.zeros(n)])
    headings = check_array(headings, "headings", shape=(n,))
    sigma = check_positive(heading_sigma_rad, "heading_sigma_rad")
    steps = np.diff(times)
    if t_start is None:
        first = float(np.median(steps)) if n > 1 else 0.0
    else:
        first = max(0.0, float(times[0]) - float(t_start))
    dwell = np.concatenate([[first], steps])
    return Trajectory(times.copy(), eyes.copy(), _wrap(headings), np.full(n, sigma), dwell, True,
                      "ground_truth", False, path_length(eyes[:, :2]))

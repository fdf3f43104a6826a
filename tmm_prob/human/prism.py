"""Where the person may have been between two sightings: path hypotheses inside the space-time prism.

One shortest path is a point estimate of something genuinely uncertain.  When
the robot loses the person for several seconds, the person may have stepped
into a room, stood at a shelf, or turned back.  The time the gap leaves bounds
where they can have been: with ``d_a`` and ``d_b`` the geodesic distances (on
the walking grid) from the two sightings, every place ``x`` with

    d_a(x) + d_b(x) <= v_max * dt

was reachable in the gap — the *space-time prism* of time geography
(Hägerstrand 1970; Miller 1991, "Modeling accessibility using space-time
prism concepts within geographical information systems").  Two compiled
Dijkstra fields per gap (scikit-image's ``MCP_Geometric`` on the planner's
search grid) give the prism at the cost of two path searches.

:class:`WhereaboutsModel` turns a gap into weighted *path hypotheses*, each a
time-parameterised :class:`~tmm_prob.human.trajectory.Trajectory` on the same
sample times:

* the shortest path at constant speed — the only hypothesis when the gap has
  less than ``min_slack_s`` of spare time at walking speed;
* for every *place* inside the prism — a stop point in front of a piece of
  furniture, where people stop and look (:meth:`Household.stop_points
  <tmm_prob.sim.household.Household.stop_points>`, or any (x, y) with a point
  to look at), or, without places, cells drawn from the prism — the path
  ``a -> place -> b`` walked at ``walk_speed_m_s`` (faster if the gap needs
  it), standing at the place for the rest of the gap and facing what it looks
  at.

The prior weight of a place falls with its detour, ``exp(-detour / detour_scale_m)``
(``direct_weight`` for the shortest path).  The direction the person was walking when last seen (the
track's velocity) favours the hypotheses that set off that way (a von Mises likelihood of the path's
initial direction, ``departure_kappa``).  The robot's own camera then
conditions them (negative information about the person): a hypothesis that
puts the person where the robot's camera looked — inside its image, within
range, not behind what its depth image saw — while no sighting came, is
unlikely by ``(1 - detect_prob)`` per ``glance_s`` of such view.  The robot's
recent views are kept, downsampled, in a bounded :class:`RobotViewMemory`.

The human-belief inference integrates ``p_seen`` over these hypotheses jointly
with its gaze hypotheses: each gaze hypothesis follows one path hypothesis,
drawn by systematic resampling of the weights (:func:`select_branches`, :func:`assign_branches`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..errors import InputTypeError, ValidationError
from ..observation import PersonSighting, SensorView
from ..validation import check_int, check_positive, check_probability
from ..world.geometry import invert_pose, transform_points
from ..world.planning import GridPath, path_length
from .trajectory import PathPlanner, Trajectory, TrajectoryParams, _eye_height, _headings_along, _wrap, trajectory_between

__all__ = ["PrismParams", "Places", "RobotViewMemory", "PathHypotheses", "WhereaboutsModel", "select_branches",
           "assign_branches", "merge_branches"]


@dataclass(frozen=True)
class PrismParams:
    """Parameters of the path hypotheses between sightings.

    The defaults are a-priori values (walking speeds of people indoors, a detour prior of a few metres);
    ``experiments/prism_search.py`` compared them with their neighbours on training seeds 0-1 of the
    default, bungalow and loft households, where every candidate lay within 0.004 m per object of them.

    Attributes
    ----------
    max_speed_m_s : float
        Fastest plausible walking speed: bounds the prism, metres per second.
    walk_speed_m_s : float
        Usual walking speed: a detour's walk takes its length over this, and the
        rest of the gap is spent standing at the place, metres per second.
    min_slack_s : float
        Below this spare time (the gap minus the shortest path at ``walk_speed_m_s``)
        the shortest path is the only hypothesis, seconds.
    max_places : int
        At most this many places are considered per gap (the nearest to the direct route first).
    n_paths : int
        Path hypotheses kept per gap (drawn by systematic resampling of the weights).
    detour_scale_m : float
        Prior on detours: a place's weight is ``exp(-detour / detour_scale_m)``, metres.
    direct_weight : float
        Prior weight of the shortest path relative to a place with no detour.
    dwell_heading_sigma_rad : float
        Heading uncertainty while standing at a place (the head scans what it looks at), radians.
    detect_prob : float
        Probability that the robot's perception sights the person in one ``glance_s`` of clear view.
    glance_s : float
        Seconds of the robot's view that count as one independent chance to sight the person.
    body_heights_m : tuple of float
        Points of the person's body (heights above the floor) tested against the robot's view, metres.
    occlusion_margin_m : float
        A body point farther than the robot's depth image by more than this is hidden, metres.
    min_range_m : float
        The robot's camera does not sight a person nearer than this, metres.
    departure_kappa : float
        Concentration of the von Mises likelihood of a hypothesis' initial direction (over its first
        ``departure_arc_m``) given the direction the person was walking at the first sighting (the
        track's velocity); 0 ignores it.
    departure_arc_m : float
        Metres.
    departure_min_speed_m_s : float
        Below this track speed at the first sighting the direction of walking says nothing, metres per second.
    """

    max_speed_m_s: float = 1.5
    walk_speed_m_s: float = 1.1
    min_slack_s: float = 2.0
    max_places: int = 48
    n_paths: int = 8
    detour_scale_m: float = 4.0
    direct_weight: float = 1.0
    dwell_heading_sigma_rad: float = 0.6
    detect_prob: float = 0.8
    glance_s: float = 0.5
    body_heights_m: tuple[float, ...] = (0.9, 1.5)
    occlusion_margin_m: float = 0.3
    min_range_m: float = 0.4
    departure_kappa: float = 2.0
    departure_arc_m: float = 0.8
    departure_min_speed_m_s: float = 0.4

    def __post_init__(self) -> None:
        for name in ("max_speed_m_s", "walk_speed_m_s", "detour_scale_m", "dwell_heading_sigma_rad", "glance_s",
                     "departure_arc_m"):
            check_positive(getattr(self, name), name)
        for name in ("min_slack_s", "direct_weight", "occlusion_margin_m", "min_range_m", "departure_kappa",
                     "departure_min_speed_m_s"):
            check_positive(getattr(self, name), name, allow_zero=True)
        if self.walk_speed_m_s > self.max_speed_m_s:
            raise ValidationError(f"walk_speed_m_s must be <= max_speed_m_s ({self.max_speed_m_s!r}), "
                                  f"got {self.walk_speed_m_s!r}")
        check_int(self.max_places, "max_places", 0)
        check_int(self.n_paths, "n_paths", 1)
        check_probability(self.detect_prob, "detect_prob")
        if not self.body_heights_m or any(not math.isfinite(h) or h < 0 for h in self.body_heights_m):
            raise ValidationError(f"body_heights_m must be non-negative heights, got {self.body_heights_m!r}")


@dataclass(frozen=True)
class Places:
    """Places where a person stops and looks.

    Attributes
    ----------
    xy : ndarray, shape (P, 2)
        Standing points, metres, world frame.
    look_at : ndarray, shape (P, 3)
        What a person standing there looks at, metres, world frame.
    """

    xy: np.ndarray
    look_at: np.ndarray

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy, dtype=float).reshape(-1, 2) if np.size(self.xy) else np.zeros((0, 2))
        look = np.asarray(self.look_at, dtype=float).reshape(-1, 3) if np.size(self.look_at) else np.zeros((0, 3))
        if len(xy) != len(look):
            raise ValidationError(f"Places: xy and look_at must have one row per place, got {len(xy)} and {len(look)}")
        if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(look))):
            raise ValidationError("Places: xy and look_at must be finite")
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "look_at", look)

    def __len__(self) -> int:
        return len(self.xy)


class RobotViewMemory:
    """The robot's recent camera views, downsampled, for negative information about the person.

    Parameters
    ----------
    horizon_s : float
        Views older than this (relative to the newest) are dropped, seconds.
    depth_stride : int
        The depth image is kept every ``depth_stride`` pixels (its minimum over each block,
        so that a thin occluder is not lost).
    """

    def __init__(self, horizon_s: float = 60.0, depth_stride: int = 8) -> None:
        self.horizon_s = check_positive(horizon_s, "horizon_s")
        self.stride = check_int(depth_stride, "depth_stride", 1)
        self._views: deque = deque()

    def __len__(self) -> int:
        return len(self._views)

    def add(self, t: float, sensor: SensorView) -> None:
        """Remember one view (``sensor`` as the robot's estimator got it) taken at time ``t``."""
        if not isinstance(sensor, SensorView):
            raise InputTypeError(f"sensor must be a SensorView, got {type(sensor).__name__}")
        t = float(t)
        if not math.isfinite(t):
            return
        T = np.asarray(sensor.T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            return
        depth = None
        if sensor.depth is not None:
            d = np.asarray(sensor.depth, dtype=float)
            d = np.where(np.isfinite(d) & (d > 0), d, np.inf)
            s = self.stride
            h, w = d.shape[0] // s * s, d.shape[1] // s * s
            depth = d[:h, :w].reshape(h // s, s, w // s, s).min(axis=(1, 3)).astype(np.float32)
        self._views.append((t, invert_pose(T), sensor.camera, depth, float(sensor.max_range_m)))
        while self._views and self._views[-1][0] - self._views[0][0] > self.horizon_s:
            self._views.popleft()

    def between(self, t0: float, t1: float) -> list:
        """The views taken strictly between ``t0`` and ``t1``."""
        return [v for v in self._views if t0 < v[0] < t1]

    def seen_time(self, times: np.ndarray, xy: np.ndarray, params: PrismParams) -> np.ndarray:
        """Per hypothesis, the seconds during which the robot's camera had the person in clear view.

        Parameters
        ----------
        times : ndarray, shape (N,)
            Sample times shared by the hypotheses, seconds.
        xy : ndarray, shape (M, N, 2)
            Floor positions of each hypothesis at those times, metres.

        Returns
        -------
        ndarray, shape (M,)
        """
        m = xy.shape[0]
        views = self.between(float(times[0]) - 1e-9, float(times[-1]))
        if not views or m == 0:
            return np.zeros(m)
        vt = np.array([v[0] for v in views])
        frame_s = np.diff(np.r_[vt[0] - (np.median(np.diff(vt)) if len(vt) > 1 else 0.1), vt])
        frame_s = np.clip(frame_s, 0.0, 1.0)
        idx = np.clip(np.searchsorted(times, vt), 0, len(times) - 1)
        out = np.zeros(m)
        heights = np.asarray(params.body_heights_m, dtype=float)
        for (t, T_cam_world, cam, depth, max_range), i, dt_f in zip(views, idx, frame_s):
            pts = np.concatenate([np.column_stack([xy[:, i], np.full(m, h)]) for h in heights])  # (H*M, 3)
            pc = transform_points(T_cam_world, pts)
            uv, z = cam.project(pc)
            ok = (z > params.min_range_m) & (z <= max_range) & np.all(np.isfinite(uv), axis=1)
            ok &= (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
            if depth is not None and ok.any():
                r = np.clip((uv[ok, 1] // self.stride).astype(int), 0, depth.shape[0] - 1)
                c = np.clip((uv[ok, 0] // self.stride).astype(int), 0, depth.shape[1] - 1)
                vis = depth[r, c] >= z[ok] - params.occlusion_margin_m
                ok[np.flatnonzero(ok)] = vis
            seen = ok.reshape(len(heights), m).any(axis=0)
            out += seen * dt_f
        return out


@dataclass(frozen=True)
class PathHypotheses:
    """Weighted path hypotheses of one gap between sightings, on common sample times.

    Attributes
    ----------
    trajectories : list of Trajectory
        One per hypothesis (the first is the shortest path), all with the same ``times``.
    weights : ndarray, shape (M,)
        Posterior weights (sum to 1).
    prior : ndarray, shape (M,)
        Prior weights (sum to 1).
    seen_s : ndarray, shape (M,)
        Seconds the robot's camera would have had the person in clear view under each hypothesis.
    slack_s : float
        Spare time of the gap at walking speed, seconds.
    """

    trajectories: list
    weights: np.ndarray
    prior: np.ndarray
    seen_s: np.ndarray
    slack_s: float


def select_branches(weights: np.ndarray, n_paths: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Systematic resampling of the hypotheses' ``weights`` into ``n_paths`` strata.

    Returns
    -------
    index : ndarray of int
        The hypotheses drawn (each once, in increasing order).
    share : ndarray
        The fraction of the strata each holds (multiples of ``1 / n_paths``, summing to 1).
    """
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    u = (rng.uniform() + np.arange(n_paths)) / n_paths
    strata = np.minimum(np.searchsorted(np.cumsum(w), u, side="left"), len(w) - 1)
    index, counts = np.unique(strata, return_counts=True)
    return index, counts / n_paths


def assign_branches(share: np.ndarray, n_hypotheses: int, n_paths: int) -> np.ndarray:
    """The branch each of ``n_hypotheses`` gaze hypotheses follows, given the branches' ``share`` of
    ``n_paths`` strata (:func:`select_branches`): hypothesis ``k`` takes stratum ``k % n_paths``, so the
    antithetic pairs ``k`` and ``k + K/2`` share a branch when ``n_paths`` divides ``K/2``.

    Returns
    -------
    ndarray of int, shape (n_hypotheses,)
    """
    edges = np.round(np.cumsum(np.asarray(share, dtype=float)) * n_paths).astype(int)
    strata = np.arange(n_hypotheses) % n_paths
    return np.minimum(np.searchsorted(edges, strata, side="right"), len(edges) - 1)


def merge_branches(trajectories: list, weights: np.ndarray) -> Trajectory:
    """One :class:`Trajectory` holding several path hypotheses on common times, interleaved in time order.

    Sample ``i * M + m`` is hypothesis ``m`` at the ``i``-th time; ``branch`` says which, and
    ``branch_weights`` carries ``weights``.
    """
    M = len(trajectories)
    n = len(trajectories[0])
    stack = {a: np.stack([getattr(tr, a) for tr in trajectories], axis=1) for a in
             ("times", "eyes", "headings", "heading_sigma", "dwell_s", "speed_m_s")}
    flat = {a: v.reshape((n * M,) + v.shape[2:]) for a, v in stack.items()}
    base = trajectories[0]
    return Trajectory(flat["times"], flat["eyes"], flat["headings"], flat["heading_sigma"], flat["dwell_s"],
                      base.reachable, base.mode, base.snapped, base.length_m, speed_m_s=flat["speed_m_s"],
                      branch=np.tile(np.arange(M), n), branch_weights=np.asarray(weights, dtype=float))


class WhereaboutsModel:
    """Path hypotheses between sightings (see the module docstring).

    Parameters
    ----------
    planner : PathPlanner
        Its search grid carries the distance fields.
    params : PrismParams, optional
    trajectory_params : TrajectoryParams, optional
    places : Places, optional
        Where people stop and look; without, places are drawn from the prism (``rng``).
    """

    def __init__(self, planner: PathPlanner, params: PrismParams | None = None,
                 trajectory_params: TrajectoryParams | None = None, places: Places | None = None) -> None:
        if not isinstance(planner, PathPlanner):
            raise InputTypeError(f"planner must be a PathPlanner, got {type(planner).__name__}")
        if params is not None and not isinstance(params, PrismParams):
            raise InputTypeError(f"params must be PrismParams, got {type(params).__name__}")
        if places is not None and not isinstance(places, Places):
            raise InputTypeError(f"places must be Places, got {type(places).__name__}")
        self.planner = planner
        self.params = params or PrismParams()
        self.tparams = trajectory_params or TrajectoryParams()
        self.grid = planner.coarse if planner.coarse is not None else planner.inflated
        self.free = planner.coarse_free if planner.coarse_free is not None else planner.free
        self._costs = np.where(self.grid.blocked, np.inf, 1.0)
        self.places = places

    # ------------------------------------------------------------------ distance fields
    def _field(self, xy: np.ndarray):
        from skimage.graph import MCP_Geometric

        p, _ = self.free.snap(xy)
        cell = self.grid.world_to_cell(p)
        if not (self.grid.in_bounds(cell) and self.free.is_free(p)):
            return None, None
        mcp = MCP_Geometric(self._costs, fully_connected=True)
        cum, _ = mcp.find_costs([(int(cell[1]), int(cell[0]))])
        return mcp, cum * self.grid.resolution

    def _trace(self, mcp, cell: np.ndarray) -> np.ndarray:
        return self.grid.cell_to_world(np.asarray(mcp.traceback((int(cell[1]), int(cell[0]))))[:, ::-1])

    def hypotheses(self, path: GridPath, start: PersonSighting, end: PersonSighting,
                   views: RobotViewMemory | None, rng: np.random.Generator,
                   departure_velocity: np.ndarray | None = None) -> PathHypotheses:
        """The weighted path hypotheses of the gap from ``start`` to ``end`` (``path``: their shortest path).

        ``departure_velocity`` (2,), the person track's velocity at ``start`` (m/s), weights each hypothesis by
        how well its first ``departure_arc_m`` agree with the direction the person was walking.
        """
        p, tp = self.params, self.tparams
        direct = trajectory_between(path, start, end, tp)
        t0, t1 = float(start.t), float(end.t)
        dt = t1 - t0
        length = path_length(path.points)
        slack = dt - length / p.walk_speed_m_s
        single = PathHypotheses([_with_speed(direct, length / dt if dt > 0 else 0.0)], np.ones(1), np.ones(1),
                                np.zeros(1), float(slack))
        if slack < p.min_slack_s or not path.reachable or p.max_places == 0:
            return single
        a, b = np.asarray(path.points[0]), np.asarray(path.points[-1])
        mcp_a, d_a = self._field(a)
        mcp_b, d_b = self._field(b)
        if mcp_a is None or mcp_b is None:
            return single
        budget = p.max_speed_m_s * dt
        total = d_a + d_b
        if self.places is not None and len(self.places):
            cells = self.grid.world_to_cell(self.places.xy)
            inb = self.grid.in_bounds(cells)
            tot = np.full(len(cells), np.inf)
            tot[inb] = total[cells[inb, 1], cells[inb, 0]]
            cand = np.flatnonzero(np.isfinite(tot) & (tot <= budget))
            cand = cand[np.argsort(tot[cand], kind="stable")][: p.max_places]
            cand_cells, look = cells[cand], self.places.look_at[cand]
        else:
            rows, cols = np.nonzero(np.isfinite(total) & (total <= budget))
            if len(rows) == 0:
                return single
            pick = rng.choice(len(rows), size=min(p.max_places, len(rows)), replace=False)
            cand_cells, look = np.column_stack([cols[pick], rows[pick]]), None
        if len(cand_cells) == 0:
            return single
        times = direct.times
        trajs, detours = [_with_speed(direct, length / dt)], [0.0]
        heads = [_initial_direction(np.asarray(path.points, dtype=float), p.departure_arc_m)]
        for j, cell in enumerate(cand_cells):
            leg_a = self._trace(mcp_a, cell)
            leg_b = self._trace(mcp_b, cell)[::-1]
            pts = np.vstack([a, leg_a[1:], leg_b[1:-1], b]) if len(leg_b) > 1 else np.vstack([a, leg_a[1:], b])
            dwell_at = path_length(np.vstack([a, leg_a[1:]]))
            lp = path_length(pts)
            target = None if look is None else look[j]
            trajs.append(_dwell_trajectory(pts, dwell_at, lp, times, start, end, target, p, tp))
            detours.append(max(0.0, lp - length))
            heads.append(_initial_direction(pts, p.departure_arc_m))
        detours = np.asarray(detours)
        prior = np.exp(-detours / p.detour_scale_m)
        prior[0] = p.direct_weight
        prior = prior / prior.sum()
        seen = np.zeros(len(trajs))
        if views is not None and len(views):
            xy = np.stack([tr.eyes[:, :2] for tr in trajs])
            seen = views.seen_time(times, xy, p)
        log_w = np.log(np.maximum(prior, 1e-300)) + seen / p.glance_s * math.log(max(1.0 - p.detect_prob, 1e-12))
        if departure_velocity is not None and p.departure_kappa > 0:
            v = np.asarray(departure_velocity, dtype=float)[:2]
            speed = float(np.hypot(*v)) if np.all(np.isfinite(v)) else 0.0
            if speed >= p.departure_min_speed_m_s:
                log_w = log_w + p.departure_kappa * (np.asarray(heads) @ (v / speed) - 1.0)
        w = np.exp(log_w - log_w.max())
        return PathHypotheses(trajs, w / w.sum(), prior, seen, float(slack))


def _initial_direction(points: np.ndarray, arc_m: float) -> np.ndarray:
    """Unit vector from a polyline's start to its point ``arc_m`` along it (zero for a path that stays put)."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    s = min(arc_m, cum[-1])
    d = np.array([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])]) - points[0, :2]
    n = float(np.hypot(*d))
    return d / n if n > 1e-9 else np.zeros(2)


def _with_speed(traj: Trajectory, speed: float) -> Trajectory:
    from dataclasses import replace

    return replace(traj, speed_m_s=np.full(len(traj), float(speed)))


def _dwell_trajectory(pts: np.ndarray, dwell_at_m: float, length: float, times: np.ndarray, start: PersonSighting,
                      end: PersonSighting, look_at: np.ndarray | None, p: PrismParams, tp: TrajectoryParams
                      ) -> Trajectory:
    """Walk ``pts`` at walking speed (faster when the gap needs it), standing at arc length ``dwell_at_m``
    for the rest of the gap, facing ``look_at`` (or keeping the walking heading)."""
    t0, t1 = float(start.t), float(end.t)
    dt = t1 - t0
    v = max(p.walk_speed_m_s, length / dt if dt > 0 else p.walk_speed_m_s)
    stand = max(0.0, dt - length / v)
    t_arrive = t0 + dwell_at_m / v
    tau = times - t0
    s = np.where(times <= t_arrive, tau * v, np.where(times <= t_arrive + stand, dwell_at_m,
                                                       dwell_at_m + (tau - dwell_at_m / v - stand) * v))
    s = np.clip(s, 0.0, length)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    xy = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=1)
    frac = tau / dt if dt > 0 else np.ones_like(tau)
    z0, z1 = _eye_height(start, tp), _eye_height(end, tp)
    eyes = np.column_stack([xy, z0 + frac * (z1 - z0)])
    standing = (times > t_arrive) & (times <= t_arrive + stand)
    tangent = _headings_along(pts, s, tp.heading_window_m) if length > 0 else np.full(len(times), start.heading)
    if look_at is not None:
        face = np.arctan2(look_at[1] - xy[:, 1], look_at[0] - xy[:, 0])
        tangent = np.where(standing, face, tangent)
    blend = max(tp.gaze_blend_m, 1e-9)
    a1 = np.clip(1.0 - (length - s) / blend, 0.0, 1.0) * (times > t_arrive + stand)
    a0 = np.clip(1.0 - s / blend, 0.0, 1.0) * (times <= t_arrive) * (1.0 - a1)
    ap = 1.0 - a0 - a1
    h0, h1 = start.heading, end.heading
    vx = ap * np.cos(tangent) + a0 * np.cos(h0) + a1 * np.cos(h1)
    vy = ap * np.sin(tangent) + a0 * np.sin(h0) + a1 * np.sin(h1)
    sig_move = np.where(standing, p.dwell_heading_sigma_rad, tp.path_heading_sigma_rad)
    sigma = ap * sig_move + a0 * float(start.gaze_sigma_rad) + a1 * float(end.gaze_sigma_rad)
    speed = np.where(standing, 0.0, v)
    dwell = np.full(len(times), dt / len(times))
    return Trajectory(times.copy(), eyes, _wrap(np.arctan2(vy, vx)), sigma, dwell, True, "astar", False, length,
                      speed_m_s=speed)

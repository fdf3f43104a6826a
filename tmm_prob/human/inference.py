"""What the robot believes the person believes: β̂_human from sightings, paths, visibility and β_robot.

The pipeline (DESIGN section 5), run on every sighting of the person:

1. the sighting is screened and fused into a :class:`~tmm_prob.human.tracking.PersonTrack`
   (bad input is repaired, snapped or skipped and counted, never raised);
2. the person's path since the previous accepted sighting is inferred
   (``trajectory_mode``): ``"astar"`` — the optimal grid path between the two
   filtered positions, time-parameterised (:mod:`~tmm_prob.human.trajectory`);
   ``"ground_truth"`` — the poses the caller passes (the ablation's upper bound);
   ``"none"`` — only the sighting pose;
3. the view ``v`` of every object of ``β_robot`` from every sample under each
   of ``K`` *gaze hypotheses* — sampled histories of where the eyes point
   relative to the inferred heading: a unit Ornstein-Uhlenbeck process (time
   constant ``gaze_tau_s``, carried on from sighting to sighting, in
   antithetic pairs) scaled by the pose's view uncertainty (the path's heading
   uncertainty and ``head_sigma_rad``: people look around).  Under one
   hypothesis the view is sharp — the baseline's cone, range, elevation and
   ray cast (:meth:`~tmm_prob.human.visibility.VisibilityModel.offset_views`),
   turned by the hypothesis' offset — so all the uncertainty is in where the
   person looked, and the graded weight ``w[sample, object]``
   (:mod:`~tmm_prob.human.visibility`: field of view x range x occlusion) is
   its average over the hypotheses.  Given a
   :class:`~tmm_prob.human.rendered.RenderedView` (the robot's 3-D map of the
   house), the sharp view under a hypothesis is rendered instead: an object is
   in view when it covers enough pixels of the view turned by the hypothesis'
   offset and pitched by its pitch (3-D occlusion, size and distance, looking
   down while standing).  With ``gaze_hypotheses=0`` the graded
   weights themselves are used, corrected for the time each sample stands
   for, ``v_eff = 1 - (1 - w) ** (dwell / glance_s)``;
4. per object the probability that the person noticed it since it last moved,
   ``p_seen = 1 - E_k[Π_samples (1 - v_eff)]`` — DESIGN's ``1 - Π(1 - w)``
   within each hypothesis, averaged over them.  Consecutive samples are not
   independent chances: a person whose head is turned away at one sample is
   probably still turned away 0.1 s later, and treating the samples as
   independent (``gaze_hypotheses=0``: the graded weights multiplied) lets an
   object near the edge of the view pile up certainty from many sightings.
   ``q``, the same probability for the samples since the previous sighting,
   weights that interval's pseudo-observations;
5. a :class:`~tmm_prob.estimators.factor_graph.FactorGraphEstimator` — the same
   class as the robot's — is fed world-frame pseudo-observations: every object
   with ``q >= w_min`` at its ``β_robot`` mean with covariance
   ``Σ_robot + Σ_perception / q`` (``Σ_perception = perception_sigma_m² I``) —
   with ``perceived_surface`` and the class sizes, at where the person's view
   puts it instead: the ``β_robot`` mean moved onto the object's visible
   surface as seen from the eye of the interval's last probable view
   (:func:`~tmm_prob.human.visibility.visible_surface_offset`; a person, like a
   depth camera, places an object on what they see of it, towards themselves
   and, from above, on its top), and the person's own update below keeps the
   place from their latest view.
   The hypotheses are seeded (``seed``): the same inputs give the same beliefs.
   A pseudo-observation comes from one known object, so the human estimator
   associates by object (each object is its own association class): it only
   decides match (fuse) or relocation (the person saw the object somewhere new).

Moves.  An object has moved when the robot estimator says so
(:meth:`HumanBeliefInference.observe_robot` with its ``UpdateResult.relocated``),
when its ``β_robot`` mean jumps farther than ``moved_threshold_m``, or — at
:meth:`~HumanBeliefInference.initialize` — when ``β_robot`` and the person's
initial belief disagree by more than that (ParentsAreOut: the objects were
shuffled while the person was away).  A move resets ``p_seen``; because the
robot may discover a move after the person walked past it (the robot trails
the person), ``p_seen`` is then recomputed from the stored trajectory samples
since the robot last saw the object at its old place.

The person's belief of a moved object is a mixture: the old place (what the
person believed before the move) with weight ``1 - p_seen`` and the new place
(the factor graph's estimate once it has taken the new place, else ``β_robot``)
with weight ``p_seen``; both carry the person's own view uncertainty.  The
point estimate (``ObjectBelief.mean``) is the heavier component — never an
average of two places; :func:`tmm_prob.metrics.expected_smcc` and
:func:`tmm_prob.metrics.coverage` use the whole mixture.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..belief import BeliefState, GaussianComponent, ObjectBelief
from ..errors import InputTypeError, NotInitializedError, ValidationError
from ..estimators.base import EstimatorStats, UpdateResult, read_belief
from ..observation import Observation, PersonSighting, SensorView
from ..validation import check_int, check_positive, check_probability
from ..world.occupancy import OccupancyGrid
from .tracking import PersonTrack, TrackParams
from .trajectory import (
    PathPlanner,
    Trajectory,
    TrajectoryParams,
    sample_speeds,
    trajectory_at_sighting,
    trajectory_between,
)
from .prism import Places, PrismParams, RobotViewMemory, WhereaboutsModel, assign_branches, merge_branches
from .prism import select_branches
from .rendered import RenderedView
from .visibility import VisibilityModel, VisibilityParams, check_class_sizes, visible_surface_offset

__all__ = ["TRAJECTORY_MODES", "HumanInferenceParams", "HumanBeliefInference", "SightingPipeline",
           "human_factor_graph_params"]

log = logging.getLogger(__name__)

#: Ways to infer the person's poses between sightings (the ablation).
TRAJECTORY_MODES = ("astar", "ground_truth", "none")


@dataclass(frozen=True)
class HumanInferenceParams:
    """Parameters of the human-belief inference.

    Attributes
    ----------
    trajectory_mode : {"astar", "ground_truth", "none"}
        How poses between sightings are obtained (see the module docstring).
    track : TrackParams
    trajectory : TrajectoryParams
    visibility : VisibilityParams
    w_min : float
        Smallest interval weight ``q`` that yields a pseudo-observation.
    perception_sigma_m : float
        1-sigma of the person's own view of an object's location, metres: ``Σ_perception``.
    glance_s : float
        Seconds one visibility weight stands for (see ``w_eff``).
    moved_threshold_m : float
        A ``β_robot`` mean that moves farther than this (or a person's initial
        belief that far from ``β_robot``) counts as a move, metres.
    max_history_samples : int
        Trajectory samples kept for recomputing ``p_seen`` after a late-discovered move.
    initial_sigma_m : float
        1-sigma given to the person's initial belief of objects without a covariance, metres.
    head_sigma_rad : float
        Spread of where the eyes point about the measured (torso) gaze and the path heading, radians:
        added in quadrature to every pose's heading uncertainty (people look around); not to
        ``ground_truth`` poses, which are where the eyes pointed.
    w_sure : float
        A sample weight at least this high counts as "seen now" for the most probable belief set
        (see :meth:`HumanBeliefInference.belief`), whatever the object's ``p_seen`` before.
    gaze_hypotheses : int
        Number of sampled histories of where the eyes point (an even number; 0 treats every
        sample's weight as an independent chance — see the module docstring).
    gaze_tau_s : float
        Correlation time of the view offset of a gaze hypothesis, seconds.
    scan_sigma_rad : float
        Spread of the head's quick look-around on top of the slow offset, radians: each gaze
        hypothesis adds a second, fast unit Ornstein-Uhlenbeck process (time constant ``scan_tau_s``)
        scaled by this — a person's eyes sweep the room every few seconds, so over a dwell they take
        in more than one field of view; not to ``ground_truth`` poses.  0 turns it off.
    scan_tau_s : float
        Correlation time of the look-around, seconds.
    range_log_sigma : float
        Spread (log scale) of how far a person notices objects: each gaze hypothesis scales the
        visibility ranges by ``exp(range_log_sigma * z)``, ``z ~ N(0, 1)``, for the whole stream.
    seed : int
        Seed of the gaze hypotheses (the same seed gives the same beliefs).
    covisible_m : float
        Objects of one class this close to one the person probably sees are seen with it (one glance
        takes in both; see :meth:`HumanBeliefInference._seen_together`), metres; 0 turns it off.
    prism : PrismParams or None
        Path hypotheses inside the space-time prism of a gap with spare time
        (:mod:`~tmm_prob.human.prism`), integrated jointly with the gaze hypotheses (``"astar"``
        mode, ``gaze_hypotheses > 0``); ``None``: the shortest path only.
    perceived_surface : bool
        The person places an object they see where they see it — on its visible surface, towards
        their eye (:func:`~tmm_prob.human.visibility.visible_surface_offset`), not at its centre —
        and keeps the place from their latest view.  Needs the class sizes
        (``class_size_m`` of :class:`HumanBeliefInference`); classes without one are placed at the centre.
    """

    trajectory_mode: str = "astar"
    track: TrackParams = field(default_factory=TrackParams)
    trajectory: TrajectoryParams = field(default_factory=TrajectoryParams)
    visibility: VisibilityParams = field(default_factory=VisibilityParams)
    w_min: float = 0.05
    perception_sigma_m: float = 0.06
    glance_s: float = 0.5
    moved_threshold_m: float = 0.3
    max_history_samples: int = 20000
    initial_sigma_m: float = 0.05
    head_sigma_rad: float = 0.1
    w_sure: float = 0.4
    gaze_hypotheses: int = 64
    gaze_tau_s: float = 30.0
    scan_sigma_rad: float = 0.0
    scan_tau_s: float = 1.0
    range_log_sigma: float = 0.0
    seed: int = 0
    perceived_surface: bool = True
    covisible_m: float = 0.3
    prism: PrismParams | None = field(default_factory=PrismParams)

    def __post_init__(self) -> None:
        if self.trajectory_mode not in TRAJECTORY_MODES:
            raise ValidationError(f"trajectory_mode must be one of {TRAJECTORY_MODES}, got {self.trajectory_mode!r}")
        for name, typ in (("track", TrackParams), ("trajectory", TrajectoryParams), ("visibility", VisibilityParams)):
            if not isinstance(getattr(self, name), typ):
                raise InputTypeError(f"{name} must be {typ.__name__}, got {type(getattr(self, name)).__name__}")
        if self.prism is not None and not isinstance(self.prism, PrismParams):
            raise InputTypeError(f"prism must be PrismParams or None, got {type(self.prism).__name__}")
        p = check_probability(self.w_min, "w_min")
        if p == 0.0:
            raise ValidationError(f"w_min must be in (0, 1], got {self.w_min!r}")
        for name in ("perception_sigma_m", "glance_s", "moved_threshold_m", "initial_sigma_m", "gaze_tau_s",
                     "scan_tau_s"):
            check_positive(getattr(self, name), name)
        check_positive(self.head_sigma_rad, "head_sigma_rad", allow_zero=True)
        check_positive(self.scan_sigma_rad, "scan_sigma_rad", allow_zero=True)
        check_positive(self.covisible_m, "covisible_m", allow_zero=True)
        check_positive(self.range_log_sigma, "range_log_sigma", allow_zero=True)
        check_probability(self.w_sure, "w_sure")
        check_int(self.max_history_samples, "max_history_samples", 1)
        if check_int(self.gaze_hypotheses, "gaze_hypotheses") % 2:
            raise ValidationError(f"gaze_hypotheses must be even, got {self.gaze_hypotheses!r}")
        check_int(self.seed, "seed")


def human_factor_graph_params(initial_sigma_m: float = 0.05) -> Any:
    """The :class:`~tmm_prob.estimators.factor_graph.FactorGraphParams` of the human estimator.

    World pseudo-observations measure the object directly (no observation
    bias); a pseudo-observation far from the person's belief of its class is a
    relocation the person saw, not a false positive (relocation made cheap,
    false positives made rare).
    """
    from ..estimators.factor_graph import FactorGraphParams

    return FactorGraphParams(
        initial_sigma_m=initial_sigma_m,
        observation_bias_sigma_m=0.0,
        min_moved_probability=0.5,
        false_positive_density_per_m3=1e-8,
        relocation_sigma_m=1.0,
    )


_component = GaussianComponent._unchecked  # the mixtures of belief(): weights in [0, 1], valid covariances


class SightingPipeline:
    """What both human-belief pipelines share: the track, the paths, the visibility model and the move bookkeeping.

    Parameters
    ----------
    robot_estimator : Estimator
        The robot's estimator (``belief()`` is read on every sighting; it is never updated here
        unless :meth:`update_robot` is called).
    grid : OccupancyGrid
        The map for walking (walls and furniture, not inflated).
    params : HumanInferenceParams, optional
    sight_grid : OccupancyGrid, optional
        Cells that block sight (default: ``grid``).  Low furniture blocks walking, not sight:
        pass a walls-and-tall-furniture grid where one exists.
    class_range_m : mapping of str to float, optional
        Per-class visibility range (small objects are noticed only up close), metres;
        classes not in it use ``params.visibility.range_m``.
    """

    def __init__(
        self,
        robot_estimator: Any,
        grid: OccupancyGrid,
        params: HumanInferenceParams | None = None,
        sight_grid: OccupancyGrid | None = None,
        class_range_m: Mapping[str, float] | None = None,
    ) -> None:
        if not hasattr(robot_estimator, "belief"):
            raise InputTypeError(f"robot_estimator must have a belief() method, got {type(robot_estimator).__name__}")
        if not isinstance(grid, OccupancyGrid):
            raise InputTypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        if sight_grid is not None and not isinstance(sight_grid, OccupancyGrid):
            raise InputTypeError(f"sight_grid must be an OccupancyGrid, got {type(sight_grid).__name__}")
        if params is not None and not isinstance(params, HumanInferenceParams):
            raise InputTypeError(f"params must be HumanInferenceParams, got {type(params).__name__}")
        self.robot = robot_estimator
        self.grid = grid
        self.params = params or HumanInferenceParams()
        tp = self.params.trajectory
        self.planner = PathPlanner(grid, tp.body_radius_m, tp.search_cell_m)
        self.visibility = VisibilityModel(sight_grid or grid, self.params.visibility)
        self.track = PersonTrack(self.params.track, grid)
        self.class_range_m = {} if class_range_m is None else {str(k): check_positive(v, f"class_range_m[{k!r}]")
                                                               for k, v in class_range_m.items()}
        self.stats = EstimatorStats()
        self.last_trajectory: Trajectory | None = None
        self._initialized = False

    # ------------------------------------------------------------------ set-up
    def initialize(self, person_initial: BeliefState) -> None:
        """Set the person's initial belief; objects where ``β_robot`` disagrees count as moved, unseen."""
        if not isinstance(person_initial, BeliefState):
            raise InputTypeError(f"person_initial must be a BeliefState, got {type(person_initial).__name__}")
        robot = self.robot.belief()
        missing = set(robot.ids) - set(person_initial.ids)
        if missing:
            raise ValidationError(f"person_initial lacks objects of β_robot: {sorted(missing)[:5]}")
        self.ids = robot.ids
        self._index = {oid: k for k, oid in enumerate(self.ids)}
        self.cls = robot.class_labels()
        n = len(self.ids)
        self._ref = robot.positions().copy()  # β_robot mean at the last move of each object
        self._moved = np.zeros(n, dtype=bool)
        self._move_t = np.full(n, -np.inf)
        self._robot_last_seen = np.array([np.nan if robot[i].last_seen is None else robot[i].last_seen
                                          for i in self.ids])
        person = person_initial
        sig = self.params.initial_sigma_m
        self._old_mean = person.positions(self.ids).copy()
        self._old_cov = np.array([person[i].cov if person[i].cov is not None else np.eye(3) * sig**2
                                  for i in self.ids])
        d = np.linalg.norm(self._old_mean - self._ref, axis=1)
        self._moved[:] = d > self.params.moved_threshold_m
        self._move_t[self._moved] = person_initial.t if person_initial.t is not None else -np.inf
        self._range = np.array([self.class_range_m.get(c, self.params.visibility.range_m) for c in self.cls])
        self._pending_relocations: set[str] = set()
        self._prev = None
        self._prev_state = None
        self.stats = EstimatorStats()
        self.stats["initially_moved"] = int(self._moved.sum())
        self._initialized = True
        self._on_initialize(person_initial)

    def _on_initialize(self, person_initial: BeliefState) -> None:
        """Hook for the subclasses."""

    def _require(self) -> None:
        if not self._initialized:
            raise NotInitializedError(f"{type(self).__name__}: call initialize(person_initial) before using it")

    # ------------------------------------------------------------------ robot side
    def observe_robot(self, result: UpdateResult, sensor: SensorView | None = None) -> None:
        """Note the objects the robot estimator judged relocated in one of its updates, and (``sensor``,
        optional) what its camera could see in that frame: where it looked and saw no person."""
        self._require()
        if not isinstance(result, UpdateResult):
            raise InputTypeError(f"result must be an UpdateResult, got {type(result).__name__}")
        if sensor is not None and not isinstance(sensor, SensorView):
            raise InputTypeError(f"sensor must be a SensorView or None, got {type(sensor).__name__}")
        self._pending_relocations.update(result.relocated)
        if sensor is not None:
            self._on_robot_view(float(result.t), sensor)

    def _on_robot_view(self, t: float, sensor: SensorView) -> None:
        """Hook for the subclasses: the robot's camera view at ``t``."""

    def update_robot(self, observations: Sequence[Observation], t: float, sensor: SensorView | None = None
                     ) -> UpdateResult:
        """Update the robot estimator with one frame and note its relocations."""
        result = self.robot.update(observations, t, sensor)
        self.observe_robot(result, sensor)
        return result

    def _robot_snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """β_robot means (M, 3), covariances (M, 3, 3; zero where none) and the missing mask."""
        robot = read_belief(self.robot)
        pos = robot.positions(self.ids)
        cov = np.nan_to_num(robot.covariances(self.ids), nan=0.0)
        missing = np.array([robot[i].status == "missing" for i in self.ids])
        last = np.array([np.nan if robot[i].last_seen is None else robot[i].last_seen for i in self.ids])
        self._robot_last_seen_now = last
        return pos, cov, missing

    def _detect_moves(self, pos: np.ndarray, t: float) -> np.ndarray:
        """Indices of objects that moved since the last check (robot relocations or a jump of the mean)."""
        jump = np.linalg.norm(pos - self._ref, axis=1) > self.params.moved_threshold_m
        for oid in self._pending_relocations:
            if oid in self._index:
                jump[self._index[oid]] = True
        self._pending_relocations.clear()
        moved = np.flatnonzero(jump)
        if len(moved):
            self.stats["moves_detected"] += len(moved)
        return moved

    # ------------------------------------------------------------------ person side
    def on_sighting(self, sighting: PersonSighting, poses: Trajectory | None = None) -> str:
        """Process one sighting; never raises on bad data.

        Parameters
        ----------
        sighting : PersonSighting
        poses : Trajectory, optional
            Required in the ``ground_truth`` mode: the person's poses since the previous sighting.

        Returns
        -------
        str
            The track's verdict (``"initialised"``, ``"accepted"``, ``"reset"``, ``"gated"``, ``"skipped"``).
        """
        self._require()
        verdict = self.track.update(sighting)
        self.stats[f"sighting_{verdict}"] += 1
        if verdict in ("gated", "skipped"):
            return verdict
        s = self.track.last_sighting
        state = self.track.state()
        mode = self.params.trajectory_mode
        if mode == "ground_truth" and poses is None:
            self.stats["skipped_no_poses"] += 1
            log.warning("ground_truth mode: sighting at t=%.3f came without poses; skipped", s.t)
            traj = None
        elif mode == "ground_truth":
            if not isinstance(poses, Trajectory):
                raise InputTypeError(f"poses must be a Trajectory, got {type(poses).__name__}")
            traj = poses
        elif self._prev is None or verdict == "reset" or mode == "none":
            dwell = self.params.trajectory.sample_dt_s
            traj = trajectory_at_sighting(s, dwell, self.params.trajectory)
        else:
            start = PersonSighting(self._prev.t, np.r_[self._prev_state.position, self._prev.position[2]],
                                   self._prev.position_cov, self._prev.gaze, self._prev.gaze_sigma_rad, None,
                                   self._prev.head_position)
            end = PersonSighting(s.t, np.r_[state.position, s.position[2]], s.position_cov, s.gaze,
                                 s.gaze_sigma_rad, None, s.head_position)
            path = self.planner.plan(start.position, end.position)
            if not path.reachable:
                self.stats["path_unreachable"] += 1
            traj = self._between(path, start, end)
        self._prev, self._prev_state = s, state
        pos, cov, missing = self._robot_snapshot()
        moved = self._detect_moves(pos, s.t)
        if traj is not None and len(traj):
            self.last_trajectory = traj
            self._process(traj, pos, cov, missing, moved, s.t)
        elif len(moved):
            self._process(None, pos, cov, missing, moved, s.t)
        return verdict

    def _between(self, path, start: PersonSighting, end: PersonSighting) -> Trajectory:
        """The poses between two sightings along their shortest ``path`` (subclasses may add hypotheses)."""
        return trajectory_between(path, start, end, self.params.trajectory)

    def _process(self, traj, pos, cov, missing, moved, t) -> None:
        raise NotImplementedError


class HumanBeliefInference(SightingPipeline):
    """The probabilistic human-belief inference (see the module docstring).

    Parameters
    ----------
    robot_estimator : Estimator
        The robot's estimator (a FactorGraphEstimator gives ``Σ_robot``; one without covariances
        contributes none).
    grid : OccupancyGrid
    params : HumanInferenceParams, optional
    sight_grid, class_range_m
        See :class:`SightingPipeline`.
    fg_params : FactorGraphParams, optional
        Of the human estimator (default :func:`human_factor_graph_params`).
    class_size_m : mapping of str to sequence of 3 floats, optional
        Per-class box size (x, y, z), metres: where on an object the person's view places it
        (``params.perceived_surface``).  Classes not in it are placed at their centre.
    rendered_view : RenderedView, optional
        The person's view rendered from the robot's 3-D map (:mod:`~tmm_prob.human.rendered`):
        under each gaze hypothesis an object is in view when it covers enough pixels of it, instead
        of the baseline's cone (fixed pitch, per-class range, 2-D ray cast).  The 2-D model still
        picks the candidate pairs.
    places : Places, optional
        Where people stop and look (e.g. :meth:`Household.stop_points
        <tmm_prob.sim.household.Household.stop_points>`): the candidate detours of the path
        hypotheses (``params.prism``); without, they are drawn from the prism.

    Attributes
    ----------
    estimator : FactorGraphEstimator
        The human estimator (the same class as the robot's).
    stats : EstimatorStats
        ``sighting_*`` verdicts, ``pseudo_observations``, ``moves_detected``,
        ``retroactive_p_seen``, ``path_unreachable``, ``skipped_no_poses``;
        the track's and the planner's counters are in ``track.stats`` and ``planner.stats``.

    Examples
    --------
    >>> from tmm_prob.estimators import FactorGraphEstimator  # doctest: +SKIP
    >>> inf = HumanBeliefInference(robot_est, grid)  # doctest: +SKIP
    >>> inf.initialize(person_initial_belief)  # doctest: +SKIP
    >>> for frame in frames:  # doctest: +SKIP
    ...     obs, sightings = perception.perceive(frame)
    ...     inf.update_robot(obs, frame.t, frame.sensor_view())
    ...     for s in sightings:
    ...         inf.on_sighting(s)
    >>> beta_hat_human = inf.belief()  # doctest: +SKIP
    """

    def __init__(
        self,
        robot_estimator: Any,
        grid: OccupancyGrid,
        params: HumanInferenceParams | None = None,
        sight_grid: OccupancyGrid | None = None,
        class_range_m: Mapping[str, float] | None = None,
        fg_params: Any = None,
        class_size_m: Mapping[str, Sequence[float]] | None = None,
        rendered_view: RenderedView | None = None,
        places: Places | None = None,
    ) -> None:
        super().__init__(robot_estimator, grid, params, sight_grid, class_range_m)
        prism = self.params.prism
        self.whereabouts = None if prism is None else WhereaboutsModel(self.planner, prism, self.params.trajectory,
                                                                       places)
        self.views = RobotViewMemory()
        self._fg_params = fg_params
        if rendered_view is not None and not isinstance(rendered_view, RenderedView):
            raise InputTypeError(f"rendered_view must be a RenderedView, got {type(rendered_view).__name__}")
        self.rendered_view = rendered_view
        self.class_size_m = {} if class_size_m is None else check_class_sizes(class_size_m)

    def _on_initialize(self, person_initial: BeliefState) -> None:
        from ..estimators.factor_graph import FactorGraphEstimator

        params = self._fg_params or human_factor_graph_params(self.params.initial_sigma_m)
        self.estimator = FactorGraphEstimator(params)
        # A pseudo-observation is generated from one object of β_robot, so its identity is known: each
        # object is its own association class in the human estimator (class = id), which leaves the
        # estimator only the match / relocation decision.  Per-class association would let the
        # pseudo-observation of one mug relocate another mug of the person's belief.
        objs = [ObjectBelief(oid, oid, self._old_mean[k], self._old_cov[k]) for k, oid in enumerate(self.ids)]
        self.estimator.initialize(BeliefState(objs, t=person_initial.t))
        # the most probable belief *set* per class: the person's own update (Algorithm 1: a seen object
        # takes the nearest believed place of its class) applied to the objects more likely seen than not
        from ..estimators.deterministic import DeterministicEstimator

        self._mode = DeterministicEstimator()
        self._mode.initialize(BeliefState([ObjectBelief(oid, c, self._old_mean[k]) for k, (oid, c) in
                                           enumerate(zip(self.ids, self.cls))], t=person_initial.t))
        n = len(self.ids)
        self._size = np.array([self.class_size_m.get(c, np.zeros(3)) for c in self.cls]).reshape(n, 3)
        self._view_off = np.zeros((n, 3))  # per object: from its centre to where the person's latest view put it
        self._source = np.full(n, -1)  # slot k of the person's belief holds the new place of object _source[k]
        self._slot_prev_mean = self._old_mean.copy()  # ... and held _slot_prev_* before that
        self._slot_prev_cov = self._old_cov.copy()
        self._t = person_initial.t
        self._n_hyp = self.params.gaze_hypotheses
        self._rng = np.random.default_rng(self.params.seed)
        half = self._n_hyp // 2
        e = self._rng.standard_normal(half)
        self._u = np.concatenate([e, -e])  # the hypotheses' unit view offsets (redrawn at the first sample)
        z = self._rng.standard_normal(half)
        self._range_scale = np.exp(self.params.range_log_sigma * np.concatenate([z, -z]))  # per hypothesis
        if self.rendered_view is not None:  # each hypothesis' pitch while standing (own stream: the rest unchanged)
            lo, hi = self.rendered_view.params.stand_pitch_range_rad
            self._stand_pitch = np.random.default_rng([self.params.seed, 1]).uniform(lo, hi, max(self._n_hyp, 1))
        self._u_t: float | None = None
        # log Π (1 - v) since the object's last move (or since the start), per gaze hypothesis
        self._log_unseen = np.zeros((max(self._n_hyp, 1), n))
        self._hist: list[tuple[Trajectory, np.ndarray | None, np.ndarray | None]] = []
        self._hist_n = 0
        self._prism_rng = np.random.default_rng([self.params.seed, 2])  # its own stream: the rest unchanged
        self._scan_rng = np.random.default_rng([self.params.seed, 3])  # the look-around's own stream
        self._s = np.zeros(max(self._n_hyp, 1))  # the hypotheses' unit look-around offsets
        self.views = RobotViewMemory()

    # ------------------------------------------------------------------ where the person went
    def _on_robot_view(self, t: float, sensor: SensorView) -> None:
        if self.whereabouts is not None:
            self.views.add(t, sensor)

    def _between(self, path, start: PersonSighting, end: PersonSighting) -> Trajectory:
        """The shortest path, or — in a gap with spare time — the path hypotheses of the prism drawn into
        ``prism.n_paths`` strata and merged on common times (:func:`~tmm_prob.human.prism.merge_branches`)."""
        if self.whereabouts is None or self._n_hyp == 0:
            return super()._between(path, start, end)
        prev = self._prev_state
        hyps = self.whereabouts.hypotheses(path, start, end, self.views, self._prism_rng,
                                           None if prev is None else prev.velocity)
        if len(hyps.trajectories) == 1:
            return hyps.trajectories[0]
        self.stats["prism_gaps"] += 1
        index, share = select_branches(hyps.weights, self.params.prism.n_paths, self._prism_rng)
        if len(index) == 1:
            return hyps.trajectories[int(index[0])]
        self.stats["prism_branches"] += len(index)
        return merge_branches([hyps.trajectories[i] for i in index], share)

    def _branch_mask(self, traj: Trajectory) -> np.ndarray | None:
        """(K, N): whether gaze hypothesis ``k`` follows the path hypothesis of sample ``i`` (None: one path)."""
        if traj.branch is None or self._n_hyp == 0:
            return None
        follow = assign_branches(traj.branch_weights, self._n_hyp, self.params.prism.n_paths)
        return follow[:, None] == np.asarray(traj.branch)[None, :]

    # ------------------------------------------------------------------ where the person looked
    def _offsets(self, traj: Trajectory) -> np.ndarray | None:
        """View offsets (K, N) of the gaze hypotheses at the samples of ``traj``, radians (None: independent samples).

        Each hypothesis is a unit Ornstein-Uhlenbeck process ``u_k(t)`` (time constant ``gaze_tau_s``,
        carried on from the previous trajectory), scaled by the sample's view-direction uncertainty,
        plus — unless the poses are the eyes' own — the look-around: a second unit process ``s_k(t)``
        (time constant ``scan_tau_s``) scaled by ``scan_sigma_rad``.  The hypotheses come in
        antithetic pairs (``u`` and ``-u``, ``s`` and ``-s``).
        """
        if self._n_hyp == 0:
            return None
        half = self._n_hyp // 2
        sigma = self._view_sigma(traj)
        scan = 0.0 if traj.mode == "ground_truth" else self.params.scan_sigma_rad
        out = np.empty((self._n_hyp, len(traj)))
        u, s, t_prev = self._u, self._s, self._u_t
        for i, t_i in enumerate(traj.times):
            dt = 0.0 if t_prev is None else max(float(t_i) - t_prev, 0.0)
            rho = 0.0 if t_prev is None else float(np.exp(-dt / self.params.gaze_tau_s))
            e = self._rng.standard_normal(half)
            u = rho * u + np.sqrt(1.0 - rho**2) * np.concatenate([e, -e])
            if scan > 0.0:
                rho_s = 0.0 if t_prev is None else float(np.exp(-dt / self.params.scan_tau_s))
                f = self._scan_rng.standard_normal(half)
                s = rho_s * s + np.sqrt(1.0 - rho_s**2) * np.concatenate([f, -f])
            t_prev = float(t_i) if t_prev is None else max(t_prev, float(t_i))
            out[:, i] = u * sigma[i] + (s * scan if scan > 0.0 else 0.0)
        self._u, self._s, self._u_t = u, s, t_prev
        return out

    def _view_sigma(self, traj: Trajectory) -> np.ndarray:
        """Per sample, the uncertainty of where the eyes point: the trajectory's heading uncertainty and,
        unless the poses are the eyes' own (``ground_truth``), ``head_sigma_rad`` in quadrature."""
        head = 0.0 if traj.mode == "ground_truth" else self.params.head_sigma_rad
        return np.hypot(traj.heading_sigma, head)

    def _unseen_terms(self, traj: Trajectory, offsets: np.ndarray | None, pos: np.ndarray, missing: np.ndarray,
                      which: np.ndarray | None = None, mask: np.ndarray | None = None):
        """``log(1 - v)`` per gaze hypothesis of every pose x object pair that could be in view.

        ``v`` is the graded visibility under the hypothesis (its view offset applied; with no
        hypotheses the marginal weight of :meth:`VisibilityModel.weights`), corrected for the time
        each sample stands for: ``v_eff = 1 - (1 - v) ** (dwell / glance_s)``.  With path hypotheses
        (``mask``, (K, N), :meth:`_branch_mask`) a hypothesis sees only from the samples of its own path.

        Returns
        -------
        pose, obj : ndarray of int, shape (P,)
            The pairs, sorted by object then pose (``obj`` indexes ``self.ids``).
        log_unseen : ndarray, shape (K, P)
            ``log(1 - v_eff)`` (K = 1 without hypotheses).
        w : ndarray, shape (P,)
            The marginal ``v_eff`` over the hypotheses.
        """
        objs = np.flatnonzero(~missing) if which is None else np.asarray(which)[~missing[which]]
        if offsets is None:
            f = self.visibility.view_factors(traj.eyes, traj.headings, pos[objs], self._range[objs])
        else:
            reach = min(np.pi, float(np.abs(offsets).max(initial=0.0)))
            f = self.visibility.view_factors(traj.eyes, traj.headings, pos[objs], self._range[objs],
                                             max_offset_rad=reach, max_range_scale=float(self._range_scale.max()))
        order = np.lexsort((f.pose, f.obj))
        pose, obj = f.pose[order], objs[f.obj[order]]
        if offsets is None:
            sigma = self._view_sigma(traj)
            v = (f.other[order] * self.visibility.fov_window(f.bearing[order], sigma[pose]))[None, :]
            v = np.where(v >= self.visibility.params.min_weight, v, 0.0)  # as in VisibilityModel.weights
        elif self.rendered_view is not None:
            # under one hypothesis the view is sharp: what covers enough pixels of its rendered view
            rv = self.rendered_view
            rv.set_objects(pos, self.cls)
            pitches = rv.pitches(traj, self._stand_pitch, float(np.hypot(*self.track.state().velocity)))
            v = rv.views(traj.eyes, traj.headings, offsets, pitches, pose, obj).astype(float)
        else:
            # under one hypothesis the view is sharp — the deterministic cone turned by the hypothesis' view
            # offset, its ranges scaled by the hypothesis' acuity: in view or not
            v = self.visibility.offset_views(f, offsets, self._range_scale)[:, order].astype(float)
        v = self._seen_together(v, pose, obj, pos)
        if mask is not None:
            v = v * mask[:, pose]
        expo = np.maximum(traj.dwell_s[pose], 0.0) / self.params.glance_s
        v_eff = -np.expm1(expo[None, :] * np.log1p(-np.clip(v, 0.0, 1.0 - 1e-12)))
        return pose, obj, np.log1p(-np.clip(v_eff, 0.0, 1.0 - 1e-12)), v_eff.mean(axis=0)

    def _seen_together(self, v: np.ndarray, pose: np.ndarray, obj: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """``v`` (K, P) with every object within ``covisible_m`` of a same-class object in view from the same
        sample in view too.

        The person's update is Algorithm 1 per class on what is seen at once.  Two knives side by side
        are seen in one glance (as the simulated person's camera, like a person, takes them in); a view
        model whose per-object pixel threshold takes one and misses the other would let the one seen
        take the believed place of its neighbour, and the person's belief lose an object.
        """
        r = self.params.covisible_m
        if r <= 0 or not len(obj):
            return v
        objs = np.unique(obj)
        cls = np.asarray(self.cls, dtype=object)[objs]
        d = np.linalg.norm(pos[objs][:, None] - pos[objs][None], axis=2)
        near = (d <= r) & (cls[:, None] == cls[None, :])
        np.fill_diagonal(near, False)
        if not near.any():
            return v
        v = v.copy()
        for a, b in zip(*np.nonzero(near)):
            ia, ib = np.flatnonzero(obj == objs[a]), np.flatnonzero(obj == objs[b])
            _, ka, kb = np.intersect1d(pose[ia], pose[ib], return_indices=True)
            v[:, ia[ka]] = np.maximum(v[:, ia[ka]], v[:, ib[kb]])
        return v

    def _remember(self, traj: Trajectory, offsets: np.ndarray | None, mask: np.ndarray | None) -> None:
        self._hist.append((traj, offsets, mask))
        self._hist_n += len(traj)
        while self._hist_n > self.params.max_history_samples and len(self._hist) > 1:
            self._hist_n -= len(self._hist.pop(0)[0])

    def _history_since(self, t: float) -> tuple[Trajectory, np.ndarray | None, np.ndarray | None] | None:
        parts = [h for h in self._hist if h[0].times[-1] > t]
        if not parts:
            return None
        cat = [np.concatenate([getattr(tr, a) for tr, _, _ in parts]) for a in
               ("times", "eyes", "headings", "heading_sigma", "dwell_s")]
        speed = np.concatenate([sample_speeds(tr) for tr, _, _ in parts])
        keep = cat[0] > t
        modes = {tr.mode for tr, _, _ in parts}
        hist = Trajectory(*(c[keep] for c in cat), True, modes.pop() if len(modes) == 1 else "history",
                          speed_m_s=speed[keep])
        offsets = None if parts[0][1] is None else np.concatenate([o for _, o, _ in parts], axis=1)[:, keep]
        mask = None
        if any(m is not None for _, _, m in parts):
            k = max(self._n_hyp, 1)
            mask = np.concatenate([np.ones((k, len(tr)), dtype=bool) if m is None else m for tr, _, m in parts],
                                  axis=1)[:, keep]
        return hist, offsets, mask

    def _p_seen_array(self) -> np.ndarray:
        """``p_seen`` per object: ``1 - E_k[Π (1 - v)]`` over the gaze hypotheses."""
        return np.clip(-np.expm1(self._log_unseen), 0.0, 1.0).mean(axis=0) + 0.0  # + 0.0: no negative zero

    def _process(self, traj, pos, cov, missing, moved, t) -> None:
        p = self.params
        if len(moved):
            # the person's belief before the move: the current most probable place
            current = self._current_modes()
            self._old_mean[moved] = current[0][moved]
            self._old_cov[moved] = current[1][moved]
            self._moved[moved] = True
            self._move_t[moved] = t
            self._ref[moved] = pos[moved]
            self._view_off[moved] = 0.0
            self._log_unseen[:, moved] = 0.0
            # the robot may have discovered the move late: replay the samples since it last saw the object
            for k in moved:
                since = self._robot_last_seen[k]
                found = self._history_since(-np.inf if np.isnan(since) else float(since))
                if found is not None:
                    _, _, lg, _ = self._unseen_terms(found[0], found[1], pos, missing, np.array([k]), found[2])
                    self._log_unseen[:, k] = lg.sum(axis=1)
                    self.stats["retroactive_p_seen"] += 1
            # a late-discovered move the person probably saw: their own update, now
            ps = self._p_seen_array()
            late = np.asarray(moved)[(ps[moved] > 0.5) & ~missing[moved]]
            if len(late):
                self._person_update(late, pos, float(t))
        self._robot_last_seen = np.where(np.isnan(self._robot_last_seen_now), self._robot_last_seen,
                                         self._robot_last_seen_now)
        obs: list[Observation] = []
        sp2 = p.perception_sigma_m**2
        if traj is not None:
            offsets = self._offsets(traj)
            mask = self._branch_mask(traj)
            pose, obj, lg, w = self._unseen_terms(traj, offsets, pos, missing, mask=mask)
            self._remember(traj, offsets, mask)
            # per hypothesis, the running sum of log(1 - v) of each object over its samples (pairs are
            # sorted by object, then pose): the interval's total is the group's last entry
            csum = np.cumsum(lg, axis=1)
            first = np.r_[True, obj[1:] != obj[:-1]] if len(obj) else np.zeros(0, dtype=bool)
            starts = np.flatnonzero(first)
            base = np.repeat(csum[:, starts] - lg[:, starts], np.diff(np.r_[starts, len(obj)]), axis=1)
            run = csum - base
            last = np.r_[starts[1:] - 1, len(obj) - 1] if len(obj) else starts
            groups = obj[starts]
            log_before = self._log_unseen[:, obj].copy()
            self._log_unseen[:, groups] += run[:, last]
            q = -np.expm1(run[:, last]).mean(axis=0)  # the probability of noticing the object in this interval
            seen_at = self._seen_offsets(traj, pose, obj, w, pos)
            for g, k in enumerate(groups):
                if q[g] >= p.w_min:
                    obs.append(Observation(self.ids[k], pos[k] + seen_at[k], cov[k] + np.eye(3) * sp2 / q[g],
                                           float(q[g]), t))
        if obs or len(moved):
            self.estimator.update(obs, t)
            self.stats["pseudo_observations"] += len(obs)
        if traj is not None and len(obj):
            # the person's own update runs sample by sample, in time order (as a person sees): at each
            # sample the objects probably in view (w >= w_min) that were by then more likely seen than not
            p_cum = -np.expm1(log_before + run).mean(axis=0)
            likely = ((w >= p.w_min) & (p_cum > 0.5)) | (w >= p.w_sure)
            pose_l, obj_l = pose[likely], obj[likely]
            by_time = np.argsort(pose_l, kind="stable")
            pose_l, obj_l = pose_l[by_time], obj_l[by_time]
            for i in np.unique(pose_l):
                self._person_update(obj_l[pose_l == i], pos, float(traj.times[i]), traj.eyes[i])
        self._t = t

    def _surface_offsets(self, objs: np.ndarray, pos: np.ndarray, eyes: np.ndarray) -> np.ndarray:
        """Offsets (len(objs), 3) from the centres of ``objs`` to where a view from ``eyes`` places them."""
        if not self.params.perceived_surface or not len(objs):
            return np.zeros((len(objs), 3))
        eyes = np.broadcast_to(np.asarray(eyes, dtype=float), (len(objs), 3))
        return visible_surface_offset(pos[objs], self._size[objs], eyes)

    def _seen_offsets(self, traj: Trajectory, pose: np.ndarray, obj: np.ndarray, w: np.ndarray,
                      pos: np.ndarray) -> np.ndarray:
        """Per object (M, 3): where the interval's last probable view (``w >= w_min``) places it, relative to
        ``β_robot``; objects not probably in view in the interval keep the person's latest view."""
        out = self._view_off.copy()
        sel = w >= self.params.w_min
        if self.params.perceived_surface and sel.any():
            last = np.full(len(self.ids), -1)
            np.maximum.at(last, obj[sel], pose[sel])
            objs = np.flatnonzero(last >= 0)
            out[objs] = self._surface_offsets(objs, pos, traj.eyes[last[objs]])
        return out

    def _person_update(self, seen_now: np.ndarray, pos: np.ndarray, t_i: float, eye: np.ndarray | None = None
                       ) -> None:
        """The person's own update (Algorithm 1) with the objects ``seen_now`` where the view from ``eye``
        places them (their ``β_robot`` places moved onto the visible surface; ``eye=None``: the latest view's)."""
        p = self.params
        sp2 = p.perception_sigma_m**2
        seen_now = np.asarray(seen_now, dtype=int)
        if eye is not None:
            self._view_off[seen_now] = self._surface_offsets(seen_now, pos, eye)
        before = read_belief(self._mode).positions(self.ids)
        res = self._mode.update([Observation(self.cls[k], pos[k] + self._view_off[k], np.eye(3) * sp2, 1.0, t_i)
                                 for k in seen_now], t_i)
        for j, (slot_id, kind) in zip(seen_now, res.assignments):
            if kind != "match":
                continue
            k = self._index[slot_id]
            if self._source[k] != j:
                if np.linalg.norm(before[k] - pos[j]) > p.moved_threshold_m:
                    self._slot_prev_mean[k] = before[k]
                    self._slot_prev_cov[k] = self._slot_cov(k)
                self._source[k] = j

    def _slot_cov(self, k: int) -> np.ndarray:
        """Covariance of what slot ``k`` holds now (its source's new place, or its previous place)."""
        j = self._source[k]
        if j < 0:
            return self._slot_prev_cov[k]
        return self._new_place(j)[1]

    def _new_place(self, j: int, fg: BeliefState | None = None, robot: BeliefState | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Where the person would believe object ``j`` after seeing it: the human estimator's estimate
        once it has taken the new place, else ``β_robot``; plus the person's own view uncertainty."""
        fg = fg or read_belief(self.estimator)
        robot = robot or read_belief(self.robot)
        sp2 = self.params.perception_sigma_m**2
        oid = self.ids[j]
        f, r = fg[oid], robot[oid]
        r_cov = r.cov if r.cov is not None else np.zeros((3, 3))
        seen = r.mean + self._view_off[j]  # where the person's latest view put it
        d = f.mean - seen
        S = f.cov + r_cov + np.eye(3) * sp2
        if f.n_obs > 0 and float(d @ np.linalg.solve(S, d)) <= 9.0:  # chi2(3) ~ 97 %
            return f.mean.copy(), f.cov + np.eye(3) * sp2
        return seen, r_cov + np.eye(3) * sp2

    def _new_places(self, fg: BeliefState, robot: BeliefState) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_new_place` of every object at once: means (M, 3) and covariances (M, 3, 3)."""
        sp2 = self.params.perception_sigma_m**2
        f_mean, f_cov = fg.positions(self.ids), fg.covariances(self.ids)
        n_obs = np.array([fg[i].n_obs for i in self.ids])
        r_cov = np.nan_to_num(robot.covariances(self.ids), nan=0.0)
        seen = robot.positions(self.ids) + self._view_off  # where the person's latest view put each
        d = f_mean - seen
        S = f_cov + r_cov + np.eye(3)[None] * sp2
        m2 = (d * np.linalg.solve(S, d[:, :, None])[:, :, 0]).sum(axis=1)
        agree = (n_obs > 0) & (m2 <= 9.0)  # chi2(3) ~ 97 %
        means = np.where(agree[:, None], f_mean, seen)
        covs = np.where(agree[:, None, None], f_cov, r_cov) + np.eye(3)[None] * sp2
        return means, covs

    def _current_modes(self) -> tuple[np.ndarray, np.ndarray]:
        """Per physical object: where the person believes it (the human estimator's estimate)."""
        fg = read_belief(self.estimator)
        sp2 = self.params.perception_sigma_m**2
        return fg.positions(self.ids), fg.covariances(self.ids) + np.eye(3)[None] * sp2

    def p_seen(self) -> dict[str, float]:
        """Per object: probability that the person has seen it since it last moved (since the start if it never did)."""
        self._require()
        ps = self._p_seen_array()
        return {oid: float(ps[k]) for k, oid in enumerate(self.ids)}

    def point_belief(self) -> BeliefState:
        """The point estimate used for SMCC: the most probable place of every belief slot (no covariances)."""
        b = self.belief()
        return BeliefState((ObjectBelief(o.id, o.cls, o.mean, None, o.status, o.last_seen, o.n_obs, o.p_seen)
                            for o in b.objects()), t=b.t)

    def belief(self) -> BeliefState:
        """β̂_human: the person's belief slots, each a Gaussian or a two-place mixture.

        Objects of one class are interchangeable to the person: when they see an object of a class,
        it takes the *nearest* place they believed for that class (their update rule, Algorithm 1),
        not necessarily its own.  So the belief is kept per *slot* (the ids of the person's initial
        belief): the most probable belief set is the person's update applied to the objects more
        likely seen than not (``p_seen > 0.5``) while they were probably in view.  A slot that took
        object ``j``'s new place is the mixture (new place: ``p_seen_j``; the slot's previous place:
        ``1 - p_seen_j``).  An object ``j`` that moved and was possibly but not probably seen
        (``w_min <= p_seen_j <= 0.5``) adds its new place with ``p_seen_j`` to the slot of its class
        nearest to that place.  ``mean``/``cov`` are the heavier component — never an average of
        two places; ``components`` the whole mixture; ``p_seen`` that of the object with the slot's id
        (:meth:`p_seen` is per physical object).
        """
        self._require()
        mode = read_belief(self._mode)  # read here, never kept: what is returned is built anew
        fg = read_belief(self.estimator)
        robot = read_belief(self.robot)
        ps = self._p_seen_array()
        n = len(self.ids)
        new_mean, new_cov = self._new_places(fg, robot)
        mode_pos = mode.positions(self.ids)
        # the mixture is built from the estimators' own Gaussians (valid by construction), unchecked, from
        # arrays of its own: later updates must not change a belief already returned
        prev_mean, prev_cov = self._slot_prev_mean.copy(), self._slot_prev_cov.copy()
        same = np.isclose(prev_mean, mode_pos).all(axis=1)  # np.allclose per slot
        comps: list[list[GaussianComponent]] = []
        for k in range(n):
            j = self._source[k]
            if j >= 0 and self._moved[j] and not same[k]:
                comps.append([_component(1.0 - ps[j], prev_mean[k], prev_cov[k]),
                              _component(ps[j], new_mean[j], new_cov[j])])
            elif j >= 0:
                comps.append([_component(1.0, mode_pos[k], new_cov[j])])
            else:
                comps.append([_component(1.0, prev_mean[k], prev_cov[k])])
        # possibly-seen moved objects: an alternative for the nearest single-component slot of their class
        sources = set(int(j) for j in self._source if j >= 0)
        cand = [j for j in np.argsort(-ps) if self._moved[j] and self.params.w_min <= ps[j] <= 0.5
                and j not in sources]
        for j in cand:
            m, c = new_mean[j], new_cov[j]
            slots = [k for k in range(n) if self.cls[k] == self.cls[j] and len(comps[k]) == 1]
            if not slots:
                continue
            k = min(slots, key=lambda s: float(np.linalg.norm(comps[s][0].mean - m)))
            base = comps[k][0]
            comps[k] = [_component(1.0 - ps[j], base.mean, base.cov), _component(ps[j], m, c)]
        objs = []
        for k, oid in enumerate(self.ids):
            cs = comps[k]
            top = max(cs, key=lambda c: c.weight)
            f = fg[oid]
            objs.append(ObjectBelief._unchecked(oid, self.cls[k], top.mean, top.cov, "tracked", f.last_seen, f.n_obs,
                                                float(ps[k]), tuple(cs) if len(cs) > 1 else ()))
        return BeliefState(objs, t=self._t)


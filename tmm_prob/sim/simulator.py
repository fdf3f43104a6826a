"""Scenarios and the simulation loop: :func:`simulate` (whole episode) and :func:`iter_episode` (streaming).

Scenarios (reproducible from ``seed`` through one ``numpy.random.Generator``):

``ParentsAreOut``
    The objects start tidy (on their home surfaces); while the person is away
    at least ``shuffle_fraction`` of them (default 80 %) are moved to other
    class-appropriate surfaces (events ``by="setup"`` at t = 0).  The robot's
    β_initial is the shuffled truth, the person's initial belief the tidy state.
    Then the person walks through the house (every room, in a random order,
    stopping to look at furniture; dwell times fill ``duration_s``, default 60 s)
    and the robot trails them.
``StaticWalkthrough``
    The same walk-through; nothing moves and both beliefs start correct (the error floor).
``CleanUp``
    Tidy start, beliefs correct; the person keeps picking objects up and putting
    them on other surfaces, and every ``robot_task_every_s`` the robot leaves
    its following to relocate one object itself.  Any duration.

Per step the loop advances the agents, executes due pick/put actions
(rebuilding the static scene only then), renders the robot's and the
person's cameras, decides keypoint visibility, and updates the person's
ground-truth belief: instances with at least ``min_object_pixels`` pixels in
the person's camera are located as the mean of their back-projected depth
pixels (world frame) and fed to :class:`~tmm_prob.estimators.DeterministicEstimator`
(the paper's Algorithm 1) as world observations with covariance
``person_obs_sigma_m**2 I``.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import InputTypeError, ValidationError
from ..estimators.deterministic import DeterministicEstimator
from ..observation import PERSON_CLASS, Frame, Observation
from ..validation import check_int
from ..world.geometry import CameraIntrinsics, camera_pose, invert_pose, transform_points
from .agents import Dwell, RobotFollower, RobotPose, Walk, WalkingAgent, plan_walk
from .episode import Episode, EpisodeStep, RelocationEvent
from .household import Household, load_household
from .mesh import Mesh, concatenate_meshes
from .objects import SimObject, place_tidy
from .person import PersonBody, eye_point, person_keypoints, person_mesh
from .render import Renderer, RenderParams

__all__ = ["SCENARIOS", "DEFAULT_DURATION_S", "SimParams", "EpisodeStream", "iter_episode", "simulate",
           "PERSON_ID"]

logger = logging.getLogger(__name__)

#: The scenario names.
SCENARIOS = ("ParentsAreOut", "StaticWalkthrough", "CleanUp")

#: Default duration per scenario, seconds.
DEFAULT_DURATION_S = {"ParentsAreOut": 60.0, "StaticWalkthrough": 60.0, "CleanUp": 300.0}

#: Object id of the person in instance labels.
PERSON_ID = "person_0"


@dataclass(frozen=True)
class SimParams:
    """Simulation parameters (units in the names).

    Attributes
    ----------
    shuffle_fraction : float
        ParentsAreOut: fraction of objects relocated before the walk-through.
    person_speed_mps : (float, float)
        Range of the person's walking speed, drawn per walk.
    dwell_s : (float, float)
        Range of a stop in front of furniture.
    follow_distance_m : (float, float)
        Range the robot's follow distance is drawn from (once per episode).
    robot_max_speed_mps : float
    robot_pan_rate_dps : float
        Maximum pan rate of the robot's camera, degrees/s.
    robot_camera_height_m : float
    robot_radius_m : float
        The robot's footprint radius (its planning grid is inflated by it).
    min_object_pixels : int
        Pixels an object needs in the person's camera to count as seen.
    min_keypoints : int
        Keypoints (of 17) in view and unoccluded for the person to count as visible to the robot.
    keypoint_depth_tolerance_m : float
        A keypoint is unoccluded when the first surface on its ray is at most this far in front of it.
    person_obs_sigma_m : float
        Nominal 1-sigma of the person's own object observations (their covariance).
    localisation_sigma_m, localisation_sigma_rad : float
        Noise of the robot's localised camera pose (``Frame.T_world_cam``), also its ``pose_cov``.
    robot_task_every_s : float
        CleanUp: the robot starts a pick-and-place task of its own this often.
    render : RenderParams
    body : PersonBody
    """

    shuffle_fraction: float = 0.8
    person_speed_mps: tuple[float, float] = (0.8, 1.4)
    dwell_s: tuple[float, float] = (1.0, 4.0)
    follow_distance_m: tuple[float, float] = (1.5, 2.2)
    robot_max_speed_mps: float = 1.0
    robot_pan_rate_dps: float = 90.0
    robot_camera_height_m: float = 1.1
    robot_radius_m: float = 0.18
    min_object_pixels: int = 20
    min_keypoints: int = 8
    keypoint_depth_tolerance_m: float = 0.15
    person_obs_sigma_m: float = 0.03
    localisation_sigma_m: float = 0.02
    localisation_sigma_rad: float = 0.01
    robot_task_every_s: float = 45.0
    render: RenderParams = field(default_factory=RenderParams)
    body: PersonBody = field(default_factory=PersonBody)

    def __post_init__(self) -> None:
        if not 0.0 <= self.shuffle_fraction <= 1.0:
            raise ValidationError(f"shuffle_fraction must be in [0, 1], got {self.shuffle_fraction!r}")
        for name in ("person_speed_mps", "dwell_s", "follow_distance_m"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValidationError(f"{name} must be a range (lo, hi) with 0 < lo <= hi, got {getattr(self, name)!r}")
        for name in ("min_object_pixels", "min_keypoints"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValidationError(f"{name} must be a positive integer, got {v!r}")
        if self.min_keypoints > 17:
            raise ValidationError(f"min_keypoints must be <= 17, got {self.min_keypoints}")
        for name in ("person_obs_sigma_m", "localisation_sigma_m", "localisation_sigma_rad"):
            if not getattr(self, name) >= 0:
                raise ValidationError(f"{name} must be >= 0, got {getattr(self, name)!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        return d


def checked_stream_args(scenario: str, seed: int, household: str | Household, duration_s: float | None,
                        rate_hz: float, camera: CameraIntrinsics | None, params: SimParams | None
                        ) -> tuple[CameraIntrinsics, float, SimParams, Household]:
    """An episode stream's arguments checked, defaults filled: ``(camera, duration_s, params, household)``."""
    camera = CameraIntrinsics.from_fov(320, 240, 60.0) if camera is None else camera
    duration_s = _check_args(scenario, seed, duration_s, rate_hz, camera)
    params = params or SimParams()
    if not isinstance(params, SimParams):
        raise InputTypeError(f"params must be a SimParams, got {type(params).__name__}")
    return camera, duration_s, params, load_household(household)


def _check_args(scenario: str, seed: int, duration_s: float | None, rate_hz: float, camera: CameraIntrinsics) -> float:
    if scenario not in SCENARIOS:
        raise ValidationError(f"unknown scenario {scenario!r}; choose one of {', '.join(SCENARIOS)}")
    check_int(seed, "seed")
    if duration_s is None:
        duration_s = DEFAULT_DURATION_S[scenario]
    if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float)) or not math.isfinite(duration_s) \
            or duration_s <= 0:
        raise ValidationError(f"duration_s must be a positive number of seconds, got {duration_s!r}")
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not 0 < rate_hz <= 100:
        raise ValidationError(f"rate_hz must be in (0, 100], got {rate_hz!r}")
    if not isinstance(camera, CameraIntrinsics):
        raise InputTypeError(f"camera must be a CameraIntrinsics, got {type(camera).__name__}")
    return float(duration_s)


def _rodrigues(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


class EpisodeStream:
    """A running simulation: the episode header now, the steps on iteration (nothing is kept).

    Attributes are those of :class:`~tmm_prob.sim.Episode` except ``steps``;
    ``events`` and ``stats`` grow while iterating.  Iterate once.
    """

    def __init__(self, scenario: str, seed: int, household: str | Household = "default", duration_s: float | None = None,
                 rate_hz: float = 10.0, camera: CameraIntrinsics | None = None, render: bool = True,
                 params: SimParams | None = None) -> None:
        camera, duration_s, params, hh = checked_stream_args(scenario, seed, household, duration_s, rate_hz, camera,
                                                             params)
        self.household = hh
        self.params = params
        self.camera = camera
        self.render = bool(render)
        self.scenario = scenario
        self.rate_hz = float(rate_hz)
        self.duration_s = duration_s
        self.n_steps = max(1, int(round(duration_s * rate_hz)))
        self.rng = np.random.default_rng(int(seed))
        self.config = {
            "scenario": scenario, "seed": int(seed),
            "household": hh.name if hh.source == hh.name else hh.source,
            "duration_s": duration_s, "rate_hz": float(rate_hz), "camera": camera.to_dict(), "render": self.render,
            "n_steps": self.n_steps, "params": params.to_dict(),
        }
        self.grid = hh.occupancy_grid(0.05)
        self.events: list[RelocationEvent] = []
        self.stats: Counter = Counter()
        # objects
        self.layout = place_tidy(hh, self.rng)
        self.tidy_state = self.layout.belief()
        if self.layout.away_from_home:
            self.stats["tidy_away_from_home"] = len(self.layout.away_from_home)
        if scenario == "ParentsAreOut":
            self._shuffle()
        self.initial_robot_belief = self.layout.belief(t=0.0)
        self.initial_person_belief = (self.tidy_state.copy() if scenario == "ParentsAreOut"
                                      else self.layout.belief(t=0.0))
        self.initial_person_belief.t = 0.0
        self.person_instance = len(self.layout.objects) + 1
        self.instance_labels = {o.instance: (o.id, o.cls) for o in self.layout.objects}
        self.instance_labels[self.person_instance] = (PERSON_ID, PERSON_CLASS)
        self._inst_to_idx = np.full(self.person_instance + 1, -1, dtype=np.int64)
        for k, o in enumerate(self.layout.objects):
            self._inst_to_idx[o.instance] = k
        self._started = False
        # the person's camera in colour (a child process streaming only the robot's frames turns it off)
        self._person_rgb = True

    # Set-up ---------------------------------------------------------------------------
    def _shuffle(self) -> None:
        objs = self.layout.objects
        n_target = int(math.ceil(self.params.shuffle_fraction * len(objs)))
        order = self.rng.permutation(len(objs))
        moved = 0
        for k in order:
            if moved >= n_target:
                break
            obj = objs[k]
            src_surface = obj.surface
            src_furniture = self.layout.household.surface_by_id[src_surface].furniture
            src_pos = obj.position.copy()
            dst = self.layout.relocate(obj, self.rng, exclude_furniture=src_furniture)
            if dst is None:
                self.stats["setup_relocation_failed"] += 1
                continue
            moved += 1
            self.events.append(RelocationEvent(0.0, 0.0, obj.id, src_surface, dst.id, tuple(src_pos.tolist()),
                                               tuple(obj.position.tolist()), "setup"))

    # Helpers ---------------------------------------------------------------------------
    def _look_target(self, furniture_id: str) -> np.ndarray:
        f = next(f for f in self.household.furniture if f.id == furniture_id)
        heights = [s.height_m for s in f.surfaces()]
        return np.array([f.center[0], f.center[1], float(np.mean(heights))])

    def _walkthrough_plan(self, start: np.ndarray) -> list:
        """Visit every room (random order), stopping in front of one piece of furniture in each.

        The dwell times are scaled so that the tour fills the duration (each within
        ``dwell_s[0]`` and ``3 * dwell_s[1]``); afterwards the person keeps visiting random furniture.
        """
        hh, rng = self.household, self.rng
        vp = hh.viewpoints
        start_room = hh.room_of(start)
        rooms = [r.name for r in hh.rooms if r.name != start_room]
        rooms = [rooms[k] for k in rng.permutation(len(rooms))]
        stops: list[str] = []
        for room in rooms:
            fur = [f.id for f in hh.furniture if f.room == room and f.id in vp and f.shape != "floor"]
            if not fur:
                fur = [f.id for f in hh.furniture if f.room == room and f.id in vp]
            if not fur:
                # no furniture: walk to the room centre
                stops.append(f"@room:{room}")
                continue
            stops.append(fur[int(rng.integers(len(fur)))])
        legs: list = []
        pos = np.asarray(start, dtype=float)
        walk_time = 0.0
        dwells: list[Dwell] = []
        for stop in stops:
            if stop.startswith("@room:"):
                room = next(r for r in hh.rooms if r.name == stop[6:])
                goal, look = room.center, np.array([*room.center, 0.8])
            else:
                goal, look = vp[stop], self._look_target(stop)
            pts = plan_walk(hh.walk_grid, pos, goal)
            speed = float(rng.uniform(*self.params.person_speed_mps))
            walk = Walk(pts, speed)
            if walk.length > 1e-6:
                legs.append(walk)
                walk_time += walk.length / speed
            d = Dwell(0.0, look, label=stop)
            legs.append(d)
            dwells.append(d)
            pos = np.asarray(goal, dtype=float)
        lo, hi = self.params.dwell_s
        budget = self.duration_s - walk_time - 1.0
        weights = rng.uniform(0.5, 1.5, size=len(dwells))
        per = budget * weights / weights.sum() if len(dwells) else weights
        for d, p in zip(dwells, per):
            d.duration_s = float(np.clip(p, lo, max(lo, 3.0 * hi)))
        return legs

    def _random_visit(self, agent: WalkingAgent) -> list:
        hh, rng = self.household, self.rng
        fur = [f for f in hh.viewpoints if hh.room_of(hh.viewpoints[f]) is not None]
        fid = fur[int(rng.integers(len(fur)))]
        pts = plan_walk(hh.walk_grid, agent.position, hh.viewpoints[fid])
        legs: list = []
        w = Walk(pts, float(rng.uniform(*self.params.person_speed_mps)))
        if w.length > 1e-6:
            legs.append(w)
        legs.append(Dwell(float(rng.uniform(*self.params.dwell_s)), self._look_target(fid), label=fid))
        return legs

    def _pick_place_task(self, agent: WalkingAgent, who: str, speed: tuple[float, float]) -> list:
        """Walk to an object, pick it up, carry it to another class-appropriate surface, put it down."""
        hh, rng, layout = self.household, self.rng, self.layout
        vp = hh.viewpoints
        resting = [o for o in layout.objects if o.surface is not None
                   and hh.surface_by_id[o.surface].furniture in vp]
        dests: list[str] = []
        for _ in range(10):
            if not resting:
                break
            obj = resting[int(rng.integers(len(resting)))]
            src_f = hh.surface_by_id[obj.surface].furniture
            dests = sorted({s.furniture for s in layout.candidate_surfaces(obj, exclude_furniture=src_f)} & set(vp))
            if dests:
                break
        else:
            return self._random_visit(agent)
        if not resting or not dests:
            return self._random_visit(agent)
        dst_f = dests[int(rng.integers(len(dests)))]
        state: dict = {}

        def pick(t: float) -> None:
            if obj.surface is None or hh.surface_by_id[obj.surface].furniture != src_f or obj.id in self._carried:
                self.stats["pick_aborted"] += 1
                return
            state["from"] = (obj.surface, obj.position.copy(), t, obj.yaw)
            obj.surface = None
            self._carried[obj.id] = who
            self._dirty = True

        def place(t: float) -> None:
            if "from" not in state or self._carried.get(obj.id) != who:
                return
            surfaces = [s for s in layout.candidate_surfaces(obj) if s.furniture == dst_f]
            dst = None
            for k in rng.permutation(len(surfaces)):
                spot = layout.find_spot(obj, surfaces[k], rng)
                if spot is not None:
                    layout.place(obj, surfaces[k], spot)
                    dst = surfaces[k]
                    break
            if dst is None:
                dst = layout.relocate(obj, rng)
                if dst is None:  # put it back where it was
                    src_s, src_p, _, src_yaw = state["from"]
                    layout.place(obj, hh.surface_by_id[src_s], (src_p, src_yaw))
                    dst = hh.surface_by_id[src_s]
                    self.stats["place_failed_put_back"] += 1
            del self._carried[obj.id]
            src_s, src_p, t0, _ = state["from"]
            self.events.append(RelocationEvent(float(t), float(t0), obj.id, src_s, dst.id, tuple(src_p.tolist()),
                                               tuple(obj.position.tolist()), who))
            self._dirty = True

        legs: list = []
        pos = agent.position
        for fid, action in ((src_f, pick), (dst_f, place)):
            pts = plan_walk(hh.walk_grid, pos, vp[fid])
            w = Walk(pts, float(rng.uniform(*speed)))
            if w.length > 1e-6:
                legs.append(w)
            legs.append(Dwell(float(rng.uniform(1.2, 2.5)), self._look_target(fid), action=action, label=fid))
            pos = vp[fid]
        return legs

    # The loop ---------------------------------------------------------------------------
    def __iter__(self) -> Iterator[EpisodeStep]:
        if self._started:
            raise RuntimeError("an EpisodeStream can be iterated only once")
        self._started = True
        return self._run()

    def _rebuild(self, renderer: Renderer, house_mesh: Mesh) -> None:
        renderer.set_static(concatenate_meshes([house_mesh, self.layout.resting_mesh()]))
        self.stats["scene_rebuilds"] += 1
        logger.debug("static scene rebuilt (%d relocations so far)", len(self.events))

    def _run(self) -> Iterator[EpisodeStep]:
        hh, rng, p, cam = self.household, self.rng, self.params, self.camera
        dt = 1.0 / self.rate_hz
        self._carried: dict[str, str] = {}
        self._dirty = False
        house_mesh = hh.static_mesh()
        renderer = Renderer(concatenate_meshes([house_mesh, self.layout.resting_mesh()]), p.render)
        estimator = DeterministicEstimator()
        estimator.initialize(self.initial_person_belief)
        # agents
        start = hh.entrance.copy()
        if self.scenario == "CleanUp":
            def person_next(agent: WalkingAgent) -> list:
                return self._pick_place_task(agent, "person", p.person_speed_mps)
            first_legs: list = []
        else:
            first_legs = self._walkthrough_plan(start)

            def person_next(agent: WalkingAgent) -> list:
                return self._random_visit(agent)
        person = WalkingAgent(start.copy(), 0.0, person_next)
        person.legs.extend(first_legs)
        person.obstacle = lambda: follower.position
        if first_legs and isinstance(first_legs[0], Walk):
            _, heading = first_legs[0].at(0.3)
            person.yaw = heading
        self._robot_grid = hh.occupancy_grid(0.05).inflate(p.robot_radius_m)
        robot_start = self._robot_start(start, person.yaw)
        follower = RobotFollower(
            self._robot_grid, robot_start, follow_distance_m=float(rng.uniform(*p.follow_distance_m)),
            max_speed_mps=p.robot_max_speed_mps, pan_rate_rps=math.radians(p.robot_pan_rate_dps),
            camera_height_m=p.robot_camera_height_m,
        )
        d0 = start - robot_start
        follower.yaw = follower.camera_yaw = math.atan2(d0[1], d0[0]) if np.hypot(*d0) > 1e-6 else person.yaw
        robot_task: WalkingAgent | None = None
        next_task_t = p.robot_task_every_s
        pose_cov = np.diag([p.localisation_sigma_rad**2] * 3 + [p.localisation_sigma_m**2] * 3)
        obs_cov = np.eye(3) * p.person_obs_sigma_m**2
        true_state = self.layout.belief()
        for k in range(self.n_steps):
            t = k * dt
            if k > 0:
                person.step(dt)
                if self.scenario == "CleanUp" and robot_task is None and t >= next_task_t:
                    robot_task = WalkingAgent(follower.position.copy(), follower.yaw, lambda a: [],
                                              eye_height_m=p.robot_camera_height_m, t=t - dt)
                    robot_task.legs.extend(self._pick_place_task(robot_task, "robot", (0.5, 0.9)))
                    next_task_t = t + p.robot_task_every_s
                if robot_task is not None:
                    robot_task.step(dt)
                    follower.position = robot_task.position.copy()
                    follower.yaw = robot_task.yaw
                    follower.camera_yaw = robot_task.gaze_yaw
                    follower.camera_pitch = max(-0.35, min(0.35, robot_task.head_pitch))
                    if not robot_task.legs:
                        robot_task = None
                        follower.trail.clear()
                else:
                    follower.step(dt, person.position, self._aim_point(person))
            changed = self._dirty
            if self._dirty:
                self._rebuild(renderer, house_mesh)
                self._dirty = False
            ppose = person.pose()
            kp = person_keypoints(ppose, p.body)
            # carried objects follow their carrier
            rpose = follower.pose()
            for oid, who in self._carried.items():
                obj = self.layout.by_id[oid]
                obj.position = self._hand_point(kp, rpose, who, obj)
            if k == 0 or changed or self._carried:
                true_state = self.layout.belief(t=None)
            # cameras
            T_robot = camera_pose(rpose.camera_position, rpose.camera_yaw, rpose.camera_pitch)
            T_person = camera_pose(eye_point(ppose, p.body), ppose.yaw + ppose.head_yaw, ppose.head_pitch)
            person_body = person_mesh(ppose, self.person_instance, p.body, kp)
            carried_by = {who: [self.layout.object_mesh(self.layout.by_id[o]) for o, w in self._carried.items()
                                if w == who] for who in ("person", "robot")}
            # person's camera: the robot's carried objects, not the person's own body or hands
            person_view = renderer._render(cam, T_person, concatenate_meshes(carried_by["robot"]) if carried_by["robot"]
                                          else None, rgb=self.render and self._person_rgb)
            robot_frame = None
            dyn = concatenate_meshes([person_body] + carried_by["person"]) if carried_by["person"] else person_body
            if self.render:
                robot_view = renderer._render(cam, T_robot, dyn, True)
                T_loc = self._localised(T_robot)
                robot_frame = Frame(t=t, camera=cam, T_world_cam=T_loc, depth=robot_view.depth, rgb=robot_view.rgb,
                                    pose_cov=pose_cov.copy(), instance=robot_view.instance,
                                    instance_labels=self.instance_labels, person_keypoints=kp.copy(), agent="robot",
                                    T_world_cam_true=T_robot)
            else:
                T_loc = None
            n_kp = self._keypoints_visible(renderer, T_robot, kp, dyn)
            visible, observations = self._person_perception(person_view, T_person, t, obs_cov)
            result = estimator.update(observations, t)
            if k == 0 or any(kind == "match" for _, kind in result.assignments):
                person_belief = estimator.belief()  # otherwise nothing changed: share the last copy
            person_frame = None
            if self.render:
                person_frame = Frame(t=t, camera=cam, T_world_cam=T_person, depth=person_view.depth,
                                     rgb=person_view.rgb, pose_cov=None, instance=person_view.instance,
                                     instance_labels=self.instance_labels, person_keypoints=None, agent="person")
            self.stats["steps"] += 1
            yield EpisodeStep(
                t=t, robot_frame=robot_frame, person_frame=person_frame, true_state=true_state,
                person_belief=person_belief, person_pose=ppose, robot_pose=rpose, person_keypoints=kp,
                robot_T_world_cam=T_robot, person_T_world_cam=T_person, visible_to_person=visible,
                person_visible_to_robot=n_kp >= p.min_keypoints, n_keypoints_visible=n_kp,
                carried=dict(self._carried), robot_T_world_cam_localised=T_loc,
            )

    def _robot_start(self, start: np.ndarray, yaw: float) -> np.ndarray:
        """A free spot 0.9-1.5 m from the person's start, behind them if possible, never ahead of them."""
        grid = self._robot_grid
        for off in (0.0, 0.4, -0.4, 0.8, -0.8, 1.2, -1.2):
            for dist in (1.5, 1.2, 0.9, 0.7):
                a = yaw + math.pi + off
                cand = start + dist * np.array([math.cos(a), math.sin(a)])
                if not grid.is_blocked(cand)[()] and not grid.segments_blocked(start[None], cand[None])[0]:
                    return cand
        self.stats["robot_start_at_person"] += 1
        return start.copy()

    @staticmethod
    def _aim_point(person: WalkingAgent) -> np.ndarray:
        return np.array([person.position[0], person.position[1], 1.15])

    def _hand_point(self, kp: np.ndarray, rpose: RobotPose, who: str, obj: SimObject) -> np.ndarray:
        if who == "person":
            wrist = kp[10]  # right wrist
            return wrist - np.array([0.0, 0.0, 0.02 + obj.size_m[2] / 2])
        fwd = np.array([math.cos(rpose.yaw), math.sin(rpose.yaw)])
        xy = np.array([rpose.x, rpose.y]) + 0.3 * fwd
        return np.array([xy[0], xy[1], 0.8])

    def _localised(self, T: np.ndarray) -> np.ndarray:
        p = self.params
        if p.localisation_sigma_m == 0 and p.localisation_sigma_rad == 0:
            return T.copy()
        w = self.rng.normal(0.0, p.localisation_sigma_rad, 3)
        v = self.rng.normal(0.0, p.localisation_sigma_m, 3)
        out = T.copy()
        out[:3, :3] = T[:3, :3] @ _rodrigues(w)
        out[:3, 3] = T[:3, 3] + T[:3, :3] @ v
        return out

    def _keypoints_visible(self, renderer: Renderer, T_world_cam: np.ndarray, kp: np.ndarray, body: Mesh) -> int:
        """Keypoints inside the image, within range, and not hidden by the scene or the body itself.

        A keypoint (a joint centre, inside the body) counts as unoccluded when the
        first surface along its ray is no more than ``keypoint_depth_tolerance_m``
        in front of it: the body's own surface there, not a wall or the far side of the torso.
        """
        cam = self.camera
        pc = transform_points(invert_pose(T_world_cam), kp)
        uv, z = cam.project(pc)
        inside = cam.in_image(uv) & (z > 0.2) & (z < renderer.params.max_range_m)
        if not inside.any():
            return 0
        origin = T_world_cam[:3, 3]
        targets = kp[inside]
        hit = renderer.cast_distances(np.repeat(origin[None], len(targets), axis=0), targets, body)
        length = np.linalg.norm(targets - origin, axis=1)
        return int((hit >= length - self.params.keypoint_depth_tolerance_m).sum())

    def _person_perception(self, view, T_world_cam: np.ndarray, t: float, cov: np.ndarray
                           ) -> tuple[set[str], list[Observation]]:
        inst = view.instance.ravel()
        n_inst = len(self._inst_to_idx)
        counts = np.bincount(inst, minlength=n_inst)[:n_inst]
        counts[0] = 0
        counts[self.person_instance] = 0
        vis_inst = np.flatnonzero(counts >= self.params.min_object_pixels)
        if len(vis_inst) == 0:
            return set(), []
        lut = np.zeros(n_inst, dtype=bool)
        lut[vis_inst] = True
        sel = np.flatnonzero(lut[np.minimum(inst, n_inst - 1)] & (inst < n_inst))
        W = self.camera.width
        z = view.depth.ravel()[sel].astype(float)
        pc = self.camera.backproject(sel % W + 0.5, sel // W + 0.5, z)
        pw = pc @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
        vals = inst[sel]
        cnt = np.bincount(vals, minlength=n_inst)
        means = np.stack([np.bincount(vals, weights=pw[:, a], minlength=n_inst) for a in range(3)], axis=1)
        visible: set[str] = set()
        obs: list[Observation] = []
        for v in vis_inst:
            obj = self.layout.objects[self._inst_to_idx[v]]
            visible.add(obj.id)
            obs.append(Observation(obj.cls, means[v] / cnt[v], cov.copy(), 1.0, t, n_points=int(cnt[v]),
                                   source_id=obj.id))
        return visible, obs


def iter_episode(scenario: str, seed: int, household: str | Household = "default", duration_s: float | None = None,
                 rate_hz: float = 10.0, camera: CameraIntrinsics | None = None, render: bool = True,
                 params: SimParams | None = None) -> EpisodeStream:
    """Stream an episode step by step without keeping the steps (or their images).

    Same arguments as :func:`simulate`.  The returned :class:`EpisodeStream`
    carries the episode header (``config``, ``household``, ``grid``,
    ``initial_robot_belief``, ``initial_person_belief``, ``tidy_state``,
    ``instance_labels``; ``events`` and ``stats`` grow during the run) and
    yields :class:`~tmm_prob.sim.EpisodeStep` objects when iterated.
    """
    return EpisodeStream(scenario, seed, household, duration_s, rate_hz, camera, render, params)


def simulate(scenario: str, seed: int, household: str | Household = "default", duration_s: float | None = None,
             rate_hz: float = 10.0, camera: CameraIntrinsics | None = None, render: bool = True,
             params: SimParams | None = None) -> Episode:
    """Simulate one episode.

    Parameters
    ----------
    scenario : {"ParentsAreOut", "StaticWalkthrough", "CleanUp"}
    seed : int
        Everything random (tidy placement, shuffle, routes, speeds, localisation noise) derives from it.
    household : str or Path or Household
        A built-in name (``"default"``, see :func:`~tmm_prob.sim.builtin_households`) or a JSON path.
    duration_s : float, optional
        Seconds; default per scenario (:data:`DEFAULT_DURATION_S`: 60, 60, 300).
    rate_hz : float
        Steps per second (both cameras render every step).
    camera : CameraIntrinsics, optional
        Both agents' camera; default ``CameraIntrinsics.from_fov(320, 240, 60)``.
    render : bool
        Keep rendered frames in the steps.  With ``False`` ``robot_frame`` and
        ``person_frame`` are None (the person's camera is still rendered
        internally, without colour, for their ground-truth belief).  Kept
        frames cost about 0.85 MB per agent and step at 320 x 240 (1 GB for a
        60 s episode at 10 Hz): use :func:`iter_episode` for long runs.
    params : SimParams, optional

    Returns
    -------
    Episode

    Raises
    ------
    ValidationError
        Unknown scenario, negative/zero duration, bad rate or seed.
    FormatError
        Unknown or invalid household.
    """
    stream = iter_episode(scenario, seed, household, duration_s, rate_hz, camera, render, params)
    steps = list(stream)
    return Episode(
        config=stream.config, household=stream.household, grid=stream.grid,
        initial_robot_belief=stream.initial_robot_belief, initial_person_belief=stream.initial_person_belief,
        tidy_state=stream.tidy_state, steps=steps, events=list(stream.events), instance_labels=stream.instance_labels,
        stats=stream.stats,
    )

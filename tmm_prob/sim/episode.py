"""Episodes: what a simulation run produces, and its on-disk format (JSON + ``.npz``, versioned, no pickle).

Directory layout (format ``tmm_prob.episode``, version :data:`EPISODE_FORMAT_VERSION`;
documented in ``tmm_prob/sim/SCHEMA.md``)::

    episode.json        header: format, format_version, config, the household document,
                        object ids/classes/instance values, initial beliefs, tidy state, events
    steps.json          per step: t, poses (true and as localised), camera poses, keypoints,
                        visibility, true object positions, the person's belief
    map.yaml, map.pgm   the occupancy grid (ROS map_server format)
    frames/             only with save_frames=True: robot_000000.npz, person_000000.npz, ...
                        each with rgb (H, W, 3) uint8, depth (H, W) float32 metres (0 = no return),
                        instance (H, W) int32 (0 = background)

:func:`load_episode` raises :class:`~tmm_prob.errors.FormatError` with a one-line
message for a directory that is not an episode, unreadable JSON, or another version.
"""

from __future__ import annotations

import json
import logging
import zipfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..belief import BeliefState, ObjectBelief
from ..errors import FormatError, InputTypeError, ValidationError
from ..observation import Frame
from ..world.geometry import CameraIntrinsics
from ..world.occupancy import OccupancyGrid, load_map, save_map
from .agents import RobotPose
from .household import Household, parse_household
from .person import PersonPose

__all__ = [
    "EPISODE_FORMAT_VERSION",
    "RelocationEvent",
    "EpisodeStep",
    "Episode",
    "EpisodeWriter",
    "save_episode",
    "load_episode",
]

logger = logging.getLogger(__name__)

#: Version of the directory format written by :func:`save_episode`.
EPISODE_FORMAT_VERSION = 1
_FORMAT = "tmm_prob.episode"


@dataclass(frozen=True)
class RelocationEvent:
    """One object relocation.

    Attributes
    ----------
    t : float
        When the object was put down, seconds (``0.0`` for the relocations of
        the ParentsAreOut set-up, which happen before the episode starts).
    t_pick : float
        When it was picked up (equal to ``t`` for set-up relocations).
    object_id : str
    from_surface, to_surface : str
        Surface ids (``furniture`` or ``furniture/shelf<k>``).
    from_position, to_position : tuple of float
        Object centres, metres, world frame.
    by : str
        ``"person"``, ``"robot"`` or ``"setup"`` (moved while the person was away).
    """

    t: float
    t_pick: float
    object_id: str
    from_surface: str
    to_surface: str
    from_position: tuple[float, float, float]
    to_position: tuple[float, float, float]
    by: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": self.t, "t_pick": self.t_pick, "object_id": self.object_id, "from_surface": self.from_surface,
            "to_surface": self.to_surface, "from_position": list(self.from_position),
            "to_position": list(self.to_position), "by": self.by,
        }

    @classmethod
    def from_dict(cls, d: dict) -> RelocationEvent:
        return cls(float(d["t"]), float(d["t_pick"]), d["object_id"], d["from_surface"], d["to_surface"],
                   tuple(d["from_position"]), tuple(d["to_position"]), d["by"])


@dataclass
class EpisodeStep:
    """Everything about one time step.

    Attributes
    ----------
    t : float
        Seconds from the start.
    robot_frame : Frame or None
        The robot's RGB-D + instance frame.  ``T_world_cam`` is the *localised*
        pose (the true one perturbed by the localisation noise, whose covariance is
        ``pose_cov``); ``person_keypoints`` are the true 3-D COCO-17 keypoints.
        None when simulated with ``render=False`` or loaded without frames.
    person_frame : Frame or None
        The person's head camera (true pose, ``pose_cov`` None); the person's own body is not rendered.
    true_state : BeliefState
        β_true: every object's true centre (carried objects at the carrier's hand).
        Steps share one instance while nothing moves: treat it as read-only.
    person_belief : BeliefState
        β_human, ground truth: the deterministic estimator (Algorithm 1) fed the person's own perception.
    person_pose : PersonPose
        Body x, y, yaw, head yaw and pitch (relative to the body), gait.
    robot_pose : RobotPose
        True base pose and camera pan/tilt.
    person_keypoints : ndarray, shape (17, 3)
        True COCO-17 keypoints, world frame.
    robot_T_world_cam : ndarray, shape (4, 4)
        True robot camera pose.
    person_T_world_cam : ndarray, shape (4, 4)
        True person head-camera pose.
    visible_to_person : set of str
        Objects with at least ``min_object_pixels`` pixels in the person's camera.
    person_visible_to_robot : bool
        At least ``min_keypoints`` keypoints inside the robot's image, within range, not occluded by the scene.
    n_keypoints_visible : int
    carried : dict of str -> str
        Object id -> agent carrying it at this step.
    """

    t: float
    robot_frame: Frame | None
    person_frame: Frame | None
    true_state: BeliefState
    person_belief: BeliefState
    person_pose: PersonPose
    robot_pose: RobotPose
    person_keypoints: np.ndarray
    robot_T_world_cam: np.ndarray
    person_T_world_cam: np.ndarray
    visible_to_person: set[str]
    person_visible_to_robot: bool
    n_keypoints_visible: int = 0
    carried: dict[str, str] = field(default_factory=dict)
    robot_T_world_cam_localised: np.ndarray | None = None


@dataclass
class Episode:
    """A simulated episode (see :func:`tmm_prob.sim.simulate`).

    Attributes
    ----------
    config : dict
        ``scenario``, ``seed``, ``household``, ``duration_s``, ``rate_hz``, ``camera`` (intrinsics dict),
        ``render``, and the simulation parameters.
    household : Household
    grid : OccupancyGrid
        Walls and furniture, 5 cm cells (not inflated).
    initial_robot_belief : BeliefState
        The robot's β_initial (the true state at t = 0; for ParentsAreOut: the shuffled truth).
    initial_person_belief : BeliefState
        The person's belief at t = 0 (for ParentsAreOut: the tidy state).
    tidy_state : BeliefState
        The objects on their home surfaces.
    steps : list of EpisodeStep
    events : list of RelocationEvent
    instance_labels : dict of int -> (object_id, cls)
        What each instance value is; the person is ``("person_0", "person")``.
    stats : Counter
        Counters of the run (e.g. ``scene_rebuilds``, ``relocation_failed``).
    """

    config: dict
    household: Household
    grid: OccupancyGrid
    initial_robot_belief: BeliefState
    initial_person_belief: BeliefState
    tidy_state: BeliefState
    steps: list[EpisodeStep]
    events: list[RelocationEvent]
    instance_labels: dict[int, tuple[str, str]]
    stats: Counter = field(default_factory=Counter)

    @property
    def times(self) -> np.ndarray:
        return np.array([s.t for s in self.steps])

    @property
    def object_ids(self) -> list[str]:
        return self.tidy_state.ids

    def person_visible_fraction(self) -> float:
        """Fraction of steps in which the person is visible to the robot."""
        if not self.steps:
            return 0.0
        return float(np.mean([s.person_visible_to_robot for s in self.steps]))

    def moved_mask(self, tol_m: float = 0.05) -> np.ndarray:
        """Per object (``object_ids`` order): whether its initial true location differs from the tidy one by more
        than ``tol_m``."""
        a = self.initial_robot_belief.positions(self.object_ids)
        b = self.tidy_state.positions(self.object_ids)
        return np.linalg.norm(a - b, axis=1) > tol_m

    def moved_fraction(self, tol_m: float = 0.05) -> float:
        """Fraction of objects whose initial true location differs from the tidy one by more than ``tol_m``."""
        return float(np.mean(self.moved_mask(tol_m)))


# Serialisation ------------------------------------------------------------------------------------
def _belief_arrays(b: BeliefState, ids: list[str]) -> dict[str, Any]:
    return {"mean": np.round(b.positions(ids), 6).tolist()}


def _person_belief_dict(b: BeliefState, ids: list[str]) -> dict[str, Any]:
    objs = [b[i] for i in ids]
    return {
        "mean": np.round(np.array([o.mean for o in objs]), 6).tolist(),
        "last_seen": [o.last_seen for o in objs],
        "n_obs": [o.n_obs for o in objs],
    }


def _pose_list(T: np.ndarray) -> list[float]:
    return np.round(np.asarray(T, dtype=float), 9).ravel().tolist()


def _step_dict(s: EpisodeStep, ids: list[str]) -> dict[str, Any]:
    rf = s.robot_frame
    return {
        "t": s.t,
        "robot_pose": [s.robot_pose.x, s.robot_pose.y, s.robot_pose.yaw, s.robot_pose.camera_yaw,
                       s.robot_pose.camera_pitch, s.robot_pose.camera_height_m],
        "person_pose": [s.person_pose.x, s.person_pose.y, s.person_pose.yaw, s.person_pose.head_yaw,
                        s.person_pose.head_pitch, s.person_pose.gait_phase, s.person_pose.gait_amplitude],
        "robot_T_world_cam": _pose_list(s.robot_T_world_cam),
        "robot_T_world_cam_localised": None if s.robot_T_world_cam_localised is None
        else _pose_list(s.robot_T_world_cam_localised),
        "robot_pose_cov": None if rf is None or rf.pose_cov is None else np.asarray(rf.pose_cov).ravel().tolist(),
        "person_T_world_cam": _pose_list(s.person_T_world_cam),
        "person_keypoints": np.round(s.person_keypoints, 6).tolist(),
        "visible_to_person": sorted(s.visible_to_person),
        "person_visible_to_robot": bool(s.person_visible_to_robot),
        "n_keypoints_visible": int(s.n_keypoints_visible),
        "carried": s.carried,
        "true_state": _belief_arrays(s.true_state, ids),
        "person_belief": _person_belief_dict(s.person_belief, ids),
    }


class EpisodeWriter:
    """Write an episode step by step (frames go to disk at once, so nothing large is kept in memory).

    Parameters
    ----------
    directory : str or Path
        The episode folder.  It is built in a hidden temporary sibling and renamed into place, with
        its manifest, by :meth:`close`; until then (and after an interruption) ``directory`` is untouched.
    object_ids : list of str
        The order of objects in the per-step arrays.
    save_frames : bool
        Write each step's images as ``frames/<agent>_<step>.npz``.
    overwrite : bool
        Replace an existing non-empty ``directory`` (checked here, before any step is simulated).

    Call :meth:`add` per step, then :meth:`close` with the header fields; or use it as a context
    manager, which calls :meth:`abort` (removing the temporary folder) if the block raises.
    """

    def __init__(self, directory: str | Path, object_ids: list[str], save_frames: bool = False,
                 overwrite: bool = False) -> None:
        from contextlib import ExitStack

        from ..io import atomic_directory

        self.directory = Path(directory)
        self.ids = list(object_ids)
        self.save_frames = bool(save_frames)
        self._steps: list[dict] = []
        self._stack = ExitStack()
        self._tmp = self._stack.enter_context(atomic_directory(self.directory, "episode", overwrite=overwrite))
        if self.save_frames:
            (self._tmp / "frames").mkdir(exist_ok=True)

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def abort(self) -> None:
        """Give up: remove the temporary folder, leave ``directory`` as it was."""
        self._stack.__exit__(RuntimeError, RuntimeError("episode writing aborted"), None)

    def add(self, step: EpisodeStep) -> None:
        """Record one step (and write its frames)."""
        k = len(self._steps)
        self._steps.append(_step_dict(step, self.ids))
        if self.save_frames:
            for name, fr in (("robot", step.robot_frame), ("person", step.person_frame)):
                if fr is None:
                    continue
                arrays = {"depth": fr.depth, "instance": fr.instance}
                if fr.rgb is not None:
                    arrays["rgb"] = fr.rgb
                np.savez_compressed(self._tmp / "frames" / f"{name}_{k:06d}.npz", **arrays)

    def close(self, *, config: dict, household: Household, grid: OccupancyGrid, initial_robot_belief: BeliefState,
              initial_person_belief: BeliefState, tidy_state: BeliefState, events: list[RelocationEvent],
              instance_labels: dict, stats: Counter | dict) -> Path:
        """Write the header, the steps and the map, and rename the folder into place; returns the directory."""
        ids = self.ids
        header = {
            "format": _FORMAT,
            "format_version": EPISODE_FORMAT_VERSION,
            "config": config,
            "household": household.data,
            "objects": {"ids": ids, "classes": tidy_state.class_labels(ids)},
            "instance_labels": {str(k): list(v) for k, v in instance_labels.items()},
            "initial_robot_belief": initial_robot_belief.to_dict(),
            "initial_person_belief": initial_person_belief.to_dict(),
            "tidy_state": tidy_state.to_dict(),
            "events": [e.to_dict() for e in events],
            "stats": dict(stats),
            "n_steps": len(self._steps),
            "frames_saved": self.save_frames,
        }
        out = self._tmp
        try:
            (out / "steps.json").write_text(json.dumps({"format": _FORMAT, "format_version": EPISODE_FORMAT_VERSION,
                                                        "steps": self._steps}))
            save_map(grid, out / "map.yaml")
            (out / "episode.json").write_text(json.dumps(header))
        except BaseException:
            self.abort()
            raise
        self._stack.close()  # manifest, then the rename
        return self.directory


def save_episode(episode: Episode, directory: str | Path, save_frames: bool = False, overwrite: bool = False) -> Path:
    """Write ``episode`` to ``directory`` in the documented open format, all at once (see :class:`EpisodeWriter`).

    Parameters
    ----------
    episode : Episode
    directory : str or Path
    save_frames : bool
        Also write every frame's images as ``frames/<agent>_<step>.npz`` (compressed).
    overwrite : bool
        Replace an existing non-empty ``directory``.

    Returns
    -------
    Path
        The directory.
    """
    if not isinstance(episode, Episode):
        raise InputTypeError(f"episode must be an Episode, got {type(episode).__name__}")
    with EpisodeWriter(directory, episode.object_ids, save_frames, overwrite=overwrite) as writer:
        for step in episode.steps:
            writer.add(step)
        return writer.close(
            config=episode.config, household=episode.household, grid=episode.grid,
            initial_robot_belief=episode.initial_robot_belief, initial_person_belief=episode.initial_person_belief,
            tidy_state=episode.tidy_state, events=episode.events, instance_labels=episode.instance_labels,
            stats=episode.stats,
        )


def _read_json(path: Path, what: str) -> dict:
    from ..io import read_json

    data = read_json(path, f"episode {what}")
    if not isinstance(data, dict) or data.get("format") != _FORMAT:
        raise FormatError(f"{path} is not a tmm_prob episode file (field 'format' must be {_FORMAT!r})")
    if data.get("format_version") != EPISODE_FORMAT_VERSION:
        raise FormatError(
            f"{path}: episode format_version {data.get('format_version')!r} is not supported "
            f"(this version reads {EPISODE_FORMAT_VERSION})"
        )
    return data


def load_episode(directory: str | Path, load_frames: bool = True,
                 agents: tuple[str, ...] = ("robot", "person")) -> Episode:
    """Read an episode written by :func:`save_episode`.

    Parameters
    ----------
    directory : str or Path
    load_frames : bool
        Load the saved images (when the episode has them) into the steps' frames.
    agents : tuple of str
        Whose frames to load (``"robot"``, ``"person"``); the other agent's frames stay None.  Replaying
        an episode through the estimators needs only the robot's, half the memory.

    Raises
    ------
    FormatError
        One-line message: not an episode directory, unreadable JSON, wrong format version, malformed field.
    """
    from ..io import read_manifest

    d = Path(directory)
    if not d.is_dir():
        raise FormatError(f"episode directory {d} does not exist")
    if not set(agents) <= {"robot", "person"}:
        raise ValidationError(f"agents must be a subset of ('robot', 'person'), got {agents!r}")
    files = set(read_manifest(d, "episode")["files"])
    header = _read_json(d / "episode.json", "header")
    body = _read_json(d / "steps.json", "steps")
    try:
        household = parse_household(header["household"], source=f"{d}/episode.json")
        ids = header["objects"]["ids"]
        classes = header["objects"]["classes"]
        labels = {int(k): (v[0], v[1]) for k, v in header["instance_labels"].items()}
        cam = CameraIntrinsics.from_dict(header["config"]["camera"])
        grid = load_map(d / "map.yaml")
        episode = Episode(
            config=header["config"],
            household=household,
            grid=grid,
            initial_robot_belief=BeliefState.from_dict(header["initial_robot_belief"]),
            initial_person_belief=BeliefState.from_dict(header["initial_person_belief"]),
            tidy_state=BeliefState.from_dict(header["tidy_state"]),
            steps=[],
            events=[RelocationEvent.from_dict(e) for e in header["events"]],
            instance_labels=labels,
            stats=Counter(header.get("stats", {})),
        )
        frames_saved = bool(header.get("frames_saved")) and load_frames
        prev_true = None
        for k, s in enumerate(body["steps"]):
            t = float(s["t"])
            true_pos = np.asarray(s["true_state"]["mean"], dtype=float)
            if prev_true is not None and np.array_equal(prev_true[0], true_pos):
                true_state = prev_true[1]
            else:
                true_state = BeliefState.from_arrays(ids, classes, true_pos, t=None)
                prev_true = (true_pos, true_state)
            pb = s["person_belief"]
            person_belief = BeliefState(
                (ObjectBelief(i, c, m, None, "tracked", ls, n) for i, c, m, ls, n in
                 zip(ids, classes, pb["mean"], pb["last_seen"], pb["n_obs"])), t=t)
            rp = RobotPose(*[float(v) for v in s["robot_pose"]])
            pp = PersonPose(*[float(v) for v in s["person_pose"]])
            kp = np.asarray(s["person_keypoints"], dtype=float).reshape(17, 3)
            T_r = np.asarray(s["robot_T_world_cam"], dtype=float).reshape(4, 4)
            T_rl = None if s["robot_T_world_cam_localised"] is None else np.asarray(
                s["robot_T_world_cam_localised"], dtype=float).reshape(4, 4)
            T_p = np.asarray(s["person_T_world_cam"], dtype=float).reshape(4, 4)
            pose_cov = None if s["robot_pose_cov"] is None else np.asarray(s["robot_pose_cov"], dtype=float).reshape(6, 6)
            robot_frame = person_frame = None
            if frames_saved:
                for agent in agents:
                    if f"frames/{agent}_{k:06d}.npz" not in files:
                        raise FormatError(f"episode {d} is incomplete: frames/{agent}_{k:06d}.npz is not in its manifest")
                if "robot" in agents:
                    robot_frame = _load_frame(d / "frames" / f"robot_{k:06d}.npz", t, cam,
                                              T_r if T_rl is None else T_rl, pose_cov, labels, kp, "robot", T_true=T_r)
                if "person" in agents:
                    person_frame = _load_frame(d / "frames" / f"person_{k:06d}.npz", t, cam, T_p, None, labels, kp,
                                               "person")
            episode.steps.append(EpisodeStep(
                t=t, robot_frame=robot_frame, person_frame=person_frame, true_state=true_state,
                person_belief=person_belief, person_pose=pp, robot_pose=rp, person_keypoints=kp,
                robot_T_world_cam=T_r, person_T_world_cam=T_p, visible_to_person=set(s["visible_to_person"]),
                person_visible_to_robot=bool(s["person_visible_to_robot"]),
                n_keypoints_visible=int(s.get("n_keypoints_visible", 0)), carried=dict(s.get("carried", {})),
                robot_T_world_cam_localised=T_rl,
            ))
    except FormatError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FormatError(f"episode {d} is malformed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
    if len(episode.steps) != header.get("n_steps"):
        raise FormatError(f"episode {d}: steps.json holds {len(episode.steps)} steps, header says {header.get('n_steps')}")
    return episode


def _load_frame(path: Path, t: float, cam: CameraIntrinsics, T: np.ndarray, pose_cov: np.ndarray | None,
                labels: dict, kp: np.ndarray, agent: str, T_true: np.ndarray | None = None) -> Frame | None:
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            depth = z["depth"]
            instance = z["instance"]
            rgb = z["rgb"] if "rgb" in z.files else None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise FormatError(f"cannot read frame {path}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    return Frame(t=t, camera=cam, T_world_cam=T, depth=depth, rgb=rgb, pose_cov=pose_cov, instance=instance,
                 instance_labels=labels, person_keypoints=kp if agent == "robot" else None, agent=agent,
                 T_world_cam_true=T_true)


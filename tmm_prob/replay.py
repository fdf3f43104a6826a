"""The estimators on a stream of recorded frames: a ROS bag, a replayed episode, any iterable of frames.

No simulator and no ground truth: frames go through a perception back end into the robot estimator
(``β_robot``) and the person's sightings into the human-belief inference (``β̂_human``), exactly as in
:func:`~tmm_prob.experiments.run_variants`; what comes out is the two beliefs over time.  The paper
assumes the initial map of objects ``β_initial`` is given: the robot starts from it, and so does the
person unless another initial belief of theirs is given.

>>> from tmm_prob.replay import run_frames          # doctest: +SKIP
>>> result = run_frames(frames, initial, grid)       # frames: e.g. tmm_prob.io.rosbag.read_bag(path)
>>> result.save("runs/bag1")
"""

from __future__ import annotations

import csv
import io
import time
from collections import Counter
from collections.abc import Callable, Iterable
from typing import Any
from dataclasses import dataclass, field
from pathlib import Path

from .belief import BeliefState, save_belief
from .errors import InputTypeError, ValidationError
from .observation import Frame
from .validation import check_positive
from .world.occupancy import OccupancyGrid, save_map

__all__ = ["StreamResult", "run_frames", "STREAM_TRAJECTORIES"]

#: Trajectory modes that need no ground truth.
STREAM_TRAJECTORIES = ("astar", "none")
_COLUMNS = ("t", "n_observations", "n_sightings", "robot_update_ms", "human_update_ms")


@dataclass
class StreamResult:
    """What :func:`run_frames` produced.

    Attributes
    ----------
    config : dict
        What produced it (estimator, perception, trajectory, checkpoint spacing, the source).
    beliefs : dict of str -> BeliefState
        The final ``robot`` and ``human_inferred`` beliefs.
    checkpoints : list of dict
        ``{"t", "robot", "human_inferred"}`` every ``checkpoint_every_s`` seconds of stream time.
    frames : dict of str -> list
        Per frame: ``t``, ``n_observations``, ``n_sightings``, ``robot_update_ms``, ``human_update_ms``.
    stats : dict
        Counters of the perception back end, both estimators and the source (skipped frames and why).
    grid : OccupancyGrid
    """

    config: dict
    beliefs: dict[str, BeliefState]
    checkpoints: list[dict]
    frames: dict[str, list]
    stats: dict = field(default_factory=dict)
    grid: OccupancyGrid | None = None

    def save(self, directory: str | Path, overwrite: bool = False) -> Path:
        """Write ``config.json``, ``frames.csv``, ``stats.json``, ``beliefs/final_{robot,human_inferred}.json``,
        ``beliefs/checkpoint_<k>_{robot,human_inferred}.json`` and the map, all at once (a manifest of kind
        ``stream``; :func:`~tmm_prob.io.atomic_directory`).  ``tmm-prob assist`` reads the folder."""
        from .io import atomic_directory, write_json_atomic

        with atomic_directory(directory, "stream", self.config, overwrite=overwrite) as tmp:
            (tmp / "beliefs").mkdir()
            write_json_atomic(tmp / "config.json", {"format": "tmm_prob.stream", "format_version": 1,
                                                    "config": self.config})
            write_json_atomic(tmp / "stats.json", self.stats)
            buf = io.StringIO()
            w = csv.writer(buf)
            w.writerow(_COLUMNS)
            for row in zip(*(self.frames[c] for c in _COLUMNS)):
                w.writerow(row)
            (tmp / "frames.csv").write_text(buf.getvalue())
            for name, b in self.beliefs.items():
                save_belief(b, tmp / "beliefs" / f"final_{name}.json")
            for k, cp in enumerate(self.checkpoints):
                for name in ("robot", "human_inferred"):
                    save_belief(cp[name], tmp / "beliefs" / f"checkpoint_{k}_{name}.json")
            if self.grid is not None:
                save_map(self.grid, tmp / "map.yaml")
        return Path(directory)


def run_frames(
    frames: Iterable[Frame],
    initial: BeliefState,
    grid: OccupancyGrid,
    *,
    initial_person: BeliefState | None = None,
    estimator: str = "factor_graph",
    perception: str = "ground_truth",
    pose: str | None = None,
    trajectory: str = "astar",
    checkpoint_every_s: float = 5.0,
    seed: int = 0,
    min_pixels: int = 20,
    source: dict | None = None,
    progress: Callable[[Iterable], Iterable] | None = None,
    stats: Counter | None = None,
    learned_models: Any = None,
) -> StreamResult:
    """Run perception, the robot estimator and the human-belief inference over ``frames``.

    Parameters
    ----------
    frames : iterable of Frame
        The robot's frames in time order (e.g. :func:`tmm_prob.io.rosbag.read_bag`).
    initial : BeliefState
        ``β_initial``: the known objects, where the robot starts.
    grid : OccupancyGrid
        The house's occupancy map (a map_server map: :func:`~tmm_prob.world.occupancy.load_map`).
    initial_person : BeliefState, optional
        What the person believes at the start (default: ``initial``).
    estimator : {"factor_graph", "deterministic"}
    perception, pose : str
        Perception back ends for objects and for the person (``pose`` defaults to ``perception``);
        see :func:`~tmm_prob.experiments.make_perception`.
    trajectory : {"astar", "none"}
        The person's path between sightings.
    checkpoint_every_s : float
        Keep both beliefs every this many seconds of stream time (and at the end).
    source : dict, optional
        Where the frames came from, stored in the result's config.
    stats : Counter, optional
        The source's own counters (e.g. the bag reader's skipped frames), merged into the result's.
    learned_models : LearnedModels, optional
        Where the ``learned`` back end's weights are (:class:`~tmm_prob.perception.learned.LearnedModels`;
        None: the default model ids in the Hugging Face cache).
    """
    from .experiments import ESTIMATORS, LEARNED, make_human_pipeline, make_perception, make_robot_estimator

    if not isinstance(initial, BeliefState):
        raise InputTypeError(f"initial must be a BeliefState, got {type(initial).__name__}")
    if initial_person is not None and not isinstance(initial_person, BeliefState):
        raise InputTypeError(f"initial_person must be a BeliefState, got {type(initial_person).__name__}")
    if not isinstance(grid, OccupancyGrid):
        raise InputTypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    if estimator not in ESTIMATORS:
        raise ValidationError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    if trajectory not in STREAM_TRAJECTORIES:
        raise ValidationError(f"trajectory must be one of {STREAM_TRAJECTORIES} (a stream has no true path), "
                              f"got {trajectory!r}")
    check_positive(checkpoint_every_s, "checkpoint_every_s")
    pose = pose or perception
    perceptions = {spec: make_perception(spec, seed, learned_models) for spec in {perception, pose}}
    robot = make_robot_estimator(estimator)
    robot.initialize(initial)
    human = None
    config = {"estimator": estimator, "perception": perception, "pose": pose, "trajectory": trajectory,
              "checkpoint_every_s": float(checkpoint_every_s), "seed": int(seed), "min_pixels": int(min_pixels),
              "source": source or {}}
    if learned_models is not None and LEARNED in (perception, pose):
        config["learned_models"] = learned_models.to_dict()
    out = {c: [] for c in _COLUMNS}
    checkpoints: list[dict] = []
    next_cp = None
    t = None
    wrap = progress or (lambda it: it)
    for frame in wrap(frames):
        if not isinstance(frame, Frame):
            raise InputTypeError(f"frames must yield Frame objects, got {type(frame).__name__}")
        t = float(frame.t)
        if human is None:  # the person model needs the camera: built at the first frame
            human = make_human_pipeline(estimator, robot, grid, trajectory, frame.camera, min_pixels=min_pixels)
            human.initialize(initial_person if initial_person is not None else initial)
            next_cp = t + checkpoint_every_s
        perceived = {spec: p.perceive(frame) for spec, p in perceptions.items()}
        obs, sightings = perceived[perception][0], perceived[pose][1]
        sensor = frame.sensor_view()
        t0 = time.perf_counter()
        result = robot.update(obs, t, sensor)
        t1 = time.perf_counter()
        human.observe_robot(result, sensor)
        for s in sightings:
            human.on_sighting(s)
        t2 = time.perf_counter()
        for c, v in zip(_COLUMNS, (t, len(obs), len(sightings), 1e3 * (t1 - t0), 1e3 * (t2 - t1))):
            out[c].append(v)
        if t + 1e-9 >= next_cp:
            checkpoints.append({"t": t, "robot": robot.belief(), "human_inferred": human.belief()})
            next_cp += checkpoint_every_s
    if human is None:
        raise ValidationError("the stream holds no frames")
    final = {"robot": robot.belief(), "human_inferred": human.belief()}
    if not checkpoints or checkpoints[-1]["t"] != t:
        checkpoints.append({"t": t, **final})
    counters: Counter = Counter(stats or {})
    for name, obj in [*(("perception_" + k.replace(":", "_"), p) for k, p in perceptions.items()),
                      ("robot", robot), ("human", human)]:
        for key, value in dict(getattr(obj, "stats", {}) or {}).items():
            if isinstance(value, (int, float)):
                counters[f"{name}.{key}"] = value
    return StreamResult(config, final, checkpoints, out, {k: v for k, v in counters.items()}, grid)

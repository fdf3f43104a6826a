"""Where the human-belief inference error comes from: a breakdown of SMCC(β̂_human, β_human) per trajectory mode.

Between two sightings the robot does not see the person; both human pipelines
(the probabilistic :class:`HumanBeliefInference` and the deterministic
:class:`DeterministicHumanBelief`) must guess where the person went *and*
where they looked.  The trajectory-mode ablation of
``human_inference_acceptance.py`` shows how much better they do with the
person's true poses (``ground_truth``) than with the shortest path (``astar``),
but not why.  This script separates the two sources of that gap with a fourth
setting, and splits the error itself into what it consists of.

Trajectory settings (one robot :class:`FactorGraphEstimator` feeds every pipeline, as in ``run_seed``):

* ``astar`` — the inferred path between sightings (the default pipeline);
* ``astar_head`` — the same paths, but every sighting's gaze is the person's TRUE head direction (1-sigma
  ``HEAD_GAZE_SIGMA_RAD``) instead of the torso normal the perception measures: what a head-pose
  estimator at the sightings would be worth (both pipelines get it);
* ``positions`` — the person's TRUE positions, the head direction inferred:
  heading = direction of motion of the true body positions (the tangent over
  about 0.5 m of path), kept from the previous heading while the person stands
  still, with the constant uncertainty ``TrajectoryParams().path_heading_sigma_rad``
  (plus ``head_sigma_rad`` in quadrature, as for any inferred heading);
* ``torso`` — the TRUE positions and the TRUE torso (body) direction, with ``TORSO_SIGMA_RAD`` plus
  ``head_sigma_rad`` of uncertainty: everything but where the head turned relative to the body;
* ``ground_truth`` — the true poses: positions and head direction;
* ``none`` — no path: the person is only where they were sighted.

So ``astar → positions`` is what knowing *where the person went* is worth, ``torso → ground_truth`` what
knowing *where the head turned* (relative to the body) adds, and ``astar → astar_head`` how much of that a
head direction measured at the sightings recovers.

The breakdown.  At each evaluation time (every ``--eval-every-s``), per class,
the point belief (``point_belief()`` of the probabilistic pipeline, ``belief()``
of the deterministic one) is Hungarian-matched against the simulator's
``β_human`` (objects of a class are interchangeable slots), exactly as SMCC does;
each matched pair's distance goes to one category:

(a) *believed seen, not seen*: the believed place is within 0.3 m of the
    current true place of a moved object of that class, the person's own place
    for the slot is not (the inference thinks the person saw a move they missed);
(b) *seen, believed unseen*: the converse (the person saw the move, the inference
    thinks they did not);
(c) *placement*: everything else (both or neither at a moved object's new place:
    a wrong slot, a surface offset, ...).

Each part is divided by the number of objects, so (a) + (b) + (c) = SMCC per
object.  At the end of the episode, over the moved objects, it also counts
false "seen" (believed seen, ``p_seen > 0.5``, but the person never saw the object
after its move: the simulator's ``visible_to_person``) and missed (seen but not
believed seen).

Usage::

    python experiments/error_breakdown.py --seeds 0-9 --out results/error_breakdown
    python experiments/error_breakdown.py --quick                      # seed 0, 10 s
    python experiments/error_breakdown.py --readme-block error-breakdown

Writes one JSON per episode under ``--out/rows/`` (resumable: existing ones are
skipped), and ``summary.json``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import logging
import math
import multiprocessing
import os
import shlex
import sys
import tempfile
import time
import traceback
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import human_inference_acceptance as acceptance  # noqa: E402  (adds the repository root to sys.path)
from _readme import README, replace_block  # noqa: E402

from tmm_prob.belief import BeliefState  # noqa: E402
from tmm_prob.estimators.factor_graph import FactorGraphEstimator  # noqa: E402
from tmm_prob.experiments import class_sizes_m, household_places  # noqa: E402
from tmm_prob.human.deterministic import DeterministicHumanBelief  # noqa: E402
from tmm_prob.human.inference import HumanBeliefInference  # noqa: E402
from tmm_prob.human.rendered import RenderedView, RenderedViewParams  # noqa: E402
from tmm_prob.human.trajectory import Trajectory, TrajectoryParams, trajectory_from_poses  # noqa: E402
from tmm_prob.metrics import smcc_per_object  # noqa: E402
from tmm_prob.perception import GroundTruthPerception  # noqa: E402
from tmm_prob.sim.simulator import SimParams, simulate  # noqa: E402
from tmm_prob.world.geometry import yaw_of  # noqa: E402

ROOT = HERE.parent
log = logging.getLogger("error_breakdown")

MODES = ("astar", "astar_head", "positions", "torso", "ground_truth", "none")
PIPELINES = ("prob", "det")
PARTS = ("believed_seen_not_seen", "seen_believed_unseen", "placement")
NEW_PLACE_TOL_M = 0.3
HEADING_WINDOW_M = 0.5
STILL_SPEED_M_S = 0.05
TORSO_SIGMA_RAD = 0.05  # the "torso" setting's heading uncertainty (before head_sigma_rad), radians
HEAD_GAZE_SIGMA_RAD = 0.1  # the "astar_head" sightings' gaze uncertainty, radians


# ----------------------------------------------------------------------------------------------------------------------
# the breakdown


def error_breakdown(believed: BeliefState, person: BeliefState, true_state: BeliefState, moved_ids,
                    tol_m: float = NEW_PLACE_TOL_M) -> dict[str, float]:
    """SMCC(``believed``, ``person``) per object split into (a) believed seen / not seen, (b) seen / believed
    unseen and (c) placement (see the module docstring); the three parts sum to ``total``.

    ``true_state`` gives the current true places of the objects ``moved_ids``; a place is "new" when it lies
    within ``tol_m`` (3-D) of the true place of a moved object of the same class.
    """
    moved_ids = [i for i in moved_ids if i in true_state]
    moved_by_cls: dict[str, list[np.ndarray]] = {}
    for i in moved_ids:
        moved_by_cls.setdefault(true_state[i].cls, []).append(np.asarray(true_state[i].mean, dtype=float))
    parts = dict.fromkeys(PARTS, 0.0)
    gb, gp = believed.by_class(), person.by_class()
    if set(gb) != set(gp) or any(len(gb[c]) != len(gp[c]) for c in gb):
        raise ValueError("believed and person beliefs must have the same objects per class")
    for cls, objs_b in gb.items():
        objs_p = gp[cls]
        pb = np.array([o.mean for o in objs_b], dtype=float)
        pp = np.array([o.mean for o in objs_p], dtype=float)
        cost = np.linalg.norm(pb[:, None, :] - pp[None, :, :], axis=2)
        rows, cols = linear_sum_assignment(cost)
        new = np.array(moved_by_cls.get(cls, np.zeros((0, 3))), dtype=float).reshape(-1, 3)

        def at_new_place(x: np.ndarray) -> bool:
            return bool(len(new) and np.min(np.linalg.norm(new - x, axis=1)) <= tol_m)

        for r, c in zip(rows, cols):
            b_new, p_new = at_new_place(pb[r]), at_new_place(pp[c])
            key = PARTS[0] if b_new and not p_new else PARTS[1] if p_new and not b_new else PARTS[2]
            parts[key] += float(cost[r, c])
    n = max(len(believed), len(person))
    out = {k: v / n for k, v in parts.items()}
    out["total"] = float(sum(out.values()))
    return out


# ----------------------------------------------------------------------------------------------------------------------
# the "positions" trajectory: true positions, head direction from the direction of motion


def motion_headings(times, xy, window_m: float = HEADING_WINDOW_M, still_speed_m_s: float = STILL_SPEED_M_S,
                    initial_heading: float | None = None) -> np.ndarray:
    """Per sample, the yaw of the direction of motion of the floor positions ``xy`` (N, 2).

    While moving (speed above ``still_speed_m_s``), the heading is the direction of the path over ``window_m`` of
    arc length centred on the sample; while standing still it is kept from the previous sample (before the first
    movement: ``initial_heading``, or the first moving heading when None; 0 if the person never moves).
    """
    t = np.asarray(times, dtype=float)
    xy = np.asarray(xy, dtype=float)[:, :2]
    n = len(t)
    if n == 0:
        return np.zeros(0)
    if n == 1:
        return np.array([0.0 if initial_heading is None else float(initial_heading)])
    dt = np.maximum(np.diff(t), 1e-9)
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    v = step / dt
    # a sample moves when it moves towards or away from a neighbour fast enough
    speed = np.maximum(np.r_[v[:1], v], np.r_[v, v[-1:]])
    moving = speed > still_speed_m_s
    cum = np.r_[0.0, np.cumsum(step)]
    lo = np.clip(cum - window_m / 2, 0.0, cum[-1])
    hi = np.clip(cum + window_m / 2, 0.0, cum[-1])
    d = np.stack([np.interp(hi, cum, xy[:, 0]) - np.interp(lo, cum, xy[:, 0]),
                  np.interp(hi, cum, xy[:, 1]) - np.interp(lo, cum, xy[:, 1])], axis=1)
    tangent = np.arctan2(d[:, 1], d[:, 0])
    moving &= np.linalg.norm(d, axis=1) > 1e-6
    if initial_heading is None:
        initial_heading = float(tangent[np.argmax(moving)]) if moving.any() else 0.0
    out = np.empty(n)
    prev = float(initial_heading)
    for k in range(n):
        if moving[k]:
            prev = float(tangent[k])
        out[k] = prev
    return out


def positions_trajectory(times, eyes, headings, t0: float, t1: float,
                         heading_sigma_rad: float | None = None, mode: str = "positions") -> Trajectory | None:
    """The poses in ``(t0, t1]`` (true eye points, inferred ``headings``) as a trajectory of ``mode``.

    The mode is not ``"ground_truth"``, so the pipeline adds ``head_sigma_rad`` to its heading uncertainty.
    """
    times = np.asarray(times, dtype=float)
    sel = (times > t0) & (times <= t1)
    if not sel.any():
        return None
    sigma = TrajectoryParams().path_heading_sigma_rad if heading_sigma_rad is None else float(heading_sigma_rad)
    traj = trajectory_from_poses(times[sel], np.asarray(eyes, dtype=float)[sel],
                                 np.asarray(headings, dtype=float)[sel], heading_sigma_rad=sigma,
                                 t_start=t0 if math.isfinite(t0) else None)
    return replace(traj, mode=mode, heading_sigma=np.full(len(traj), sigma))


def with_true_head(sighting, T_world_head: np.ndarray, sigma_rad: float = HEAD_GAZE_SIGMA_RAD):
    """``sighting`` with its gaze replaced by the floor direction of the true head camera ``T_world_head`` (4, 4)."""
    g = float(yaw_of(T_world_head))
    return replace(sighting, gaze=np.array([math.cos(g), math.sin(g), 0.0]), gaze_sigma_rad=float(sigma_rad))


# ----------------------------------------------------------------------------------------------------------------------
# one episode


def run_episode(household: str, seed: int, duration_s: float, modes: list[str], eval_every_s: float = 1.0,
                rate_hz: float = 10.0) -> dict:
    """Both pipelines in every trajectory setting of ``modes`` on one ParentsAreOut episode."""
    t_start = time.time()
    sim = SimParams()
    ep = simulate("ParentsAreOut", seed=seed, household=household, duration_s=duration_s, rate_hz=rate_hz, params=sim)
    t_sim = time.time() - t_start
    camera = ep.steps[0].person_frame.camera if ep.steps[0].person_frame is not None else ep.steps[0].robot_frame.camera
    sgrid = acceptance.sight_grid(ep.household, ep.grid.resolution)
    ranges = acceptance.class_ranges(camera, sim.min_object_pixels)
    ids = ep.object_ids
    moved_true = {i for i, m in zip(ids, ep.moved_mask()) if m}
    saw_after_move = {i: False for i in moved_true}
    for st in ep.steps:
        for i in st.visible_to_person & moved_true:
            saw_after_move[i] = True
    # the "positions" setting: true eye points, heading from the body's direction of motion over the whole episode
    step_t = np.array([st.t for st in ep.steps])
    step_eyes = np.array([st.person_T_world_cam[:3, 3] for st in ep.steps])
    step_headings = motion_headings(step_t, np.array([[st.person_pose.x, st.person_pose.y] for st in ep.steps]))
    step_torso = np.array([st.person_pose.yaw for st in ep.steps])

    robot = FactorGraphEstimator()
    robot.initialize(ep.initial_robot_belief)
    perception = GroundTruthPerception()
    view = RenderedView(ep.household.static_mesh(), camera, class_sizes_m(),
                        RenderedViewParams(min_pixels=sim.min_object_pixels))
    places = household_places(ep.household)
    pipes = {}
    for mode in modes:
        given = mode in ("positions", "torso")  # poses passed in, as for ground_truth
        params = acceptance.person_params(camera, sim, "ground_truth" if given else
                                          "astar" if mode == "astar_head" else mode)
        pipes[(mode, "prob")] = HumanBeliefInference(robot, ep.grid, params, sight_grid=sgrid, class_range_m=ranges,
                                                     class_size_m=class_sizes_m(), rendered_view=view, places=places)
        pipes[(mode, "det")] = DeterministicHumanBelief(robot, ep.grid, params, sight_grid=sgrid, class_range_m=ranges)
    for p in pipes.values():
        p.initialize(ep.initial_person_belief)
    curves = {k: {part: [] for part in (*PARTS, "total", "smcc")} for k in pipes}
    last_sighting_t = -math.inf
    next_eval = eval_every_s
    n_sightings = 0
    t_pipe = time.time()
    for st in ep.steps:
        obs, sightings = perception.perceive(st.robot_frame)
        sensor = st.robot_frame.sensor_view()
        result = robot.update(obs, st.t, sensor)
        for p in pipes.values():
            p.observe_robot(result, sensor)
        for s in sightings:
            n_sightings += 1
            poses = {}
            if "ground_truth" in modes:
                poses["ground_truth"] = acceptance._poses_between(ep.steps, last_sighting_t, s.t)
            if "positions" in modes:
                poses["positions"] = positions_trajectory(step_t, step_eyes, step_headings, last_sighting_t, s.t)
            if "torso" in modes:
                poses["torso"] = positions_trajectory(step_t, step_eyes, step_torso, last_sighting_t, s.t,
                                                      TORSO_SIGMA_RAD, mode="torso")
            s_head = with_true_head(s, st.person_T_world_cam) if "astar_head" in modes else None
            for (mode, _), p in pipes.items():
                p.on_sighting(s_head if mode == "astar_head" else s, poses.get(mode))
            last_sighting_t = max(last_sighting_t, s.t)
        if st.t + 1e-9 >= next_eval:
            next_eval += eval_every_s
            for (mode, pipe), p in pipes.items():
                b = p.point_belief() if pipe == "prob" else p.belief()
                parts = error_breakdown(b, st.person_belief, st.true_state, moved_true)
                for k, v in parts.items():
                    curves[(mode, pipe)][k].append(v)
                curves[(mode, pipe)]["smcc"].append(smcc_per_object(b, st.person_belief))
    t_pipe = time.time() - t_pipe
    rows = []
    for (mode, pipe), p in pipes.items():
        c = curves[(mode, pipe)]
        p_seen = p.p_seen()
        believed = {i: p_seen[i] > 0.5 for i in moved_true}
        rows.append({
            "household": household, "seed": seed, "mode": mode, "pipeline": pipe,
            **{k: float(np.mean(c[k])) if c[k] else float("nan") for k in (*PARTS, "total")},
            "smcc_check": float(np.mean(c["smcc"])) if c["smcc"] else float("nan"),
            "final": {k: c[k][-1] if c[k] else float("nan") for k in (*PARTS, "total")},
            "n_eval": len(c["total"]),
            "n_moved": len(moved_true),
            "n_seen_by_person": int(sum(saw_after_move.values())),
            "n_believed_seen": int(sum(believed.values())),
            "false_seen": int(sum(believed[i] and not saw_after_move[i] for i in moved_true)),
            "missed": int(sum(saw_after_move[i] and not believed[i] for i in moved_true)),
        })
        log.info("%s seed %d %-12s %s: SMCC %.3f = %.3f + %.3f + %.3f | false seen %d, missed %d", household, seed,
                 mode, pipe, rows[-1]["total"], *(rows[-1][k] for k in PARTS), rows[-1]["false_seen"],
                 rows[-1]["missed"])
    return {"household": household, "seed": seed, "duration_s": duration_s, "eval_every_s": eval_every_s,
            "modes": list(modes), "n_sightings": n_sightings, "sim_s": t_sim, "pipeline_s": t_pipe, "rows": rows}


# ----------------------------------------------------------------------------------------------------------------------
# files


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _nan_to_none(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    return x


def write_json_atomic(path: Path, obj, **kw) -> None:
    """Write ``obj`` as JSON to a temporary file next to ``path``, then ``os.replace`` it onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(_nan_to_none(obj), fh, default=_jsonable, **kw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def rows_path(out: Path, household: str, seed: int) -> Path:
    name = Path(household).stem if household.endswith(".json") else household
    safe = "".join(ch if ch.isalnum() or ch in "_.-" else "_" for ch in name)
    return Path(out) / "rows" / f"{safe}_seed{seed}.json"


def _done(path: Path, duration_s: float, modes: list[str]) -> bool:
    """Whether ``path`` holds an episode of this duration with every mode of ``modes``."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return doc.get("duration_s") == duration_s and set(modes) <= set(doc.get("modes", []))


def run_job(household: str, seed: int, out: str, duration_s: float, modes: list[str], eval_every_s: float) -> str:
    """One episode, written to ``out/rows/``; ``"skipped"`` when that file already holds it (picklable for the pool)."""
    path = rows_path(Path(out), household, seed)
    if _done(path, duration_s, modes):
        return "skipped"
    logging.getLogger("tmm_prob").setLevel(logging.ERROR)
    doc = run_episode(household, seed, duration_s, list(modes), eval_every_s)
    write_json_atomic(path, doc, indent=1)
    return "done"


def sweep(households: list[str], seeds: list[int], out: Path, duration_s: float, modes: list[str],
          eval_every_s: float, jobs: int = 1) -> dict[tuple[str, int], str]:
    """Every (household, seed) episode not yet under ``out/rows``; returns each one's status."""
    (Path(out) / "rows").mkdir(parents=True, exist_ok=True)
    todo = [(h, s) for s in seeds for h in households]
    status: dict[tuple[str, int], str] = {}
    args = (str(out), duration_s, list(modes), eval_every_s)
    if jobs <= 1 or len(todo) <= 1:
        for h, s in todo:
            try:
                status[(h, s)] = run_job(h, s, *args)
            except Exception:  # noqa: BLE001 - one failed episode must not lose the others
                log.error("%s seed %d failed:\n%s", h, s, traceback.format_exc())
                status[(h, s)] = "failed"
            log.info("%s seed %d: %s", h, s, status[(h, s)])
        return status
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {pool.submit(run_job, h, s, *args): (h, s) for h, s in todo}
        for fut in cf.as_completed(futures):
            h, s = futures[fut]
            try:
                status[(h, s)] = fut.result()
            except Exception:  # noqa: BLE001
                log.error("%s seed %d failed:\n%s", h, s, traceback.format_exc())
                status[(h, s)] = "failed"
            log.info("%s seed %d: %s", h, s, status[(h, s)])
    return status


# ----------------------------------------------------------------------------------------------------------------------
# summary


def summarise(rows: list[dict]) -> dict:
    """Per mode and pipeline: the mean over episodes of each part, the total and the end-of-episode counts."""
    out: dict = {}
    for mode in dict.fromkeys(r["mode"] for r in rows):
        out[mode] = {}
        for pipe in PIPELINES:
            rs = [r for r in rows if r["mode"] == mode and r["pipeline"] == pipe]
            if not rs:
                continue
            out[mode][pipe] = {
                "n_episodes": len(rs),
                **{k: float(np.mean([r[k] for r in rs])) for k in ("total", *PARTS)},
                **{f"final_{k}": float(np.mean([r["final"][k] for r in rs])) for k in ("total", *PARTS)},
                **{k: float(np.mean([r[k] for r in rs]))
                   for k in ("false_seen", "missed", "n_believed_seen", "n_seen_by_person", "n_moved")},
            }
    return out


def markdown(summary: dict, command: str, config: dict) -> str:
    lines = ["| mode | pipeline | SMCC (m/object) | believed seen, not seen | seen, believed unseen | placement "
             "| false \"seen\" | missed |",
             "|---|---|---|---|---|---|---|---|"]
    for mode, by_pipe in summary.items():
        for pipe, s in by_pipe.items():
            lines.append(f"| {mode} | {pipe} | {s['total']:.3f} | {s['believed_seen_not_seen']:.3f} "
                         f"| {s['seen_believed_unseen']:.3f} | {s['placement']:.3f} "
                         f"| {s['false_seen']:.1f} | {s['missed']:.1f} |")
    any_s = next((s for by in summary.values() for s in by.values()), None)
    n_ep = any_s["n_episodes"] if any_s else 0
    moved = f"{any_s['n_moved']:.1f} moved objects per episode, {any_s['n_seen_by_person']:.1f} of them seen by " \
            f"the person after the move" if any_s else ""
    lines += ["",
              f"ParentsAreOut, {n_ep} episode(s) of {config['duration_s']:g} s (households "
              f"{', '.join(config['households'])}; seeds {config['seeds_text']}), ground-truth perception.  "
              f"SMCC(β̂_human, β_human) per object, averaged over the evaluation times (every "
              f"{config['eval_every_s']:g} s), = the three parts; counts at the end, per episode ({moved}).  "
              f"`prob`: the point belief of the probabilistic inference, `det`: the deterministic baseline.",
              "",
              f"Generated by `{command}`."]
    return "\n".join(lines)


def load_rows(out: Path, jobs: list[tuple[str, int]], modes: list[str]) -> list[dict]:
    rows = []
    for h, s in jobs:
        path = rows_path(out, h, s)
        if path.exists():
            rows.extend(r for r in json.loads(path.read_text())["rows"] if r["mode"] in modes)
    order = {m: k for k, m in enumerate(modes)}
    return sorted(rows, key=lambda r: (order[r["mode"]], PIPELINES.index(r["pipeline"])))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9", help="e.g. 0-9 or 1,4,7 or 0-3,8")
    parser.add_argument("--households", default="default", help="comma-separated built-in names or JSON paths")
    parser.add_argument("--modes", default=",".join(MODES), help="comma-separated: " + ",".join(MODES))
    parser.add_argument("--duration", type=float, default=60.0, help="episode length, seconds")
    parser.add_argument("--eval-every-s", type=float, default=1.0)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "error_breakdown")
    parser.add_argument("--quick", action="store_true", help="seed 0, 10 s, the default household")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (spawned)")
    parser.add_argument("--readme-block", default=None, metavar="NAME",
                        help="write the Markdown table between <!-- NAME:start --> and <!-- NAME:end --> in README.md")
    parser.add_argument("--readme", type=Path, default=README, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("tmm_prob").setLevel(logging.ERROR)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad:
        parser.error(f"unknown mode(s) {bad}; choose from {list(MODES)}")
    if args.quick:
        households, seeds, seeds_text, duration = ["default"], [0], "0", 10.0
    else:
        households = [h.strip() for h in args.households.split(",") if h.strip()]
        seeds, seeds_text, duration = acceptance._seeds(args.seeds), args.seeds, args.duration
    status = sweep(households, seeds, args.out, duration, modes, args.eval_every_s, jobs=args.jobs)
    jobs = [(h, s) for s in seeds for h in households]
    rows = load_rows(args.out, jobs, modes)
    failed = sorted(j for j, v in status.items() if v == "failed")
    command = ("python experiments/error_breakdown.py " + shlex.join(sys.argv[1:] if argv is None else argv)).strip()
    config = {"seeds": seeds, "seeds_text": seeds_text, "households": households, "modes": modes,
              "duration_s": duration, "eval_every_s": args.eval_every_s, "scenario": "ParentsAreOut",
              "perception": "ground_truth", "new_place_tol_m": NEW_PLACE_TOL_M,
              "heading_window_m": HEADING_WINDOW_M, "still_speed_m_s": STILL_SPEED_M_S,
              "positions_heading_sigma_rad": TrajectoryParams().path_heading_sigma_rad,
              "torso_sigma_rad": TORSO_SIGMA_RAD, "head_gaze_sigma_rad": HEAD_GAZE_SIGMA_RAD,
              "status": {k: sum(v == k for v in status.values()) for k in ("done", "skipped", "failed")},
              "failed": [list(j) for j in failed], "command": command}
    if not rows:
        print(f"no episode finished under {args.out / 'rows'}", file=sys.stderr)
        return 1
    summary = summarise(rows)
    table = markdown(summary, command, config)
    write_json_atomic(args.out / "summary.json", {"config": config, "summary": summary, "markdown": table}, indent=1)
    print(table)
    if args.readme_block:
        if args.readme.exists() and replace_block(args.readme_block, table, readme=args.readme):
            print(f"wrote the {args.readme_block!r} block of {args.readme}")
        else:
            print(f"warning: no <!-- {args.readme_block}:start --> / <!-- {args.readme_block}:end --> markers in "
                  f"{args.readme}; README unchanged", file=sys.stderr)
    print(f"wrote {args.out / 'summary.json'}")
    return 0 if not failed else 2


if __name__ == "__main__":
    raise SystemExit(main())

"""Acceptance of the human-belief inference (issue 6) on simulated ParentsAreOut episodes.

Per seed: simulate, run ground-truth perception on the robot's frames, feed
ONE robot :class:`FactorGraphEstimator`, and feed the same robot belief and
the same person sightings to both human pipelines — the probabilistic
:class:`HumanBeliefInference` and the deterministic baseline
:class:`DeterministicHumanBelief` (binary cone + ray cast + Algorithm 1).
Scored against the simulator's ground truth:

1. ``SMCC(β̂_human, β_human)`` per object, averaged over the evaluation
   times (every ``--eval-every-s``) and at the end;
2. the Brier score of ``p_seen`` (probabilistic) and of the binary "was in
   view" (deterministic) against "the person saw the object after it moved"
   (the simulator's ``visible_to_person``), over the moved objects at the end;
3. coverage: the fraction of objects whose ``β_human`` position lies in the
   95 % region of β̂_human (the whole mixture), at the end and averaged;

plus the SMCC β̂_human predicts for its own point estimate (:func:`~tmm_prob.metrics.predicted_smcc`:
set-level calibration, to compare with the realised point SMCC), expected SMCC, ``SMCC(β_human, β_true)`` and
``SMCC(β_robot, β_true)``.
``--modes`` adds the trajectory-mode ablation (astar / ground_truth / none).

Usage::

    python experiments/human_inference_acceptance.py --seeds 0-9 --out results/human_inference
    python experiments/human_inference_acceptance.py --quick    # one short seed

Writes ``per_seed.csv``, ``summary.json`` (with the configuration) under ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tmm_prob.estimators.factor_graph import FactorGraphEstimator  # noqa: E402
from tmm_prob.experiments import class_sizes_m, household_places, person_model  # noqa: E402
from tmm_prob.human.deterministic import DeterministicHumanBelief  # noqa: E402
from tmm_prob.human.inference import HumanBeliefInference, HumanInferenceParams  # noqa: E402
from tmm_prob.human.rendered import RenderedView, RenderedViewParams  # noqa: E402
from tmm_prob.human.trajectory import trajectory_from_poses  # noqa: E402
from tmm_prob.metrics import coverage, expected_smcc, predicted_smcc, smcc_per_object  # noqa: E402
from tmm_prob.perception import GroundTruthPerception  # noqa: E402
from tmm_prob.sim.simulator import SimParams, simulate  # noqa: E402
from tmm_prob.world.geometry import yaw_of  # noqa: E402
from tmm_prob.world.occupancy import OccupancyGrid  # noqa: E402

log = logging.getLogger("human_inference_acceptance")


def sight_grid(household, resolution: float, tall_m: float = 1.5) -> OccupancyGrid:
    """Walls and the furniture at least ``tall_m`` high (low furniture blocks walking, not sight)."""
    return household.occupancy_grid(resolution, min_height_m=tall_m)


def class_ranges(camera, min_pixels: int) -> dict[str, float]:
    """Per class, the distance at which an object still covers ``min_pixels`` of the person's camera, metres."""
    return person_model(camera, min_pixels)[1]


def person_params(camera, sim: SimParams, mode: str) -> HumanInferenceParams:
    """The human-inference parameters matched to the simulated person's head camera (the experiments' person model)."""
    return person_model(camera, sim.min_object_pixels, mode)[0]


def _poses_between(steps, t0: float, t1: float):
    sel = [s for s in steps if t0 < s.t <= t1]
    if not sel:
        return None
    T = [s.person_T_world_cam for s in sel]
    return trajectory_from_poses([s.t for s in sel], [x[:3, 3] for x in T], [yaw_of(x) for x in T],
                                 t_start=t0 if math.isfinite(t0) else None)


def brier(p: dict[str, float], truth: dict[str, bool]) -> float:
    ids = sorted(truth)
    return float(np.mean([(p[i] - float(truth[i])) ** 2 for i in ids])) if ids else float("nan")


def run_seed(seed: int, duration_s: float, modes: list[str], eval_every_s: float, rate_hz: float = 10.0,
             overrides: dict | None = None, cone_only: bool = False, household: str = "default") -> list[dict]:
    """All pipelines on one episode; one result row per trajectory mode.

    ``overrides`` replaces fields of the probabilistic pipeline's :class:`HumanInferenceParams`
    (e.g. ``{"gaze_hypotheses": 0}``); the deterministic baseline ignores them.  The probabilistic
    pipeline renders the person's view from the house mesh under each gaze hypothesis
    (:class:`~tmm_prob.human.rendered.RenderedView`); ``cone_only`` gives it the baseline's cone instead.
    """
    t_start = time.time()
    sim = SimParams()
    ep = simulate("ParentsAreOut", seed=seed, household=household, duration_s=duration_s, rate_hz=rate_hz, params=sim)
    t_sim = time.time() - t_start
    camera = ep.steps[0].person_frame.camera if ep.steps[0].person_frame is not None else ep.steps[0].robot_frame.camera
    sgrid = sight_grid(ep.household, ep.grid.resolution)
    ranges = class_ranges(camera, sim.min_object_pixels)
    ids = ep.object_ids
    moved_true = {i for i, m in zip(ids, ep.moved_mask()) if m}
    saw_after_move = {i: False for i in moved_true}
    for st in ep.steps:
        for i in st.visible_to_person & moved_true:
            saw_after_move[i] = True

    robot = FactorGraphEstimator()
    robot.initialize(ep.initial_robot_belief)
    perception = GroundTruthPerception()
    view = None if cone_only else RenderedView(ep.household.static_mesh(), camera, class_sizes_m(),
                                               RenderedViewParams(min_pixels=sim.min_object_pixels))
    pipes = {}
    for mode in modes:
        params = person_params(camera, sim, mode)
        prob_params = replace(params, **(overrides or {}))
        pipes[(mode, "prob")] = HumanBeliefInference(robot, ep.grid, prob_params, sight_grid=sgrid,
                                                     class_range_m=ranges, class_size_m=class_sizes_m(),
                                                     rendered_view=view, places=household_places(ep.household))
        pipes[(mode, "det")] = DeterministicHumanBelief(robot, ep.grid, params, sight_grid=sgrid,
                                                        class_range_m=ranges)
    for p in pipes.values():
        p.initialize(ep.initial_person_belief)
    curves = {k: [] for k in pipes}
    point_curves = {k: [] for k in pipes if k[1] == "prob"}
    predicted = {k: [] for k in pipes if k[1] == "prob"}
    robot_err, person_err, no_update, cover_t = [], [], [], {k: [] for k in pipes if k[1] == "prob"}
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
            poses = _poses_between(ep.steps, last_sighting_t, s.t) if "ground_truth" in modes else None
            for (mode, _), p in pipes.items():
                p.on_sighting(s, poses if mode == "ground_truth" else None)
            last_sighting_t = max(last_sighting_t, s.t)
        if st.t + 1e-9 >= next_eval:
            next_eval += eval_every_s
            for k, p in pipes.items():
                b = p.belief()
                curves[k].append(smcc_per_object(b, st.person_belief))
                if k in cover_t:
                    cover_t[k].append(coverage(b, st.person_belief, match="class", rng=np.random.default_rng(seed)))
                    point_curves[k].append(smcc_per_object(p.point_belief(), st.person_belief))
                    predicted[k].append(predicted_smcc(b, n_samples=64, rng=np.random.default_rng(seed))[0])
            no_update.append(smcc_per_object(ep.initial_person_belief, st.person_belief))
            robot_err.append(smcc_per_object(robot.belief(), st.true_state))
            person_err.append(smcc_per_object(st.person_belief, st.true_state))
    t_pipe = time.time() - t_pipe
    final = ep.steps[-1]
    rows = []
    for mode in modes:
        prob, det = pipes[(mode, "prob")], pipes[(mode, "det")]
        bp, bd = prob.belief(), det.belief()
        e_mean, e_std = expected_smcc(bp, final.person_belief, n_samples=100, rng=np.random.default_rng(seed))
        pr_mean, pr_std = predicted_smcc(bp, n_samples=200, rng=np.random.default_rng(seed))
        rows.append({
            "seed": seed,
            "household": household,
            "mode": mode,
            "duration_s": duration_s,
            "n_objects": len(ids),
            "n_moved": len(moved_true),
            "n_moved_seen_by_person": int(sum(saw_after_move.values())),
            "n_sightings": n_sightings,
            "smcc_prob_mean": float(np.mean(point_curves[(mode, "prob")])),
            "smcc_prob_by_object_mean": float(np.mean(curves[(mode, "prob")])),
            "smcc_prob_by_object_final": smcc_per_object(bp, final.person_belief),
            "smcc_det_mean": float(np.mean(curves[(mode, "det")])),
            "smcc_prob_final": smcc_per_object(prob.point_belief(), final.person_belief),
            "smcc_det_final": smcc_per_object(bd, final.person_belief),
            "expected_smcc_prob_final": e_mean,
            "expected_smcc_prob_final_std": e_std,
            "predicted_smcc_prob_final": pr_mean,
            "predicted_smcc_prob_final_std": pr_std,
            "predicted_smcc_prob_mean": float(np.mean(predicted[(mode, "prob")])),
            "brier_prob": brier(prob.p_seen(), saw_after_move),
            "brier_det": brier(det.p_seen(), saw_after_move),
            "coverage95_final": coverage(bp, final.person_belief, match="class", rng=np.random.default_rng(seed)),
            "coverage95_mean": float(np.nanmean(cover_t[(mode, "prob")])),
            "smcc_no_update_mean": float(np.mean(no_update)),
            "smcc_person_vs_true_mean": float(np.mean(person_err)),
            "smcc_robot_vs_true_mean": float(np.mean(robot_err)),
            "track_stats": dict(prob.track.stats),
            "planner_stats": dict(prob.planner.stats),
            "pipeline_stats": dict(prob.stats),
            "sim_s": t_sim,
            "pipeline_s": t_pipe,
        })
        log.info("seed %d %s: SMCC prob %.3f det %.3f | Brier prob %.3f det %.3f | coverage %.2f", seed, mode,
                 rows[-1]["smcc_prob_mean"], rows[-1]["smcc_det_mean"], rows[-1]["brier_prob"],
                 rows[-1]["brier_det"], rows[-1]["coverage95_final"])
    return rows


def summarise(rows: list[dict]) -> dict:
    out = {}
    for mode in dict.fromkeys(r["mode"] for r in rows):
        rs = [r for r in rows if r["mode"] == mode]
        prob = float(np.mean([r["smcc_prob_mean"] for r in rs]))
        det = float(np.mean([r["smcc_det_mean"] for r in rs]))
        out[mode] = {
            "n_seeds": len(rs),
            "smcc_prob_by_object_mean": float(np.mean([r["smcc_prob_by_object_mean"] for r in rs])),
            "smcc_prob_mean": prob,
            "smcc_det_mean": det,
            "smcc_ratio_prob_over_det": prob / det if det > 0 else float("nan"),
            "acceptance_1_smcc_ratio_le_0.85": bool(prob <= 0.85 * det),
            "brier_prob": float(np.mean([r["brier_prob"] for r in rs])),
            "brier_det": float(np.mean([r["brier_det"] for r in rs])),
            "acceptance_2_brier_lower": bool(np.mean([r["brier_prob"] for r in rs])
                                             < np.mean([r["brier_det"] for r in rs])),
            "coverage95_final": float(np.mean([r["coverage95_final"] for r in rs])),
            "coverage95_mean": float(np.mean([r["coverage95_mean"] for r in rs])),
            "acceptance_3_coverage_in_[0.85,0.99]": bool(0.85 <= np.mean([r["coverage95_final"] for r in rs]) <= 0.99),
            "smcc_no_update_mean": float(np.mean([r["smcc_no_update_mean"] for r in rs])),
            "smcc_person_vs_true_mean": float(np.mean([r["smcc_person_vs_true_mean"] for r in rs])),
            "smcc_robot_vs_true_mean": float(np.mean([r["smcc_robot_vs_true_mean"] for r in rs])),
        }
    return out


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9", help="e.g. 0-9 or 1,4,7")
    parser.add_argument("--duration", type=float, default=60.0, help="episode length, seconds")
    parser.add_argument("--modes", default="astar", help="comma-separated: astar,ground_truth,none")
    parser.add_argument("--eval-every-s", type=float, default=1.0)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "human_inference")
    parser.add_argument("--quick", action="store_true", help="one seed, 12 s")
    parser.add_argument("--gaze-hypotheses", type=int, default=None,
                        help="override HumanInferenceParams.gaze_hypotheses of the probabilistic pipeline "
                             "(0: every path sample an independent chance)")
    parser.add_argument("--cone", action="store_true",
                        help="the probabilistic pipeline's gaze hypotheses use the baseline's cone instead of the "
                             "view rendered from the house mesh")
    parser.add_argument("--household", default="default", help="built-in household name or JSON path")
    parser.add_argument("--no-prism", action="store_true",
                        help="the probabilistic pipeline follows the shortest path only (HumanInferenceParams.prism=None)")
    parser.add_argument("--no-surface", action="store_true",
                        help="the probabilistic pipeline places what the person sees at the object's centre "
                             "(HumanInferenceParams.perceived_surface=False), as the baseline does")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for name in ("tmm_prob",):
        logging.getLogger(name).setLevel(logging.ERROR)
    seeds = [0] if args.quick else _seeds(args.seeds)
    duration = 12.0 if args.quick else args.duration
    modes = args.modes.split(",")
    overrides = {} if args.gaze_hypotheses is None else {"gaze_hypotheses": args.gaze_hypotheses}
    if args.no_surface:
        overrides["perceived_surface"] = False
    if args.no_prism:
        overrides["prism"] = None
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in seeds:
        rows.extend(run_seed(seed, duration, modes, args.eval_every_s, overrides=overrides, cone_only=args.cone,
                             household=args.household))
        _write(args.out, rows, seeds, duration, modes, overrides, args.cone)
    summary = _write(args.out, rows, seeds, duration, modes, overrides, args.cone)
    for mode, s in summary["summary"].items():
        print(f"[{mode}] SMCC prob {s['smcc_prob_mean']:.3f} vs det {s['smcc_det_mean']:.3f} m/object "
              f"(ratio {s['smcc_ratio_prob_over_det']:.3f}); Brier {s['brier_prob']:.3f} vs {s['brier_det']:.3f}; "
              f"coverage95 {s['coverage95_final']:.3f}")
    print(f"wrote {args.out}")
    return 0


def _write(out: Path, rows: list[dict], seeds, duration, modes, overrides: dict | None = None,
           cone_only: bool = False) -> dict:
    flat_keys = [k for k in rows[0] if not isinstance(rows[0][k], dict)]
    with open(out / "per_seed.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=flat_keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in flat_keys})
    summary = {
        "config": {"seeds": seeds, "duration_s": duration, "modes": modes, "scenario": "ParentsAreOut",
                   "perception": "ground_truth", "view": "cone" if cone_only else "rendered",
                   "params": asdict(replace(HumanInferenceParams(), **(overrides or {})))},
        "summary": summarise(rows),
        "per_seed": rows,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary


if __name__ == "__main__":
    raise SystemExit(main())

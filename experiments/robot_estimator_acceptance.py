"""Acceptance of the robot estimator (issue 5) on simulated episodes: calibration, accuracy, static floor.

Per seed: simulate the scenario, run the perception back end once on the
robot's frames, and feed the *identical* observations to the
:class:`FactorGraphEstimator` (with the frame's :class:`SensorView` for
negative information) and to the deterministic baseline (Algorithm 1).
Scored against the simulator's ground truth ``β_true`` at the end:

* ``SMCC(β_robot, β_true)`` per object, both estimators (acceptance 4, with
  ``--perception paper_like``);
* calibration: the fraction of *tracked* objects whose true position lies
  inside their 95 % ellipse (acceptance 3, ParentsAreOut), plus NEES;
* for ``StaticWalkthrough``: the largest rise of SMCC above its initial value
  over the episode (acceptance 1);
* the estimator's counters (matches, relocations, missing, false positives).

Usage::

    python experiments/robot_estimator_acceptance.py --seeds 0-9 --perception ground_truth
    python experiments/robot_estimator_acceptance.py --seeds 0-9 --perception paper_like
    python experiments/robot_estimator_acceptance.py --scenario StaticWalkthrough --seeds 0-4
    python experiments/robot_estimator_acceptance.py --quick

Writes ``per_seed.csv`` and ``summary.json`` (with the configuration) under ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tmm_prob.estimators import DeterministicEstimator  # noqa: E402
from tmm_prob.estimators.factor_graph import FactorGraphEstimator, FactorGraphParams  # noqa: E402
from tmm_prob.metrics import coverage, nees, smcc_per_object  # noqa: E402
from tmm_prob.perception.noise_model import PRESETS  # noqa: E402

logger = logging.getLogger("robot_estimator_acceptance")


def parse_seeds(text: str) -> list[int]:
    """``"0-9"`` or ``"0,3,5"`` -> list of ints."""
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def make_perception(name: str, seed: int):
    from tmm_prob.perception import GroundTruthPerception, NoiseModelPerception

    if name == "ground_truth":
        return GroundTruthPerception()
    return NoiseModelPerception(name, rng=np.random.default_rng(1000 + seed))


def perturbed_initial(belief, sigma_m: float, rng: np.random.Generator):
    """β_initial with an honest covariance: each mean perturbed by N(0, sigma² I), cov = sigma² I (0: unchanged)."""
    from tmm_prob.belief import BeliefState, ObjectBelief

    if sigma_m <= 0:
        return belief
    return BeliefState(
        (ObjectBelief(o.id, o.cls, o.mean + rng.normal(0.0, sigma_m, 3), np.eye(3) * sigma_m**2) for o in belief.objects()),
        t=belief.t,
    )


def run_seed(scenario: str, seed: int, perception: str, duration_s: float | None, params: FactorGraphParams,
             initial_sigma_m: float = 0.05, eval_every_s: float = 2.0) -> dict:
    """Simulate one episode and score both estimators on identical observations."""
    from tmm_prob.sim import iter_episode

    t0 = time.time()
    stream = iter_episode(scenario, seed=seed, duration_s=duration_s)
    per = make_perception(perception, seed)
    init = perturbed_initial(stream.initial_robot_belief, initial_sigma_m, np.random.default_rng(2000 + seed))
    fg = FactorGraphEstimator(params)
    det = DeterministicEstimator()
    fg.initialize(init)
    det.initialize(init)
    truth = None
    rise_fg = rise_det = 0.0
    s0_fg = s0_det = None
    next_eval = 0.0
    update_s = 0.0
    for step in stream:
        frame = step.robot_frame
        obs, _ = per.perceive(frame)
        sv = frame.sensor_view()
        t1 = time.perf_counter()
        fg.update(obs, step.t, sv)
        update_s += time.perf_counter() - t1
        det.update(obs, step.t)
        truth = step.true_state
        if step.t >= next_eval:
            next_eval += eval_every_s
            a, b = smcc_per_object(fg.belief(), truth), smcc_per_object(det.belief(), truth)
            if s0_fg is None:
                s0_fg, s0_det = a, b
            rise_fg, rise_det = max(rise_fg, a - s0_fg), max(rise_det, b - s0_det)
    bf, bd = fg.belief(), det.belief()
    moved = [e.object_id for e in stream.events]
    n_frames = fg.stats["frames"]
    tracked = [o for o in bf.objects() if o.status == "tracked"]
    seen = [o for o in tracked if o.n_obs > 0]
    return {
        "scenario": scenario,
        "seed": seed,
        "perception": perception,
        "objects": len(bf),
        "moved": len(set(moved)),
        "smcc_fg": smcc_per_object(bf, truth),
        "smcc_det": smcc_per_object(bd, truth),
        "smcc_initial": smcc_per_object(init, truth),
        "max_rise_fg": rise_fg,
        "max_rise_det": rise_det,
        "coverage95_tracked": coverage(bf, truth, 0.95, statuses=("tracked",)),
        "n_tracked": len(tracked),
        "coverage95_all": coverage(bf, truth, 0.95),
        "n_tracked_observed": len(seen),
        "coverage95_tracked_observed": coverage(type(bf)(seen), truth, 0.95) if seen else float("nan"),
        "nees_tracked": nees(type(bf)(tracked), truth) if tracked else float("nan"),
        "missing": len(bf) - len(tracked),
        "relocations": fg.stats["relocations"],
        "matches": fg.stats["matches"],
        "false_positives": fg.stats["false_positives"],
        "frames": n_frames,
        "fg_update_ms_mean": 1e3 * update_s / max(n_frames, 1),
        "wall_s": time.time() - t0,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="ParentsAreOut", choices=["ParentsAreOut", "StaticWalkthrough", "CleanUp"])
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--perception", default="ground_truth", choices=["ground_truth", *PRESETS])
    parser.add_argument("--duration-s", type=float, default=None)
    parser.add_argument("--initial-sigma-m", type=float, default=0.05,
                        help="perturb β_initial by N(0, sigma²) and state that covariance (0: the exact initial map)")
    parser.add_argument("--quick", action="store_true", help="one seed, 8 s")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "robot_estimator")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    seeds = [0] if args.quick else parse_seeds(args.seeds)
    duration = 8.0 if args.quick else args.duration_s
    params = FactorGraphParams()
    rows = []
    for seed in seeds:
        row = run_seed(args.scenario, seed, args.perception, duration, params, args.initial_sigma_m)
        logger.info(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}))
        rows.append(row)
    num = lambda k: float(np.nanmean([r[k] for r in rows]))  # noqa: E731
    n_tracked = sum(r["n_tracked"] for r in rows)
    pooled = sum(r["coverage95_tracked"] * r["n_tracked"] for r in rows if r["n_tracked"]) / max(n_tracked, 1)
    summary = {
        "config": {"scenario": args.scenario, "seeds": seeds, "perception": args.perception, "duration_s": duration,
                   "initial_sigma_m": args.initial_sigma_m, "params": asdict(params)},
        "mean_smcc_fg": num("smcc_fg"),
        "mean_smcc_det": num("smcc_det"),
        "pooled_coverage95_tracked": pooled,
        "mean_coverage95_tracked": num("coverage95_tracked"),
        "pooled_coverage95_tracked_observed": sum(
            r["coverage95_tracked_observed"] * r["n_tracked_observed"] for r in rows if r["n_tracked_observed"]
        ) / max(sum(r["n_tracked_observed"] for r in rows), 1),
        "max_rise_fg": max(r["max_rise_fg"] for r in rows),
        "max_rise_det": max(r["max_rise_det"] for r in rows),
        "mean_nees_tracked": num("nees_tracked"),
    }
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}, indent=1))
    args.out.mkdir(parents=True, exist_ok=True)
    tag = f"{args.scenario}_{args.perception}_init{args.initial_sigma_m:g}" + ("_quick" if args.quick else "")
    with open(args.out / f"per_seed_{tag}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (args.out / f"summary_{tag}.json").write_text(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

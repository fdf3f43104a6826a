"""The search that chose the path-hypothesis defaults (:class:`~tmm_prob.human.prism.PrismParams`), on training seeds.

Per episode (ParentsAreOut, ground-truth perception, 60 s): one robot factor graph, the deterministic baseline
and every candidate setting of the probabilistic pipeline, all fed the same robot belief and sightings (the
code paths of ``human_inference_acceptance.py``).  Only seeds 0-9 are searched on; the held-out evaluation
(``evaluation_protocol.py``) uses other seeds and a household never searched on.

Usage::

    python experiments/prism_search.py --seeds 0-9 --households default,bungalow,loft --out results/prism_search
    python experiments/prism_search.py --quick

One JSON per episode under ``--out/rows`` (a rerun skips episodes already there); ``summary.json`` holds the
ratio of means (probabilistic / deterministic) per candidate and household.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, Path(__file__).resolve().parent):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import human_inference_acceptance as acceptance  # noqa: E402

from tmm_prob.estimators.factor_graph import FactorGraphEstimator  # noqa: E402
from tmm_prob.experiments import class_sizes_m, household_places  # noqa: E402
from tmm_prob.human.deterministic import DeterministicHumanBelief  # noqa: E402
from tmm_prob.human.inference import HumanBeliefInference  # noqa: E402
from tmm_prob.human.prism import PrismParams  # noqa: E402
from tmm_prob.human.rendered import RenderedView, RenderedViewParams  # noqa: E402
from tmm_prob.metrics import coverage, expected_smcc, smcc_per_object  # noqa: E402
from tmm_prob.perception import GroundTruthPerception  # noqa: E402
from tmm_prob.sim.simulator import SimParams, simulate  # noqa: E402

#: The candidates: overrides of HumanInferenceParams (``prism`` as PrismParams fields, None: shortest path only).
CANDIDATES: dict[str, dict] = {
    "shortest_path": {"prism": None},
    "default": {"prism": {}},
    "no_departure": {"prism": {"departure_kappa": 0.0}},
    "detour_8m": {"prism": {"detour_scale_m": 8.0}},
    "detect_0.95": {"prism": {"detect_prob": 0.95}},
    "detour_8m_detect_0.95": {"prism": {"detour_scale_m": 8.0, "detect_prob": 0.95}},
    "scan_0.25": {"scan_sigma_rad": 0.25, "scan_tau_s": 1.0},
    "scan_0.4": {"scan_sigma_rad": 0.4, "scan_tau_s": 1.0},
    "scan_0.6": {"scan_sigma_rad": 0.6, "scan_tau_s": 1.0},
    "scan_0.4_tau3": {"scan_sigma_rad": 0.4, "scan_tau_s": 3.0},
}


def _params(base, overrides: dict):
    o = dict(overrides)
    if "prism" in o and o["prism"] is not None:
        o["prism"] = replace(PrismParams(), **o["prism"])
    return replace(base, **o)


def run_episode(household: str, seed: int, duration_s: float, candidates: dict[str, dict],
                eval_every_s: float = 1.0) -> dict:
    sim = SimParams()
    ep = simulate("ParentsAreOut", seed=seed, household=household, duration_s=duration_s, rate_hz=10.0, params=sim)
    camera = ep.steps[0].person_frame.camera
    sgrid = acceptance.sight_grid(ep.household, ep.grid.resolution)
    ranges = acceptance.class_ranges(camera, sim.min_object_pixels)
    base = acceptance.person_params(camera, sim, "astar")
    robot = FactorGraphEstimator()
    robot.initialize(ep.initial_robot_belief)
    view = RenderedView(ep.household.static_mesh(), camera, class_sizes_m(),
                        RenderedViewParams(min_pixels=sim.min_object_pixels))
    places = household_places(ep.household)
    pipes = {name: HumanBeliefInference(robot, ep.grid, _params(base, o), sight_grid=sgrid, class_range_m=ranges,
                                        class_size_m=class_sizes_m(), rendered_view=view, places=places)
             for name, o in candidates.items()}
    pipes["deterministic"] = DeterministicHumanBelief(robot, ep.grid, base, sight_grid=sgrid, class_range_m=ranges)
    for p in pipes.values():
        p.initialize(ep.initial_person_belief)
    curves = {k: [] for k in pipes}
    perception = GroundTruthPerception()
    next_eval = eval_every_s
    for st in ep.steps:
        obs, sightings = perception.perceive(st.robot_frame)
        sensor = st.robot_frame.sensor_view()
        result = robot.update(obs, st.t, sensor)
        for p in pipes.values():
            p.observe_robot(result, sensor)
            for s in sightings:
                p.on_sighting(s)
        if st.t + 1e-9 >= next_eval:
            next_eval += eval_every_s
            for k, p in pipes.items():
                b = p.point_belief() if k != "deterministic" else p.belief()
                curves[k].append(smcc_per_object(b, st.person_belief))
    final = ep.steps[-1].person_belief
    out = {"household": household, "seed": seed, "duration_s": duration_s,
           "smcc_mean": {k: float(np.mean(v)) for k, v in curves.items()}, "final": {}}
    for k, p in pipes.items():
        if k == "deterministic":
            continue
        b = p.belief()
        e, _ = expected_smcc(b, final, n_samples=100, rng=np.random.default_rng(seed))
        out["final"][k] = {"smcc": smcc_per_object(b, final), "expected_smcc": e,
                           "coverage95": coverage(b, final, match="class", rng=np.random.default_rng(seed)),
                           "prism_gaps": int(p.stats["prism_gaps"])}
    return out


def summarise(rows: list[dict]) -> dict:
    names = [k for k in rows[0]["smcc_mean"] if k != "deterministic"]
    out = {}
    for hh in sorted({r["household"] for r in rows}) + ["all"]:
        rs = [r for r in rows if hh in ("all", r["household"])]
        det = float(np.mean([r["smcc_mean"]["deterministic"] for r in rs]))
        out[hh] = {"n": len(rs), "deterministic": det}
        for k in names:
            prob = float(np.mean([r["smcc_mean"][k] for r in rs]))
            out[hh][k] = {"smcc": prob, "ratio": prob / det if det > 0 else math.nan,
                          "lost": int(sum(r["smcc_mean"][k] > r["smcc_mean"]["deterministic"] for r in rs)),
                          "coverage95": float(np.mean([r["final"][k]["coverage95"] for r in rs])),
                          "expected_over_realised": float(np.mean([r["final"][k]["expected_smcc"] for r in rs])
                                                          / max(np.mean([r["final"][k]["smcc"] for r in rs]), 1e-9))}
    return out


def _write_json(path: Path, data) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=1)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-4")
    parser.add_argument("--households", default="default,bungalow,loft")
    parser.add_argument("--candidates", default=",".join(CANDIDATES), help="comma-separated names of CANDIDATES")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "prism_search")
    parser.add_argument("--quick", action="store_true", help="one seed, 10 s, two candidates")
    args = parser.parse_args(argv)
    seeds = [0] if args.quick else acceptance._seeds(args.seeds)
    if any(s > 9 for s in seeds):
        parser.error("the search runs on training seeds 0-9 only")
    households = ["default"] if args.quick else args.households.split(",")
    names = ["shortest_path", "default"] if args.quick else args.candidates.split(",")
    candidates = {n: CANDIDATES[n] for n in names}
    duration = 10.0 if args.quick else args.duration
    (args.out / "rows").mkdir(parents=True, exist_ok=True)
    jobs = [(h, s) for s in seeds for h in households]
    todo = [j for j in jobs if not (args.out / "rows" / f"{j[0]}_seed{j[1]}.json").exists()]
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    def done(job, row):
        _write_json(args.out / "rows" / f"{job[0]}_seed{job[1]}.json", row)

    if args.jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            futs = {pool.submit(run_episode, h, s, duration, candidates): (h, s) for h, s in todo}
            for f in tqdm(futs, desc="episodes"):
                done(futs[f], f.result())
    else:
        for h, s in tqdm(todo, desc="episodes"):
            done((h, s), run_episode(h, s, duration, candidates))
    rows = [json.loads((args.out / "rows" / f"{h}_seed{s}.json").read_text()) for h, s in jobs]
    summary = summarise(rows)
    _write_json(args.out / "summary.json", {"config": {"seeds": seeds, "households": households,
                                                      "candidates": candidates, "duration_s": duration},
                                           "summary": summary})
    for hh, s in summary.items():
        line = ", ".join(f"{k} {v['ratio']:.3f} (lost {v['lost']})" for k, v in s.items() if isinstance(v, dict))
        print(f"{hh} (n={s['n']}, det {s['deterministic']:.3f}): {line}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

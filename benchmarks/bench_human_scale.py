"""Per-sighting cost of both human pipelines as the robot's map grows from 65 to 1,000 objects.

The sightings are those of one simulated ParentsAreOut episode (seed 0, default household, 0.05 m grid,
ground-truth perception of the robot's frames).  The robot's map is the episode's 65 objects plus, for the
larger sizes, further objects of the catalogue's classes spread over the house's free floor at the heights
of furniture tops (seeded), known to the robot and to the person where they are; the person's path between
sightings is inferred by A* (the default ``astar`` mode) and, in the probabilistic pipeline, the person's
view is rendered from the house mesh with every object of the map as an occluder.  The robot estimator is
held fixed (no frames), so what is timed is the human inference alone: ``on_sighting`` per call, the median
over the episode's sightings, for the probabilistic pipeline and the deterministic baseline in the same run.

Target (the speed issue): probabilistic <= 60 ms per sighting at 1,000 objects.

Run ``python benchmarks/bench_human_scale.py`` (a few minutes on 2 cores; ``--quick``: 3 s, 65 and 200
objects).  Writes ``benchmarks/results/bench_human_scale.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tmm_prob.belief import BeliefState, ObjectBelief  # noqa: E402
from tmm_prob.experiments import (  # noqa: E402
    class_sizes_m,
    household_places,
    make_human_pipeline,
    make_perception,
    make_robot_estimator,
)
from tmm_prob.sim import iter_episode  # noqa: E402
from tmm_prob.world.geometry import CameraIntrinsics  # noqa: E402

TARGET_MS_1000 = 60.0


def episode_sightings(seed: int, duration_s: float):
    """The episode's header and the sightings ground-truth perception makes of its robot frames."""
    stream = iter_episode("ParentsAreOut", seed, "default", duration_s)
    perception = make_perception("ground_truth", seed)
    sightings = []
    for step in stream:
        sightings.extend(perception.perceive(step.robot_frame)[1])
    return stream, sightings


def extra_objects(stream, n: int, rng: np.random.Generator) -> list[ObjectBelief]:
    """``n`` objects of the catalogue's classes over free floor cells, at floor or furniture-top height (a load test,
    not a physical layout)."""
    sizes = class_sizes_m()
    classes = sorted(set(stream.initial_robot_belief.class_labels()))
    free = np.argwhere(~stream.grid.blocked)
    cells = free[rng.choice(len(free), n, replace=False)]
    xy = stream.grid.cell_to_world(cells[:, ::-1])
    tops = np.array([0.0] + sorted({float(f.size_m[2]) for f in stream.household.furniture}))
    out = []
    for k in range(n):
        c = classes[k % len(classes)]
        z = float(rng.choice(tops)) + sizes[c][2] / 2
        out.append(ObjectBelief(f"extra_{k:04d}", c, np.array([xy[k, 0], xy[k, 1], z])))
    return out


def time_pipeline(kind: str, stream, sightings, extras: list[ObjectBelief]) -> np.ndarray:
    """Milliseconds per ``on_sighting`` of one pipeline over the episode's sightings."""
    robot = make_robot_estimator(kind)
    robot.initialize(BeliefState(list(stream.initial_robot_belief.objects()) + [o.copy() for o in extras], t=0.0))
    person = BeliefState(list(stream.initial_person_belief.objects()) + [o.copy() for o in extras],
                         t=stream.initial_person_belief.t)
    camera = CameraIntrinsics.from_dict(stream.config["camera"])
    sight_grid = stream.household.occupancy_grid(stream.grid.resolution, min_height_m=1.5)
    h = make_human_pipeline(kind, robot, stream.grid, "astar", camera, sight_grid,
                            int(stream.config["params"]["min_object_pixels"]), stream.household.static_mesh(),
                            household_places(stream.household))
    h.initialize(person)
    ms = []
    for s in sightings:
        t0 = time.perf_counter()
        h.on_sighting(s)
        ms.append(1e3 * (time.perf_counter() - t0))
    return np.asarray(ms)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a 3 s episode; 65 and 200 objects")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_human_scale.json"))
    args = ap.parse_args(argv)
    duration = 3.0 if args.quick else args.duration
    sizes = (65, 200) if args.quick else (65, 250, 1000)
    load = os.getloadavg()[0]
    stream, sightings = episode_sightings(args.seed, duration)
    base = len(stream.initial_robot_belief)
    rows = []
    for n in sizes:
        extras = extra_objects(stream, max(0, n - base), np.random.default_rng(1000 + n))
        row = {"objects": base + len(extras)}
        for kind, label in (("factor_graph", "prob"), ("deterministic", "det")):
            ms = time_pipeline(kind, stream, sightings, extras)
            row[f"{label}_median_ms"] = float(np.median(ms))
            row[f"{label}_p90_ms"] = float(np.percentile(ms, 90))
        row["ratio"] = row["prob_median_ms"] / row["det_median_ms"]
        rows.append(row)
        print(f"{row['objects']:5d} objects: probabilistic {row['prob_median_ms']:.1f} ms per sighting "
              f"(p90 {row['prob_p90_ms']:.1f}), deterministic {row['det_median_ms']:.1f} ms, ratio {row['ratio']:.2f}")
    at_1000 = next((r for r in rows if r["objects"] == 1000), None)
    r = {
        "quick": bool(args.quick), "seed": args.seed, "duration_s": duration, "sightings": len(sightings),
        "grid_resolution_m": stream.grid.resolution, "rows": rows, "target_ms_1000": TARGET_MS_1000,
        "meets_target": None if at_1000 is None else bool(at_1000["prob_median_ms"] <= TARGET_MS_1000),
        "load_average": load, "machine": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(r, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Speed of the human-inference geometry (issue 6, acceptance 4).

Targets, on a 0.05 m grid of a 20 m x 20 m house (400 x 400 cells):

* visibility weights for a 200-sample path x 500 objects: <= 50 ms;
* a path across the grid (corner room to corner room): <= 30 ms.

Also reported: the exact fine-grid search (``search_cell_m=None``) for the
same queries and the length ratio of the default (pooled) search to the
exact optimum — the price of its speed — the binary baseline view, and the
view of every pair under 64 gaze hypotheses (what the probabilistic ``p_seen`` evaluates), and the
view rendered from the house mesh under those hypotheses, per trajectory sample, and the path
hypotheses of a gap with spare time (:class:`~tmm_prob.human.prism.WhereaboutsModel`: the two
geodesic fields, the prism and a stop at each of 48 places in it), per gap.

Run ``python benchmarks/bench_human.py`` (``--quick`` for a smoke run).
Prints medians and writes ``benchmarks/results/bench_human.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tmm_prob.human.trajectory import PathPlanner  # noqa: E402
from tmm_prob.human.visibility import VisibilityModel  # noqa: E402
from tmm_prob.world.occupancy import OccupancyGrid  # noqa: E402

TARGET_WEIGHTS_MS = 50.0
TARGET_PATH_MS = 30.0


def house_grid(size_m: float = 20.0, resolution: float = 0.05, rooms: int = 4, seed: int = 0) -> OccupancyGrid:
    """A ``rooms`` x ``rooms`` house: 0.1 m walls, a 0.9 m door in every inner wall of every room, 3 furniture blocks
    per room."""
    rng = np.random.default_rng(seed)
    n = int(round(size_m / resolution))
    occ = np.zeros((n, n), dtype=bool)
    t = max(1, int(round(0.1 / resolution)))
    occ[:t] = occ[-t:] = True
    occ[:, :t] = occ[:, -t:] = True
    room = n // rooms
    door = int(round(0.9 / resolution))
    for k in range(1, rooms):
        c = k * room
        occ[:, c : c + t] = True
        occ[c : c + t, :] = True
    for k in range(1, rooms):
        c = k * room
        for j in range(rooms):
            a = j * room + t + int(rng.integers(2, room - door - 2 * t))
            occ[a : a + door, c : c + t] = False
            a = j * room + t + int(rng.integers(2, room - door - 2 * t))
            occ[c : c + t, a : a + door] = False
    margin = int(round(0.8 / resolution))
    for i in range(rooms):
        for j in range(rooms):
            for _ in range(3):
                w, h = rng.integers(int(0.4 / resolution), int(1.5 / resolution), 2)
                x = j * room + t + int(rng.integers(margin, room - w - margin))
                y = i * room + t + int(rng.integers(margin, room - h - margin))
                occ[y : y + h, x : x + w] = True
    return OccupancyGrid(occ, resolution)


def _median_ms(fn, repeats: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times)), times


def _rendered_view_ms(grid, eyes, headings, objects, offsets, rng, n_samples: int, repeats: int):
    """Median ms per trajectory sample of the view rendered from the house mesh under the gaze hypotheses
    (the simulated person's camera, objects as 10-30 cm boxes), and the candidate pairs per sample."""
    from tmm_prob.human.rendered import RenderedView, grid_mesh
    from tmm_prob.world.geometry import CameraIntrinsics

    cam = CameraIntrinsics(277.128, 277.128, 160.0, 120.0, 320, 240)
    classes = [f"c{k}" for k in range(len(objects))]
    sizes = {c: tuple(rng.uniform(0.1, 0.3, 3)) for c in classes}
    view = RenderedView(grid_mesh(grid), cam, sizes)
    view.set_objects(objects, classes)
    sel = np.arange(n_samples)
    d = np.linalg.norm(objects[None, :, :2] - eyes[sel, None, :2], axis=2)
    pose, obj = np.nonzero(d <= 6.0)
    pitches = np.full((len(offsets), len(eyes)), -0.3)
    ms, _ = _median_ms(lambda: view.views(eyes, headings, offsets, pitches, pose, obj), repeats)
    return ms / n_samples, len(pose) / n_samples


def _prism_ms(planner, grid, free, rng, repeats: int) -> tuple[float, int]:
    """Median ms of the path hypotheses of one 20 s gap between two sightings 3 m apart, with 48 places on free
    cells (each looking at a point 0.8 m off), and the number of hypotheses."""
    from tmm_prob.human.prism import Places, PrismParams, WhereaboutsModel
    from tmm_prob.observation import PersonSighting

    cells = free[rng.choice(len(free), 200, replace=False)]
    xy = grid.cell_to_world(cells[:, ::-1])
    places = Places(xy, np.column_stack([xy + 0.8, np.full(len(xy), 0.9)]))
    model = WhereaboutsModel(planner, PrismParams(), places=places)
    a = grid.cell_to_world(free[len(free) // 2, ::-1])
    b = planner.free.snap(a + np.array([3.0, 0.0]))[0]

    def sighting(t, p):
        return PersonSighting(t, np.r_[p, 1.0], np.eye(3) * 0.01, np.array([1.0, 0.0, 0.0]), 0.2)

    path = planner.plan(a, b)
    start, end = sighting(0.0, a), sighting(20.0, b)
    hyp = model.hypotheses(path, start, end, None, np.random.default_rng(0), np.array([1.0, 0.0]))
    ms, _ = _median_ms(lambda: model.hypotheses(path, start, end, None, np.random.default_rng(0),
                                                np.array([1.0, 0.0])), repeats)
    return ms, len(hyp.trajectories)


def run(quick: bool = False, seed: int = 0) -> dict:
    """Time the two targets; returns the result dict (also what is written as JSON)."""
    rng = np.random.default_rng(seed)
    size_m, n_objects, n_samples = (10.0, 100, 50) if quick else (20.0, 500, 200)
    repeats = 3 if quick else 15
    grid = house_grid(size_m, 0.05, rooms=2 if quick else 4, seed=seed)
    planner = PathPlanner(grid, body_radius_m=0.2, search_cell_m=0.1)
    exact = PathPlanner(grid, body_radius_m=0.2, search_cell_m=None)
    free = np.argwhere(~planner.inflated.blocked)
    # objects: on free cells and on furniture edges, heights 0 - 1.8 m
    cells = free[rng.choice(len(free), n_objects, replace=False)]
    objects = np.column_stack([grid.cell_to_world(cells[:, ::-1]), rng.uniform(0.0, 1.8, n_objects)])
    start, goal = np.array([0.6, 0.6]), np.array([size_m - 0.6, size_m - 0.6])
    path = planner.plan(start, goal)
    if not path.reachable:
        raise RuntimeError("benchmark house is not connected corner to corner")
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path.points, axis=0), axis=1))])
    s = np.linspace(0.0, cum[-1], n_samples)
    eyes = np.column_stack([np.interp(s, cum, path.points[:, 0]), np.interp(s, cum, path.points[:, 1]),
                            np.full(n_samples, 1.6)])
    headings = rng.uniform(-np.pi, np.pi, n_samples)
    sigma = rng.uniform(0.05, 0.8, n_samples)
    vis = VisibilityModel(grid)
    vis.weights(eyes[:2], headings[:2], objects, sigma[:2])  # builds the signed distance field once
    t_weights, all_w = _median_ms(lambda: vis.weights(eyes, headings, objects, sigma), repeats)
    t_binary, _ = _median_ms(lambda: vis.visible(eyes, headings, objects), repeats)
    # the gaze hypotheses of the probabilistic p_seen: heading-free factors of every pair that any
    # hypothesis could see, then the sharp view under each of 64 view-offset histories
    n_hyp = 64
    offsets = rng.standard_normal((n_hyp, n_samples)) * sigma[None, :]

    def hypotheses():
        f = vis.view_factors(eyes, headings, objects, max_offset_rad=float(np.abs(offsets).max()))
        return vis.offset_views(f, offsets)

    t_hyp, _ = _median_ms(hypotheses, repeats)
    t_render, n_render = _rendered_view_ms(grid, eyes, headings, objects, offsets, rng, 5 if quick else 20, repeats)
    t_prism, n_prism = _prism_ms(planner, grid, free, rng, repeats)
    planner.plan(start, goal)  # builds the MCP objects once
    exact.plan(start, goal)
    t_path, all_p = _median_ms(lambda: planner.plan(start, goal), repeats)
    t_exact, _ = _median_ms(lambda: exact.plan(start, goal), repeats)
    # near-optimality over random queries
    q = rng.choice(len(free), (10 if quick else 40, 2), replace=False)
    ratios = []
    for a, b in q:
        pa, pb = grid.cell_to_world(free[a, ::-1]), grid.cell_to_world(free[b, ::-1])
        fast, best = planner.plan(pa, pb), exact.plan(pa, pb)
        if fast.reachable and best.reachable and best.length > 0.5:
            ratios.append(fast.length / best.length)
    w = vis.weights(eyes, headings, objects, sigma)
    result = {
        "benchmark": "bench_human",
        "quick": quick,
        "grid_cells": list(grid.shape),
        "resolution_m": grid.resolution,
        "n_samples": n_samples,
        "n_objects": n_objects,
        "weights_median_ms": t_weights,
        "weights_target_ms": TARGET_WEIGHTS_MS,
        "weights_ms_all": all_w,
        "nonzero_weight_fraction": float(np.mean(w > 0)),
        "binary_visibility_median_ms": t_binary,
        "gaze_hypotheses": n_hyp,
        "gaze_hypotheses_views_median_ms": t_hyp,
        "rendered_view_ms_per_sample": t_render,
        "rendered_view_pairs_per_sample": n_render,
        "prism_hypotheses_median_ms": t_prism,
        "prism_hypotheses_per_gap": n_prism,
        "path_median_ms": t_path,
        "path_target_ms": TARGET_PATH_MS,
        "path_ms_all": all_p,
        "path_exact_median_ms": t_exact,
        "path_length_m": path.length,
        "path_length_ratio_to_exact": {
            "median": float(np.median(ratios)) if ratios else None,
            "max": float(np.max(ratios)) if ratios else None,
            "n": len(ratios),
        },
        "machine": platform.platform(),
        "python": platform.python_version(),
    }
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small smoke run (10 m house, 50 x 100)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_human.json")
    args = parser.parse_args(argv)
    result = run(quick=args.quick, seed=args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    r = result
    print(f"visibility weights {r['n_samples']} x {r['n_objects']}: median {r['weights_median_ms']:.1f} ms "
          f"(target <= {TARGET_WEIGHTS_MS:.0f} ms); binary view {r['binary_visibility_median_ms']:.1f} ms; "
          f"view under {r['gaze_hypotheses']} gaze hypotheses {r['gaze_hypotheses_views_median_ms']:.1f} ms; "
          f"rendered view {r['rendered_view_ms_per_sample']:.2f} ms per sample "
          f"({r['rendered_view_pairs_per_sample']:.0f} pairs, {r['gaze_hypotheses']} hypotheses)")
    ratio = r["path_length_ratio_to_exact"]
    print(f"path across {r['grid_cells'][1]} x {r['grid_cells'][0]} cells: median {r['path_median_ms']:.1f} ms "
          f"(target <= {TARGET_PATH_MS:.0f} ms); exact fine search {r['path_exact_median_ms']:.1f} ms; "
          f"length / optimum median {ratio['median']}, max {ratio['max']} over {ratio['n']} queries")
    print(f"path hypotheses of a 20 s gap: median {r['prism_hypotheses_median_ms']:.1f} ms "
          f"({r['prism_hypotheses_per_gap']} hypotheses)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

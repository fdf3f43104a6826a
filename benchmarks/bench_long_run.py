"""Memory and per-frame time of the whole pipeline over a long episode (bounded growth, end to end).

The simulator (both agents' cameras rendered), ground-truth perception, both robot estimators
(factor graph and deterministic) and both human inferences (probabilistic, with the house mesh
and the furniture's stop points, and the deterministic baseline), built as
:func:`tmm_prob.experiments.run_variants` builds them (``make_perception``,
``make_robot_estimator``, ``make_human_pipeline``), on one long CleanUp episode (default 600
simulated seconds at 10 Hz), without the metrics.  The episode is streamed
(:func:`tmm_prob.sim.iter_episode`): no step is kept.

Reported for each 10 % slice of the episode: the median per-frame time, whole frame and per stage
(simulation, perception, robot estimators, human inferences), wall and CPU; the resident set size
at the slice's end (``VmRSS`` of ``/proc/self/status``, after a garbage collection) and its peak
so far (``VmHWM``, or ``resource.getrusage`` where there is no ``/proc``); and the retained
state that bounds memory: the factors of the robot's and the person's factor-graph windows and the
robot views the probabilistic human inference keeps.

Targets (those of ``bench_factor_graph.py`` for one estimator, here for the whole pipeline):

* RSS grows < 20 % from the end of the first slice to the end of the episode;
* the per-frame time does not trend upward: the last slice's median is at most 1.25 x the median
  over the first slice's end to the end (the slices' medians, from the second on).

Run ``python benchmarks/bench_long_run.py`` (``--quick`` for a 10 s smoke run; ``--duration-s``
for another length).  Prints a table and writes ``benchmarks/results/bench_long_run.json``.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tmm_prob.experiments import (
    household_places,
    make_human_pipeline,
    make_perception,
    make_robot_estimator,
)
from tmm_prob.sim import iter_episode
from tmm_prob.world.geometry import CameraIntrinsics

TARGET_RSS_GROWTH = 0.20
TARGET_TIME_RATIO = 1.25
N_SLICES = 10
STAGES = ("frame", "simulation", "perception", "robots", "humans")


def memory_mb() -> tuple[float, float]:
    """(current RSS, peak RSS) of this process, MiB: ``/proc/self/status`` (VmRSS, VmHWM), else ``resource``."""
    rss = peak = None
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    rss = int(line.split()[1]) / 1024.0
                elif line.startswith("VmHWM:"):
                    peak = int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    if peak is None:
        try:
            import resource

            scale = 1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0  # bytes on macOS, kB on Linux
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / scale
        except (ImportError, OSError):
            peak = float("nan")
    return (peak if rss is None else rss), peak


def build_pipeline(scenario: str, seed: int, duration_s: float, rate_hz: float):
    """The episode stream, the perception, the two robot estimators and the two human inferences."""
    stream = iter_episode(scenario, seed, "default", duration_s, rate_hz)
    grid = stream.grid
    sight_grid = stream.household.occupancy_grid(grid.resolution, min_height_m=1.5)
    house_mesh = stream.household.static_mesh()
    places = household_places(stream.household)
    camera = CameraIntrinsics.from_dict(stream.config["camera"])
    min_pixels = int(stream.config.get("params", {}).get("min_object_pixels", 20))
    perception = make_perception("ground_truth", seed)
    robots, humans = {}, {}
    for kind in ("factor_graph", "deterministic"):
        est = make_robot_estimator(kind)
        est.initialize(stream.initial_robot_belief)
        robots[kind] = est
        h = make_human_pipeline(kind, est, grid, "astar", camera, sight_grid, min_pixels, house_mesh, places)
        h.initialize(stream.initial_person_belief)
        humans[kind] = h
    return stream, perception, robots, humans


def _retained(robots, humans) -> dict:
    """The sizes that bound memory: factor-graph windows (factors, landmarks) and the robot views kept."""
    out = {"robot_factors": int(robots["factor_graph"].graph_size()[0]),
           "robot_landmarks": int(robots["factor_graph"].graph_size()[1])}
    h = humans["factor_graph"]
    est = getattr(h, "estimator", None)
    if est is not None and hasattr(est, "graph_size"):
        out["human_factors"] = int(est.graph_size()[0])
    views = getattr(h, "views", None)
    if views is not None:
        out["robot_views_kept"] = len(views)
    return out


def _slice(slices: list[dict], k: int, t: float, wall: dict, cpu: np.ndarray, robots, humans) -> dict:
    """The figures of the slice that ends with frame ``k - 1`` (RSS read after a garbage collection)."""
    lo = slices[-1]["last_frame"] + 1 if slices else 0
    gc.collect()
    rss, peak = memory_mb()
    entry = {"slice": len(slices), "first_frame": lo, "last_frame": k - 1, "t_end_s": t,
             "median_ms": {s: float(np.median(wall[s][lo:k])) for s in STAGES},
             "median_cpu_ms": float(np.median(cpu[lo:k])), "rss_mb": rss, "peak_rss_mb": peak}
    entry.update(_retained(robots, humans))
    return entry


def run(quick: bool = False, seed: int = 0, duration_s: float | None = None, rate_hz: float = 10.0,
        scenario: str = "CleanUp") -> dict:
    """Stream one episode through the whole pipeline; returns the result dict (also what is written as JSON)."""
    duration_s = (10.0 if quick else 600.0) if duration_s is None else float(duration_s)
    t_build = time.perf_counter()
    stream, perception, robots, humans = build_pipeline(scenario, seed, duration_s, rate_hz)
    build_s = time.perf_counter() - t_build
    n_steps = stream.n_steps
    wall = {s: np.full(n_steps, np.nan) for s in STAGES}
    cpu = np.full(n_steps, np.nan)
    slices: list[dict] = []
    rss_start, _ = memory_mb()
    n_obs = n_sightings = 0
    steps = iter(stream)
    k = 0
    t_run = time.perf_counter()
    while True:
        c0, t0 = time.process_time(), time.perf_counter()
        step = next(steps, None)
        if step is None:
            break
        t1 = time.perf_counter()
        frame = step.robot_frame
        sensor = frame.sensor_view()
        obs, sightings = perception.perceive(frame)
        t2 = time.perf_counter()
        t = float(step.t)
        results = {kind: est.update(obs, t, sensor) for kind, est in robots.items()}
        t3 = time.perf_counter()
        for kind, h in humans.items():
            h.observe_robot(results[kind], sensor)
            for s in sightings:
                h.on_sighting(s)
        t4 = time.perf_counter()
        for stage, dt in zip(STAGES, (t4 - t0, t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            wall[stage][k] = 1e3 * dt
        cpu[k] = 1e3 * (time.process_time() - c0)
        n_obs += len(obs)
        n_sightings += len(sightings)
        k += 1
        if k * N_SLICES // n_steps > len(slices) or k == n_steps:  # the end of a slice
            slices.append(_slice(slices, k, t, wall, cpu, robots, humans))
    if k == 0:
        raise RuntimeError("the episode has no steps")
    if slices[-1]["last_frame"] != k - 1:  # a stream that ended early: close its last slice
        slices.append(_slice(slices, k, t, wall, cpu, robots, humans))
    run_s = time.perf_counter() - t_run
    frame_medians = np.array([s["median_ms"]["frame"] for s in slices])
    ref = float(np.median(frame_medians[1:])) if len(frame_medians) > 1 else float(frame_medians[0])
    time_ratio = float(frame_medians[-1] / ref) if ref > 0 else float("nan")
    minutes = np.arange(k) / rate_hz / 60.0
    trend = float(np.polyfit(minutes, wall["frame"][:k], 1)[0]) if k >= 2 and minutes[-1] > 0 else 0.0
    rss_first, rss_end = slices[0]["rss_mb"], slices[-1]["rss_mb"]
    rss_growth = (rss_end - rss_first) / rss_first if rss_first > 0 else float("nan")
    fg, hp = robots["factor_graph"], humans["factor_graph"]
    return {
        "benchmark": "bench_long_run",
        "quick": quick,
        "scenario": scenario,
        "seed": seed,
        "duration_s": duration_s,
        "rate_hz": rate_hz,
        "frames": k,
        "observations": n_obs,
        "sightings": n_sightings,
        "build_s": build_s,
        "run_s": run_s,
        "median_ms": {s: float(np.median(wall[s][:k])) for s in STAGES},
        "median_cpu_ms": float(np.median(cpu[:k])),
        "rss_start_mb": rss_start,
        "rss_first_slice_mb": rss_first,
        "rss_end_mb": rss_end,
        "peak_rss_mb": slices[-1]["peak_rss_mb"],
        "rss_growth": rss_growth,
        "time_ratio_last_slice": time_ratio,
        "trend_ms_per_minute": trend,
        "targets": {"rss_growth": TARGET_RSS_GROWTH, "time_ratio_last_slice": TARGET_TIME_RATIO},
        "meets_rss_target": bool(rss_growth < TARGET_RSS_GROWTH),
        "meets_time_target": bool(time_ratio <= TARGET_TIME_RATIO),
        "slices": slices,
        "stats": {"robot_factor_graph": {a: int(b) for a, b in fg.stats.items()},
                  "human_probabilistic": {a: int(b) for a, b in hp.stats.items()},
                  "simulation": {a: int(b) for a, b in dict(stream.stats).items()}},
        "machine": platform.platform(),
        "python": platform.python_version(),
    }


def table(result: dict) -> str:
    """The per-slice figures as a plain-text table."""
    head = (f"{'slice':>5} {'t end s':>8} {'frame ms':>9} {'cpu ms':>7} {'sim':>7} {'percep':>7} {'robots':>7} "
            f"{'humans':>7} {'RSS MB':>8} {'peak MB':>8} {'factors':>8} {'views':>6}")
    lines = [head, "-" * len(head)]
    for s in result["slices"]:
        m = s["median_ms"]
        lines.append(f"{s['slice']:>5} {s['t_end_s']:>8.1f} {m['frame']:>9.1f} {s['median_cpu_ms']:>7.1f} "
                     f"{m['simulation']:>7.1f} {m['perception']:>7.1f} {m['robots']:>7.1f} {m['humans']:>7.1f} "
                     f"{s['rss_mb']:>8.1f} {s['peak_rss_mb']:>8.1f} {s['robot_factors']:>8d} "
                     f"{s.get('robot_views_kept', 0):>6d}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 10 s episode (smoke run)")
    parser.add_argument("--duration-s", type=float, default=None, help="simulated seconds (default 600; quick 10)")
    parser.add_argument("--rate-hz", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_long_run.json")
    args = parser.parse_args(argv)
    r = run(quick=args.quick, seed=args.seed, duration_s=args.duration_s, rate_hz=args.rate_hz)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(r, indent=1))
    print(table(r))
    m = r["median_ms"]
    print(f"{r['scenario']} {r['duration_s']:g} s at {r['rate_hz']:g} Hz: {r['frames']} frames in {r['run_s']:.1f} s "
          f"(+{r['build_s']:.1f} s set-up); median frame {m['frame']:.1f} ms (sim {m['simulation']:.1f}, "
          f"perception {m['perception']:.1f}, robots {m['robots']:.1f}, humans {m['humans']:.1f})")
    print(f"RSS {r['rss_first_slice_mb']:.0f} -> {r['rss_end_mb']:.0f} MB ({100 * r['rss_growth']:+.1f} %, target "
          f"< {100 * TARGET_RSS_GROWTH:.0f} %); last slice / median slice time {r['time_ratio_last_slice']:.2f} "
          f"(target <= {TARGET_TIME_RATIO}); trend {r['trend_ms_per_minute']:+.3f} ms/minute")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

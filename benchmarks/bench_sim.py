"""Speed of the household simulator (issue 3).

Two figures:

* **rendering** — 320 x 240 RGB + z-depth + instance ids from one agent's
  camera, ray cast with ``open3d.t.geometry.RaycastingScene`` on one thread
  (``nthreads=1``): median milliseconds per frame and frames per second, over
  views from the robot's (1.1 m, with the person's body in the scene) and the
  person's (1.6 m) cameras at free places of the default household; for the
  default adaptive sampling (``block_px=2``, exact on planar faces) and for
  casting every pixel (``block_px=1``).  Target: >= 100 frames/s per agent.
* **episode** — wall time to simulate a 60 s ParentsAreOut episode at 10 Hz
  with both agents' frames rendered and kept, ray casting on one thread (as a sweep's worker does) and on
  the machine's cores (:func:`~tmm_prob.experiments.default_render_threads`, as ``tmm-prob demo`` does; the
  images are the same).  Target: <= 8 s.

Both wall-clock and process CPU time are reported: on a shared machine the
CPU time is the fairer per-core figure.

Run ``python benchmarks/bench_sim.py`` (``--quick`` for a smoke run).
Prints medians and writes ``benchmarks/results/bench_sim.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tmm_prob.experiments import default_render_threads  # noqa: E402
from tmm_prob.sim import load_household, simulate  # noqa: E402
from tmm_prob.sim.mesh import concatenate_meshes  # noqa: E402
from tmm_prob.sim.objects import place_tidy  # noqa: E402
from tmm_prob.sim.person import PersonPose, person_mesh  # noqa: E402
from tmm_prob.sim.render import Renderer, RenderParams  # noqa: E402
from tmm_prob.sim.simulator import SimParams  # noqa: E402
from tmm_prob.world.geometry import CameraIntrinsics, camera_pose  # noqa: E402

TARGET_FPS = 100.0
TARGET_EPISODE_S = 8.0  # the speed issue: the 60 s episode simulated in at most 8 s


def _views(n: int, seed: int) -> list[tuple[np.ndarray, object]]:
    """``n`` (T_world_cam, dynamic mesh or None) pairs: alternately a robot view with the person 2 m ahead and a person view."""
    hh = load_household("default")
    grid = hh.walk_grid
    rng = np.random.default_rng(seed)
    views = []
    while len(views) < n:
        xy = rng.uniform(hh.bounds[:2], hh.bounds[2:])
        yaw = float(rng.uniform(-math.pi, math.pi))
        if grid.is_blocked(xy)[()]:
            continue
        if len(views) % 2 == 0:
            ahead = xy + 2.0 * np.array([math.cos(yaw), math.sin(yaw)])
            body = None if grid.is_blocked(ahead)[()] else person_mesh(PersonPose(*ahead, yaw + math.pi), 99)
            views.append((camera_pose(np.array([*xy, 1.1]), yaw, 0.05), body))
        else:
            views.append((camera_pose(np.array([*xy, 1.6]), yaw, -0.35), None))
    return views


def bench_render(block_px: int, n_views: int, repeats: int, seed: int) -> dict:
    hh = load_household("default")
    layout = place_tidy(hh, np.random.default_rng(seed))
    renderer = Renderer(concatenate_meshes([hh.static_mesh(), layout.resting_mesh()]),
                        RenderParams(block_px=block_px, nthreads=1))
    cam = CameraIntrinsics.from_fov(320, 240, 60.0)
    views = _views(n_views, seed)
    renderer.render(cam, views[0][0], views[0][1])  # warm-up (plan cache, first BVH)
    wall, cpu, rays = [], [], []
    for _ in range(repeats):
        for T, dyn in views:
            t0, c0 = time.perf_counter(), time.process_time()
            out = renderer.render(cam, T, dyn, rgb=True)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            rays.append(out.rays_cast)
    med_wall, med_cpu = float(np.median(wall)) * 1e3, float(np.median(cpu)) * 1e3
    return {
        "block_px": block_px,
        "frames": len(wall),
        "median_ms_wall": med_wall,
        "median_ms_cpu": med_cpu,
        "fps_wall": 1e3 / med_wall,
        "fps_cpu": 1e3 / med_cpu if med_cpu > 0 else None,
        "rays_per_frame": float(np.mean(rays)),
        "triangles": int(len(renderer.static.triangles)),
    }


def bench_episode(duration_s: float, seed: int, nthreads: int = 1) -> dict:
    params = SimParams(render=RenderParams(nthreads=nthreads))
    t0, c0 = time.perf_counter(), time.process_time()
    ep = simulate("ParentsAreOut", seed=seed, duration_s=duration_s, rate_hz=10.0, render=True, params=params)
    return {
        "render_threads": nthreads,
        "scenario": "ParentsAreOut",
        "duration_s": duration_s,
        "rate_hz": 10.0,
        "steps": len(ep.steps),
        "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
        "person_visible_fraction": ep.person_visible_fraction(),
        "moved_fraction": ep.moved_fraction(),
    }


def run(quick: bool = False, seed: int = 0) -> dict:
    n_views, repeats, duration = (6, 1, 3.0) if quick else (40, 5, 60.0)
    render = {f"block_px={b}": bench_render(b, n_views, repeats, seed) for b in (2, 1)}
    episode = bench_episode(duration, seed)
    threads = default_render_threads()
    episode_threads = bench_episode(duration, seed, threads) if threads > 1 else None
    scale = 60.0 / duration
    result = {
        "benchmark": "bench_sim",
        "quick": quick,
        "seed": seed,
        "image": [320, 240],
        "render": render,
        "episode": episode,
        "episode_threads": episode_threads,
        "episode_60s_estimate_wall_s": episode["wall_s"] * scale,
        "targets": {"render_fps_per_agent": TARGET_FPS, "episode_60s_wall_s": TARGET_EPISODE_S},
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None},
    }
    result["meets_render_target"] = render["block_px=2"]["fps_wall"] >= TARGET_FPS
    result["meets_episode_target"] = result["episode_60s_estimate_wall_s"] <= TARGET_EPISODE_S
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few views and a 3 s episode (smoke run)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_sim.json")
    args = parser.parse_args(argv)
    result = run(args.quick, args.seed)
    for name, r in result["render"].items():
        print(f"render {name}: {r['median_ms_wall']:.2f} ms/frame wall ({r['fps_wall']:.0f} fps), "
              f"{r['median_ms_cpu']:.2f} ms CPU, {r['rays_per_frame']:.0f} rays/frame over {r['frames']} frames")
    e = result["episode"]
    print(f"episode ParentsAreOut {e['duration_s']:g} s at 10 Hz: {e['wall_s']:.1f} s wall, {e['cpu_s']:.1f} s CPU "
          f"(60 s estimate {result['episode_60s_estimate_wall_s']:.1f} s); person visible in "
          f"{100 * e['person_visible_fraction']:.0f} % of robot frames")
    if result["episode_threads"]:
        et = result["episode_threads"]
        print(f"the same on {et['render_threads']} threads: {et['wall_s']:.1f} s wall, {et['cpu_s']:.1f} s CPU")
    print(f"targets: render >= {TARGET_FPS:g} fps per agent: {'met' if result['meets_render_target'] else 'NOT met'}; "
          f"60 s episode <= {TARGET_EPISODE_S:g} s: {'met' if result['meets_episode_target'] else 'NOT met'} "
          f"(load average {result['machine']['load_avg_1min']})")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

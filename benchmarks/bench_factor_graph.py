"""Speed and bounded growth of the factor-graph estimator (issue 5, acceptance 5).

Targets:

* median per-frame ``update`` with 100 objects and about 10 detections: <= 4 ms;
* the same with 1,000 objects: <= 15 ms;
* a 1-hour CleanUp-like stream at 10 Hz (36,000 frames; objects keep being
  relocated; observations from :class:`~tmm_prob.estimators.synthetic.SyntheticCamera`,
  no mesh rendering): resident memory grows < 20 % between minute 5 and
  minute 60, and the per-frame time does not trend upward.

Only ``est.update`` is timed (observation generation is not); the covariance queries that follow
an update — one object's ``covariance`` (a random object, on frames with detections) and, every 10th
frame, the whole ``belief()`` with every marginal — are timed separately.  The stream
also reports how often a detection was resolved to the object that caused
it (identity accuracy, from the generator's ``source_id``, which the
estimator never reads).

Run ``python benchmarks/bench_factor_graph.py`` (``--quick`` for a smoke run
of a few hundred frames).  Prints medians and writes
``benchmarks/results/bench_factor_graph.json``.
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

from tmm_prob.belief import BeliefState  # noqa: E402
from tmm_prob.estimators.factor_graph import FactorGraphEstimator, FactorGraphParams  # noqa: E402
from tmm_prob.estimators.synthetic import SyntheticCamera, SyntheticSensorParams, look_at  # noqa: E402

TARGET_100_MS = 4.0
TARGET_1000_MS = 15.0
TARGET_RSS_GROWTH = 0.20


def rss_bytes() -> int:
    """Current resident set size of this process, bytes (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def make_scene(n_objects: int, rng: np.random.Generator, n_classes: int = 40):
    """Objects on a floor area sized so that about 10 are in view (1 object per ~2.4 m² at 100, denser rooms)."""
    area = max(n_objects * 0.8, 60.0)  # m²
    w = float(np.sqrt(area * 1.5))
    h = area / w
    classes = [f"c{k % n_classes}" for k in range(n_objects)]
    ids = [f"o{k}" for k in range(n_objects)]
    pos = rng.uniform([0.0, 0.0, 0.4], [w, h, 1.1], (n_objects, 3))
    return ids, classes, pos, (w, h)


def camera_path(f: int, extent: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """A slow loop around the area (0.5 m/s at 10 Hz) with the camera panning across the middle."""
    w, h = extent
    perimeter = 2 * (w + h) * 0.6
    s = (0.05 * f) % perimeter
    a = 2 * np.pi * s / perimeter
    P = np.array([w / 2 + 0.3 * w * np.cos(a), h / 2 + 0.3 * h * np.sin(a), 1.3])
    yaw = a + np.pi / 2 + 0.8 * np.sin(0.013 * f)
    target = P + np.array([np.cos(yaw), np.sin(yaw), -0.35])
    return look_at(P, target)


def time_updates(n_objects: int, n_frames: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    ids, classes, pos, extent = make_scene(n_objects, rng)
    sensor = SyntheticSensorParams(max_range_m=4.0, false_positives_per_frame=0.3, bias_sigma_m=0.02)
    cam = SyntheticCamera(sensor, classes, rng, ids)
    est = FactorGraphEstimator(FactorGraphParams())
    est.initialize(BeliefState.from_arrays(ids, classes, pos, np.tile(np.eye(3) * 0.05**2, (n_objects, 1, 1))))
    times, n_det, cov_one, cov_all = [], [], [], []
    for f in range(n_frames):
        obs, sv = cam.observe(pos, camera_path(f, extent, rng), 0.1 * f)
        t0 = time.perf_counter()
        est.update(obs, 0.1 * f, sv)
        times.append(time.perf_counter() - t0)
        n_det.append(len(obs))
        # covariance queries, timed apart from the update (the update leaves the marginals stale; a query
        # recomputes what it needs): one object just detected, and every 10th frame the whole belief
        if obs:
            oid = ids[int(rng.integers(n_objects))]
            t0 = time.perf_counter()
            est.covariance(oid)
            cov_one.append(time.perf_counter() - t0)
        if f % 10 == 5:
            t0 = time.perf_counter()
            est.belief()
            cov_all.append(time.perf_counter() - t0)
    ms = np.array(times) * 1e3
    return {
        "objects": n_objects,
        "frames": n_frames,
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "median_detections": float(np.median(n_det)),
        "mean_detections": float(np.mean(n_det)),
        "marginal_queries_per_frame": est.stats["marginal_queries"] / n_frames,
        "covariance_one_median_ms": float(np.median(cov_one) * 1e3) if cov_one else float("nan"),
        "belief_all_median_ms": float(np.median(cov_all) * 1e3) if cov_all else float("nan"),
    }


def long_stream(n_frames: int, seed: int, minute_frames: int = 600, relocate_every_s: float = 20.0,
                checkpoint_frame: int | None = None) -> dict:
    """A CleanUp-like stream: 100 objects, one relocated every ``relocate_every_s`` seconds, the robot patrolling."""
    rng = np.random.default_rng(seed)
    ids, classes, pos, extent = make_scene(100, rng)
    sensor = SyntheticSensorParams(max_range_m=4.0, false_positives_per_frame=0.3, bias_sigma_m=0.02)
    cam = SyntheticCamera(sensor, classes, rng, ids)
    est = FactorGraphEstimator(FactorGraphParams())
    est.initialize(BeliefState.from_arrays(ids, classes, pos, np.tile(np.eye(3) * 0.05**2, (100, 1, 1))))
    checkpoint_frame = 5 * minute_frames if checkpoint_frame is None else checkpoint_frame
    every = max(int(relocate_every_s * 10), 1)
    times = np.empty(n_frames)
    rss = {}
    n_correct = n_attr = 0
    max_factors = 0
    w, h = extent
    for f in range(n_frames):
        if f and f % every == 0:
            k = int(rng.integers(len(ids)))
            pos[k] = rng.uniform([0.0, 0.0, 0.4], [w, h, 1.1])
        t = 0.1 * f
        obs, sv = cam.observe(pos, camera_path(f, extent, rng), t)
        t0 = time.perf_counter()
        r = est.update(obs, t, sv)
        times[f] = time.perf_counter() - t0
        for o, (oid, _) in zip(obs, r.assignments):
            if o.source_id is not None:
                n_attr += 1
                n_correct += oid == o.source_id
        max_factors = max(max_factors, est.graph_size()[0])
        if f + 1 == checkpoint_frame:
            rss["checkpoint"] = rss_bytes()
    rss["end"] = rss_bytes()
    ms = times * 1e3
    n_min = max(n_frames // minute_frames, 1)
    per_minute = [float(np.median(ms[i * minute_frames:(i + 1) * minute_frames])) for i in range(n_min)]
    start = min(5, n_min - 1) if n_min > 1 else 0
    tail = per_minute[start:]
    slope = float(np.polyfit(np.arange(len(tail)), tail, 1)[0]) if len(tail) >= 2 else 0.0
    growth = (rss["end"] - rss["checkpoint"]) / rss["checkpoint"] if rss.get("checkpoint") else float("nan")
    return {
        "frames": n_frames,
        "simulated_minutes": n_frames / minute_frames,
        "median_ms": float(np.median(ms)),
        "per_minute_median_ms": per_minute,
        "trend_ms_per_minute": slope,
        "first_vs_last_median_ms": [tail[0], tail[-1]],
        "rss_checkpoint_frame": checkpoint_frame,
        "rss_checkpoint_mb": rss.get("checkpoint", 0) / 2**20,
        "rss_end_mb": rss["end"] / 2**20,
        "rss_growth": growth,
        "max_window_factors": max_factors,
        "relocations_judged": est.stats["relocations"],
        "identity_accuracy": n_correct / max(n_attr, 1),
        "stats": dict(est.stats),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few hundred frames (smoke run)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_factor_graph.json")
    args = parser.parse_args(argv)
    n_frames = 120 if args.quick else 600
    result = {
        "quick": bool(args.quick),
        "machine": platform.platform(),
        "python": platform.python_version(),
        "targets": {"median_ms_100": TARGET_100_MS, "median_ms_1000": TARGET_1000_MS,
                    "rss_growth": TARGET_RSS_GROWTH},
        "update_100": time_updates(100, n_frames, args.seed),
        "update_1000": time_updates(1000, n_frames, args.seed + 1),
    }
    if args.quick:
        result["stream"] = long_stream(300, args.seed + 2, minute_frames=60, checkpoint_frame=60)
    else:
        result["stream"] = long_stream(36000, args.seed + 2)
    u1, u2, s = result["update_100"], result["update_1000"], result["stream"]
    print(f"100 objects:   median {u1['median_ms']:.2f} ms/frame ({u1['median_detections']:.0f} detections), "
          f"target <= {TARGET_100_MS} ms")
    print(f"1000 objects:  median {u2['median_ms']:.2f} ms/frame ({u2['median_detections']:.0f} detections), "
          f"target <= {TARGET_1000_MS} ms")
    print(f"stream: {s['frames']} frames, median {s['median_ms']:.2f} ms, trend {s['trend_ms_per_minute']:+.4f} ms/min, "
          f"RSS {s['rss_checkpoint_mb']:.1f} -> {s['rss_end_mb']:.1f} MB ({100 * s['rss_growth']:+.1f} %), "
          f"identity accuracy {s['identity_accuracy']:.3f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Speed and accuracy of the perception back ends on simulator frames (issue 4).

For each back end (ground truth, noise model ``paper_like`` and ``hard``) over
the robot frames of one simulated episode (320 x 240):

* median wall-clock and CPU milliseconds per ``perceive`` call (soft target:
  <= 20 ms wall, i.e. well inside a 10 Hz frame budget; the CPU time is the
  figure to trust on a shared machine);
* observations and person sightings per frame;
* object accuracy: median distance of the observation to the object's true
  centre, and the fraction of true centres inside the observation's 99 %
  ellipse (calibration of the partial-view covariance);
* person accuracy: median gaze error (torso-plane sightings) and median
  position error (floor plane) against the simulator's true pose.

Run ``python benchmarks/bench_perception.py`` (``--quick`` for a smoke run).
Prints medians and writes ``benchmarks/results/bench_perception.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tmm_prob.perception import GroundTruthPerception, NoiseModelPerception  # noqa: E402
from tmm_prob.perception.person import TORSO  # noqa: E402

TARGET_MS_PER_FRAME = 20.0
CHI2_3_99 = 11.344867


def _angle_deg(a: float, b: float) -> float:
    return float(np.degrees(abs(np.angle(np.exp(1j * (a - b))))))


def evaluate(perception, steps) -> dict:
    """Time ``perception`` on every step's robot frame and score its output against the true state."""
    times, cpu, n_obs, n_sight, centre_err, inside, gaze_err, pos_err = [], [], [], [], [], [], [], []
    for step in steps:
        frame = step.robot_frame
        if getattr(frame, "T_world_cam_true", None) is None:
            # the simulator's true camera pose, so that keypoints are drawn where the renderer put them
            frame = dataclasses.replace(frame, T_world_cam_true=step.robot_T_world_cam)
        t0, c0 = time.perf_counter(), time.process_time()
        obs, sightings = perception.perceive(frame)
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        n_obs.append(len(obs))
        n_sight.append(len(sightings))
        truth = {o.id: o.mean for o in step.true_state.objects()}
        for o in obs:
            if o.source_id is None:
                continue
            e = truth[o.source_id] - o.mean
            centre_err.append(float(np.linalg.norm(e)))
            inside.append(float(e @ np.linalg.solve(o.cov, e)) < CHI2_3_99)
        for s in sightings:
            pos_err.append(float(np.linalg.norm(s.position[:2] - [step.person_pose.x, step.person_pose.y])))
            if np.all(np.isfinite(s.keypoints[list(TORSO)]), axis=1).sum() >= 3:
                gaze_err.append(_angle_deg(s.heading, step.person_pose.yaw))

    def med(x):
        return float(np.median(x)) if len(x) else None

    return {
        "median_ms_per_frame": med(times),
        "median_cpu_ms_per_frame": med(cpu),
        "p90_ms_per_frame": float(np.percentile(times, 90)),
        "observations_per_frame": float(np.mean(n_obs)),
        "sightings_per_frame": float(np.mean(n_sight)),
        "object_centre_error_median_m": med(centre_err),
        "object_centre_inside_99pct_ellipse": float(np.mean(inside)) if inside else None,
        "gaze_error_median_deg": med(gaze_err),
        "gaze_error_p90_deg": float(np.percentile(gaze_err, 90)) if gaze_err else None,
        "person_position_error_median_m": med(pos_err),
        "n_frames": len(steps),
        "stats": dict(perception.stats),
    }


def run(quick: bool = False, seed: int = 0) -> dict:
    from tmm_prob.sim import simulate

    duration, rate = (6.0, 2.0) if quick else (60.0, 5.0)
    t0 = time.perf_counter()
    episode = simulate("ParentsAreOut", seed=seed, duration_s=duration, rate_hz=rate)
    sim_s = time.perf_counter() - t0
    backends = {
        "ground_truth": GroundTruthPerception(),
        "paper_like": NoiseModelPerception("paper_like", rng=seed),
        "hard": NoiseModelPerception("hard", rng=seed),
    }
    cam = episode.steps[0].robot_frame.camera
    result = {
        "benchmark": "bench_perception",
        "quick": quick,
        "seed": seed,
        "image": [cam.width, cam.height],
        "episode": {"scenario": "ParentsAreOut", "duration_s": duration, "rate_hz": rate, "simulate_s": sim_s},
        "target_ms_per_frame": TARGET_MS_PER_FRAME,
        "backends": {name: evaluate(p, episode.steps) for name, p in backends.items()},
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
    }
    result["meets_target"] = all(
        b["median_ms_per_frame"] <= TARGET_MS_PER_FRAME for b in result["backends"].values()
    )
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short episode (smoke run)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_perception.json")
    args = parser.parse_args(argv)
    result = run(args.quick, args.seed)
    for name, b in result["backends"].items():
        print(
            f"{name:>12}: {b['median_ms_per_frame']:.1f} ms/frame (p90 {b['p90_ms_per_frame']:.1f}, "
            f"CPU {b['median_cpu_ms_per_frame']:.1f}), "
            f"{b['observations_per_frame']:.1f} obs/frame, centre error {b['object_centre_error_median_m']}, "
            f"99% ellipse coverage {b['object_centre_inside_99pct_ellipse']}, "
            f"gaze error {b['gaze_error_median_deg']} deg, position error {b['person_position_error_median_m']} m"
        )
    print(f"target <= {TARGET_MS_PER_FRAME} ms/frame: {'met' if result['meets_target'] else 'NOT met'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

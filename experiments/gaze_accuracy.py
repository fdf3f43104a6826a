"""How far a sighting's gaze is from where the person's head points: the torso normal, and the line through the ears.

Every person sighting carries a gaze: the normal of the plane through the shoulders and hips (the torso), or,
without a torso plane, the head-direction fallback (:func:`~tmm_prob.perception.person.sighting_from_keypoints`).
The simulated person turns the head relative to the torso (a sweep of up to 0.6 rad while standing, 0.4 rad while
walking), so even a perfect torso normal misses where the eyes point.  This script measures, per sighting of the
robot's camera on ParentsAreOut episodes, the floor-plane angle between the true head direction (the person's
camera) and

* ``torso``: the sighting's gaze (the perception's own: torso normal or fallback);
* ``torso vs body``: the same gaze against the true torso direction (how well the torso itself is measured);
* ``ear line``: the direction perpendicular to the line from the right to the left ear, from the keypoints the
  perception lifts with depth — where both ears are lifted.  The simulator's head is a box with the ears on its
  sides, so from behind the far ear hides behind the back of the head at the default occlusion tolerance;
  ``--ear-tolerance`` raises the face keypoints' tolerance (``PersonParams.face_occlusion_tol_m``) to count an
  ear seen past the back of the head as visible, as a detector of real ears would.

Usage::

    python experiments/gaze_accuracy.py --seeds 0-3                 # training seeds
    python experiments/gaze_accuracy.py --seeds 20-39 --out results/gaze_accuracy_eval --readme-block gaze_accuracy
    python experiments/gaze_accuracy.py --quick

Prints a Markdown table (median and 90th percentile of the absolute angle, degrees) and writes ``summary.json``
under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, Path(__file__).resolve().parent):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from tmm_prob.cli.common import parse_seeds  # noqa: E402
from tmm_prob.perception import GroundTruthPerception, NoiseModelPerception, PersonParams  # noqa: E402
from tmm_prob.perception.ground_truth import GroundTruthParams  # noqa: E402
from tmm_prob.perception.person import LEFT_EAR, RIGHT_EAR  # noqa: E402
from tmm_prob.sim.simulator import SimParams, simulate  # noqa: E402
from tmm_prob.world.geometry import yaw_of  # noqa: E402

#: The measured directions (rows of the table).
MEASURES = ("torso", "torso vs body", "ear line")


def wrap(a: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + math.pi) % (2 * math.pi) - math.pi


def ear_line_yaw(keypoints_world: np.ndarray) -> float | None:
    """Floor yaw of the direction perpendicular to the right-to-left ear line (forward for a person whose left is
    +90 degrees from forward), or None unless both ears are lifted."""
    P = np.asarray(keypoints_world, dtype=float)
    if not (np.all(np.isfinite(P[LEFT_EAR])) and np.all(np.isfinite(P[RIGHT_EAR]))):
        return None
    lat = P[LEFT_EAR] - P[RIGHT_EAR]
    if math.hypot(lat[0], lat[1]) < 1e-6:
        return None
    return math.atan2(-lat[0], lat[1])  # the lateral axis turned by -90 degrees


def measure_episode(seed: int, duration_s: float, ear_tolerance_m: float, household: str = "default") -> dict:
    """Per perception back end, the angle errors (radians) of every sighting of one episode."""
    ep = simulate("ParentsAreOut", seed=seed, household=household, duration_s=duration_s, rate_hz=10.0,
                  params=SimParams())
    backends = {"ground_truth": GroundTruthPerception(), "paper_like": NoiseModelPerception("paper_like", rng=seed)}
    # the ear line from the ground-truth back end with the face keypoints' occlusion tolerance raised
    ears = GroundTruthPerception(GroundTruthParams(person=replace(PersonParams(), face_occlusion_tol_m=ear_tolerance_m)))
    out: dict = {}
    for name, perception in backends.items():
        err = {m: [] for m in MEASURES}
        n = 0
        for st in ep.steps:
            _, sightings = perception.perceive(st.robot_frame)
            head = yaw_of(st.person_T_world_cam)
            body = st.person_pose.yaw
            for s in sightings:
                n += 1
                if s.gaze is not None and np.all(np.isfinite(s.gaze)):
                    g = math.atan2(s.gaze[1], s.gaze[0])
                    err["torso"].append(float(wrap(g - head)))
                    err["torso vs body"].append(float(wrap(g - body)))
            if name == "ground_truth":
                for s in ears.perceive(st.robot_frame)[1]:
                    e = None if s.keypoints is None else ear_line_yaw(s.keypoints)
                    if e is not None:
                        err["ear line"].append(float(wrap(e - head)))
        out[name] = {"sightings": n, "errors_rad": err}
    return out


def summarise(episodes: list[dict]) -> dict:
    """Median and 90th percentile of the absolute errors (degrees) and the counts, per back end and measure."""
    out: dict = {}
    for name in episodes[0]:
        out[name] = {"sightings": int(sum(e[name]["sightings"] for e in episodes))}
        for m in MEASURES:
            errs = np.abs(np.degrees(np.concatenate([e[name]["errors_rad"][m] for e in episodes] or [[]])))
            out[name][m] = ({"n": int(len(errs)), "median_deg": float(np.median(errs)),
                             "p90_deg": float(np.percentile(errs, 90))} if len(errs) else {"n": 0})
    return out


def markdown(summary: dict, command: str, seeds: str, duration_s: float, ear_tolerance_m: float) -> str:
    lines = ["| perception | measure | sightings measured | median [deg] | 90th percentile [deg] |",
             "|---|---|---|---|---|"]
    for name, s in summary.items():
        for m in MEASURES:
            r = s[m]
            if r["n"]:
                lines.append(f"| {name} | {m} | {r['n']} | {r['median_deg']:.1f} "
                             f"| {r['p90_deg']:.1f} |")
    counts = ", ".join(f"{name} {s['sightings']}" for name, s in summary.items())
    lines += ["", f"Sightings: {counts}. Absolute floor-plane angle to the true head direction (`torso vs body`: to the true torso "
                  f"direction); ParentsAreOut, default household, seeds {seeds}, {duration_s:g} s; ear line with face "
                  f"keypoints visible up to {ear_tolerance_m:g} m behind the surface. Generated by `{command}`."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-3"),
                        help="e.g. 0-3 or 1,4,7 (training seeds: 0-9)")
    parser.add_argument("--duration", type=float, default=30.0, help="episode length, seconds")
    parser.add_argument("--ear-tolerance", type=float, default=0.11,
                        help="occlusion tolerance of the face keypoints for the ear line, metres (default 0.11: "
                             "an ear is seen past the back of the head's box)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "gaze_accuracy")
    parser.add_argument("--quick", action="store_true", help="seed 0, 5 s")
    parser.add_argument("--readme-block", default=None, metavar="NAME",
                        help="write the table between <!-- NAME:start --> and <!-- NAME:end --> in README.md")
    args = parser.parse_args(argv)
    if args.ear_tolerance <= 0 or not math.isfinite(args.ear_tolerance):
        parser.error(f"--ear-tolerance must be a positive number of metres, got {args.ear_tolerance!r}")
    seeds, duration = ([0], 5.0) if args.quick else (args.seeds, args.duration)
    contiguous = len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1))
    seeds_text = f"{seeds[0]}-{seeds[-1]}" if contiguous else ",".join(map(str, seeds))
    episodes = [measure_episode(s, duration, args.ear_tolerance) for s in seeds]
    summary = summarise(episodes)
    command = ("python experiments/gaze_accuracy.py " + shlex.join(sys.argv[1:] if argv is None else argv)).strip()
    table = markdown(summary, command, seeds_text, duration, args.ear_tolerance)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps({"seeds": seeds, "duration_s": duration,
                                                       "ear_tolerance_m": args.ear_tolerance, "summary": summary,
                                                       "markdown": table}, indent=1))
    print(table)
    if args.readme_block:
        from _readme import replace_block

        if not replace_block(args.readme_block, table):
            print(f"warning: no <!-- {args.readme_block}:start/end --> markers in README.md; unchanged", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

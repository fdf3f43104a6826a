"""How well the human pipelines' view geometry matches what the simulated person actually saw.

Both human pipelines decide what the person saw with the same geometry — a cone
of ``fov_deg`` x ``vfov_deg`` about a fixed pitch, per-class ranges and a ray
cast on the 2-D sight grid (walls and furniture at least 1.5 m high).  This
script isolates that geometry from everything else: it puts the baseline's
binary cone (:meth:`VisibilityModel.visible`) at the person's *true* head
camera pose at every step and compares it with the simulator's rendered truth
(``visible_to_person``: at least ``min_object_pixels`` pixels of the object in
the person's camera).  Whatever disagreement remains would be there with a
perfect person tracker and a perfect trajectory.

Reported per object category — ``open`` (not inside a sight-blocking
footprint), ``enclosed`` (standing inside one: a shelf, a tall cabinet) below
the eyes, ``enclosed_above_eye`` — and per elevation band:

* per step: ``P(seen | in cone)`` (precision) and ``P(in cone | seen)`` (recall);
* per episode, over the objects moved before the walk (ParentsAreOut): the
  same for "ever in the cone" against "ever seen" — what decides ``β_human``.

The same for the probabilistic pipeline's view under one gaze hypothesis,
:class:`~tmm_prob.human.rendered.RenderedView` (the house mesh and every object as a box of
its class size at ``β_robot``, ray cast; at least ``min_object_pixels``), at the true head
pose and pitch.

Usage::

    python experiments/visibility_reliability.py --seeds 0-9 --out results/visibility_reliability
    python experiments/visibility_reliability.py --seeds 0-9 --readme-block visibility   # the README table
    python experiments/visibility_reliability.py --quick

Writes ``summary.json`` (with the configuration) under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "experiments"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from human_inference_acceptance import _seeds, class_ranges, person_params, sight_grid  # noqa: E402

from tmm_prob.experiments import class_sizes_m  # noqa: E402
from tmm_prob.human.rendered import RenderedView, RenderedViewParams  # noqa: E402
from tmm_prob.human.visibility import VisibilityModel  # noqa: E402
from tmm_prob.sim.simulator import SimParams, simulate  # noqa: E402
from tmm_prob.world.geometry import yaw_of  # noqa: E402

log = logging.getLogger("visibility_reliability")

#: Elevation bands of the object seen from the eye, degrees.
ELEVATION_BANDS = ((-90.0, -20.0), (-20.0, -10.0), (-10.0, -5.0), (-5.0, 0.0), (0.0, 90.0))
CATEGORIES = ("open", "enclosed", "enclosed_above_eye")


def run_seed(seed: int, duration_s: float = 60.0) -> dict:
    """Counts for one simulated ParentsAreOut episode (see the module docstring)."""
    sim = SimParams()
    ep = simulate("ParentsAreOut", seed=seed, duration_s=duration_s, rate_hz=10.0, params=sim)
    camera = ep.steps[0].person_frame.camera
    sgrid = sight_grid(ep.household, ep.grid.resolution)
    ranges = class_ranges(camera, sim.min_object_pixels)
    params = person_params(camera, sim, "ground_truth")
    model = VisibilityModel(sgrid, params.visibility)
    ids = ep.object_ids
    index = {oid: k for k, oid in enumerate(ids)}
    pos = ep.initial_robot_belief.positions(ids)  # ParentsAreOut: nothing moves later
    obj_range = np.array([ranges.get(ep.initial_robot_belief[oid].cls, params.visibility.range_m) for oid in ids])
    enclosed = np.asarray(sgrid.is_blocked(pos[:, :2]), dtype=bool)
    moved = ep.moved_mask()
    view = RenderedView(ep.household.static_mesh(), camera, class_sizes_m(),
                        RenderedViewParams(min_pixels=sim.min_object_pixels))
    view.set_objects(pos, [ep.initial_robot_belief[oid].cls for oid in ids])
    all_pairs = (np.zeros(len(ids), dtype=int), np.arange(len(ids)))
    rend_cat = {c: {"tp": 0, "fp": 0, "fn": 0} for c in CATEGORIES}
    ever_rend = np.zeros(len(ids), dtype=bool)
    per_cat = {c: {"tp": 0, "fp": 0, "fn": 0} for c in CATEGORIES}
    per_band = {f"{lo:g}..{hi:g}": {"tp": 0, "fp": 0, "fn": 0} for lo, hi in ELEVATION_BANDS}
    ever_cone = np.zeros(len(ids), dtype=bool)
    ever_seen = np.zeros(len(ids), dtype=bool)
    above_ever = np.zeros(len(ids), dtype=bool)
    for st in ep.steps:
        T = st.person_T_world_cam
        eye = T[:3, 3]
        cone = model.visible(eye[None], np.array([yaw_of(T)]), pos, object_range_m=obj_range)[0]
        pitch = float(np.arcsin(np.clip(T[2, 2], -1.0, 1.0)))  # the optical axis' elevation
        rend = view.views(eye[None], np.array([yaw_of(T)]), np.zeros((1, 1)), np.full((1, 1), pitch),
                          *all_pairs)[0]
        ever_rend |= rend
        seen = np.zeros(len(ids), dtype=bool)
        seen[[index[oid] for oid in st.visible_to_person]] = True
        above = pos[:, 2] > eye[2]
        above_ever |= above & (cone | seen)
        ever_cone |= cone
        ever_seen |= seen
        cat = np.where(~enclosed, 0, np.where(above, 2, 1))
        elev = np.degrees(np.arctan2(pos[:, 2] - eye[2], np.hypot(pos[:, 0] - eye[0], pos[:, 1] - eye[1])))
        for key, mask in (("tp", cone & seen), ("fp", cone & ~seen), ("fn", ~cone & seen)):
            for c, name in enumerate(CATEGORIES):
                per_cat[name][key] += int((mask & (cat == c)).sum())
            for lo, hi in ELEVATION_BANDS:
                per_band[f"{lo:g}..{hi:g}"][key] += int((mask & (elev >= lo) & (elev < hi)).sum())
        for key, mask in (("tp", rend & seen), ("fp", rend & ~seen), ("fn", ~rend & seen)):
            for c, name in enumerate(CATEGORIES):
                rend_cat[name][key] += int((mask & (cat == c)).sum())
    episode, episode_rend = {}, {}
    ecat = np.where(~enclosed, 0, np.where(above_ever, 2, 1))
    for c, name in enumerate(CATEGORIES):
        m = moved & (ecat == c)
        for out, ever in ((episode, ever_cone), (episode_rend, ever_rend)):
            out[name] = {"tp": int((m & ever & ever_seen).sum()), "fp": int((m & ever & ~ever_seen).sum()),
                         "fn": int((m & ~ever & ever_seen).sum()), "n_objects": int(m.sum())}
    return {"seed": seed, "duration_s": duration_s, "n_objects": len(ids), "n_enclosed": int(enclosed.sum()),
            "n_moved": int(moved.sum()),
            "per_step": per_cat, "per_step_by_elevation": per_band, "per_episode_moved": episode,
            "per_step_rendered": rend_cat, "per_episode_moved_rendered": episode_rend}


def _rates(c: dict) -> dict:
    tp, fp, fn = c["tp"], c["fp"], c["fn"]
    return {**c, "precision": tp / (tp + fp) if tp + fp else float("nan"),
            "recall": tp / (tp + fn) if tp + fn else float("nan")}


def summarise(rows: list[dict]) -> dict:
    """Counts summed over seeds, with precision and recall per group."""
    out = {}
    for table in ("per_step", "per_step_by_elevation", "per_episode_moved", "per_step_rendered",
                  "per_episode_moved_rendered"):
        groups = rows[0][table]
        out[table] = {g: _rates({k: sum(r[table][g][k] for r in rows) for k in rows[0][table][g]}) for g in groups}
    return out


def markdown(summary: dict, seeds: list[int], command: str) -> str:
    """The summary as a Markdown table, with the command that produced it."""
    lines = [f"Baseline cone at the person's true head pose vs the rendered truth, ParentsAreOut, seeds "
             f"{seeds[0]}-{seeds[-1]} ({len(seeds)}); `{command}`.", "",
             "| group | per step: P(seen \\| in cone) | P(in cone \\| seen) | moved objects over the episode: "
             "P(seen \\| in cone) | P(in cone \\| seen) |", "|---|---|---|---|---|"]
    for g in CATEGORIES:
        s, e = summary["per_step"][g], summary["per_episode_moved"][g]
        lines.append(f"| {g} | {s['precision']:.3f} | {s['recall']:.3f} | {e['precision']:.3f} | {e['recall']:.3f} |")
    for g, s in summary["per_step_by_elevation"].items():
        lines.append(f"| elevation {g}° | {s['precision']:.3f} | {s['recall']:.3f} | | |")
    lines += ["", "The probabilistic pipeline's view under one gaze hypothesis (`RenderedView`: the house mesh and the "
              "objects as boxes of their class sizes, ray cast), at the same true head poses and pitches:", "",
              "| group | per step: P(seen \\| in view) | P(in view \\| seen) | moved objects over the episode: "
              "P(seen \\| in view) | P(in view \\| seen) |", "|---|---|---|---|---|"]
    for g in CATEGORIES:
        s, e = summary["per_step_rendered"][g], summary["per_episode_moved_rendered"][g]
        lines.append(f"| {g} | {s['precision']:.3f} | {s['recall']:.3f} | {e['precision']:.3f} | {e['recall']:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9", help="e.g. 0-9 or 1,4,7")
    parser.add_argument("--duration", type=float, default=60.0, help="episode length, seconds")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "visibility_reliability")
    parser.add_argument("--quick", action="store_true", help="one seed, 8 s")
    parser.add_argument("--readme-block", metavar="NAME", help="also write the table into this README block")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    seeds = [0] if args.quick else _seeds(args.seeds)
    duration = 8.0 if args.quick else args.duration
    t0 = time.time()
    rows = []
    for seed in seeds:
        rows.append(run_seed(seed, duration))
        log.info("seed %d done (%.0f s)", seed, time.time() - t0)
    summary = summarise(rows)
    command = "python experiments/visibility_reliability.py " + " ".join(argv if argv is not None else sys.argv[1:])
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(
        {"config": {"seeds": seeds, "duration_s": duration, "command": command.strip()}, "summary": summary,
         "per_seed": rows}, indent=2))
    text = markdown(summary, seeds, command.strip())
    print(text)
    if args.readme_block:
        from _readme import replace_block

        if not replace_block(args.readme_block, text):
            log.warning("README has no block %r; nothing written", args.readme_block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

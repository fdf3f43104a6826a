"""Write the README's acceptance block from the outputs of the two acceptance experiments.

    python experiments/robot_estimator_acceptance.py --seeds 0-9 --perception ground_truth
    python experiments/robot_estimator_acceptance.py --seeds 0-9 --perception paper_like
    python experiments/robot_estimator_acceptance.py --scenario StaticWalkthrough --seeds 0-4
    python experiments/human_inference_acceptance.py --seeds 10-19 --modes astar,ground_truth,none
    python experiments/human_inference_acceptance.py --seeds 10-14 --gaze-hypotheses 0 --out results/human_inference_k0
    python experiments/human_inference_acceptance.py --seeds 10-14 --no-surface --out results/human_inference_nosurf
    python experiments/human_inference_acceptance.py --seeds 10-14 --cone --out results/human_inference_cone
    python experiments/acceptance_readme.py [--human-dirs results/human_inference ...]

Reads the ``summary*.json`` / ``per_seed.csv`` files those scripts wrote under
``results/`` and rewrites the ``acceptance`` block of the README; nothing is
typed in by hand.  Missing inputs are reported as such.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))

from _readme import replace_block  # noqa: E402


def robot_section(d: Path) -> list[str]:
    lines = ["**Robot estimator** (`experiments/robot_estimator_acceptance.py`; identical observations to both "
             "estimators; the starting map perturbed by N(0, 5 cm) and given that covariance):", "",
             "| scenario | perception | seeds | final SMCC(β_r, β_true) factor graph [m] | Algorithm 1 [m] | "
             "tracked objects inside 95 % ellipse | mean NEES | largest SMCC rise, factor graph [m] |",
             "|---|---|---|---|---|---|---|---|"]
    found = False
    for f in sorted(d.glob("summary_*.json")):
        s = json.loads(f.read_text())
        c = s["config"]
        seeds = c["seeds"]
        lines.append(f"| {c['scenario']} | {c['perception']} | {min(seeds)}-{max(seeds)} | {s['mean_smcc_fg']:.3f} | "
                     f"{s['mean_smcc_det']:.3f} | {s['pooled_coverage95_tracked']:.3f} | "
                     f"{s['mean_nees_tracked']:.1f} | {s['max_rise_fg']:.3f} |")
        found = True
    if not found:
        lines.append("| *(no results yet)* | | | | | | | |")
    return lines


def _human_rows(dirs: list[Path]) -> list[dict]:
    rows = []
    for d in dirs:
        p = d / "per_seed.csv"
        if p.exists():
            with open(p) as fh:
                rows += list(csv.DictReader(fh))
    return rows


def variant_line(dirs: list[Path], what: str) -> list[str]:
    """The A* acceptance of a variant of the probabilistic pipeline (``what`` describes it), if it was run."""
    rows = [r for r in _human_rows(dirs) if r["mode"] == "astar"]
    if not rows:
        return []
    seeds = sorted(int(r["seed"]) for r in rows)
    prob = np.mean([float(r["smcc_prob_mean"]) for r in rows])
    det = np.mean([float(r["smcc_det_mean"]) for r in rows])
    return ["", f"{what}, A*, seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}): {prob:.3f} vs {det:.3f} m, "
                f"ratio {prob / det:.2f}."]


def independent_line(dirs: list[Path]) -> list[str]:
    """The same acceptance with every path sample an independent chance (``--gaze-hypotheses 0``), if run."""
    return variant_line(dirs, "Without the gaze hypotheses (`--gaze-hypotheses 0`: every path sample an independent "
                              "chance to notice an object, all else the same)")


def cone_line(dirs: list[Path]) -> list[str]:
    """The same acceptance with the baseline's cone under each gaze hypothesis (``--cone``), if run."""
    return variant_line(dirs, "With the baseline's cone under each gaze hypothesis instead of the view rendered from "
                              "the house mesh (`--cone`, all else the same)")


def no_surface_line(dirs: list[Path]) -> list[str]:
    """The same acceptance with seen objects placed at their centres (``--no-surface``), if run."""
    return variant_line(dirs, "Without the visible-surface placement (`--no-surface`: a seen object placed at its "
                              "`β_robot` centre, as the baseline does, all else the same)")


def human_section(dirs: list[Path], independent_dirs: list[Path] | None = None,
                  no_surface_dirs: list[Path] | None = None, cone_dirs: list[Path] | None = None) -> list[str]:
    rows = _human_rows(dirs)
    lines = ["**Human belief inference** (`experiments/human_inference_acceptance.py`; ground-truth perception, one "
             "robot factor graph feeding both human pipelines the same sightings; SMCC averaged over the episode "
             "at 1 Hz; Brier score of p_seen against \"the person saw the object after it moved\"):", "",
             "| trajectory | seeds | SMCC(β̂_h, β_h) probabilistic [m] | deterministic [m] | ratio (target ≤ 0.85) | "
             "Brier probabilistic | Brier deterministic | coverage of β_h in the 95 % region |",
             "|---|---|---|---|---|---|---|---|"]
    if not rows:
        return lines + ["| *(no results yet)* | | | | | | | |"]
    for mode in dict.fromkeys(r["mode"] for r in rows):
        sub = [r for r in rows if r["mode"] == mode]
        seeds = sorted(int(r["seed"]) for r in sub)
        get = lambda k: np.array([float(r[k]) for r in sub])  # noqa: E731
        prob, det = get("smcc_prob_mean"), get("smcc_det_mean")
        lines.append(f"| {mode} | {seeds[0]}-{seeds[-1]} ({len(seeds)}) | {prob.mean():.3f} | {det.mean():.3f} | "
                     f"{prob.mean() / det.mean():.2f} | {get('brier_prob').mean():.3f} | {get('brier_det').mean():.3f} | "
                     f"{get('coverage95_final').mean():.3f} |")
    astar = [r for r in rows if r["mode"] == "astar"]
    per_seed = ", ".join(f"{int(r['seed'])}: {float(r['smcc_prob_mean']):.3f} / {float(r['smcc_det_mean']):.3f}"
                         for r in sorted(astar, key=lambda r: int(r["seed"])))
    lines += ["", f"Per seed (A*, probabilistic / deterministic, m): {per_seed}."]
    return (lines + cone_line(cone_dirs or []) + no_surface_line(no_surface_dirs or [])
            + independent_line(independent_dirs or []))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot-dir", type=Path, default=ROOT / "results" / "robot_estimator")
    ap.add_argument("--human-dirs", type=Path, nargs="+",
                    default=[ROOT / "results" / "human_inference", ROOT / "results" / "human_inference_b"])
    ap.add_argument("--independent-dirs", type=Path, nargs="+",
                    default=[ROOT / "results" / "human_inference_k0", ROOT / "results" / "human_inference_k0_b"],
                    help="outputs of the acceptance run with --gaze-hypotheses 0 (skipped where absent)")
    ap.add_argument("--no-surface-dirs", type=Path, nargs="+",
                    default=[ROOT / "results" / "human_inference_nosurf", ROOT / "results" / "human_inference_nosurf_b"],
                    help="outputs of the acceptance run with --no-surface (skipped where absent)")
    ap.add_argument("--cone-dirs", type=Path, nargs="+",
                    default=[ROOT / "results" / "human_inference_cone", ROOT / "results" / "human_inference_cone_b"],
                    help="outputs of the acceptance run with --cone (skipped where absent)")
    args = ap.parse_args(argv)
    text = "\n".join(robot_section(args.robot_dir) + [""]
                     + human_section(args.human_dirs, args.independent_dirs, args.no_surface_dirs, args.cone_dirs))
    print(text)
    replace_block("acceptance", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Probabilistic vs deterministic over seeds: the README's comparison table.

    python experiments/compare_seeds.py [--seeds 0-9] [--workers 2] [--out results/compare]

For each seed one ParentsAreOut episode (default household, 60 s) feeds both
estimators with ground-truth perception and with the ``paper_like`` noise
model (misses, false positives, confusion, depth and keypoint noise), all on
identical frames.  Writes ``summary.csv/.parquet/.json`` and ``table.md``
under ``--out`` and rewrites the ``comparison`` block of the README.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))

from _readme import replace_block  # noqa: E402

from tmm_prob.cli.common import parse_seeds, run_jobs  # noqa: E402
from tmm_prob.experiments import ESTIMATORS, RunConfig, Variant, make_jobs, save_rows  # noqa: E402
from tmm_prob.report import aggregate, markdown_table  # noqa: E402

METRICS = {
    "mean_smcc_inference": "mean SMCC(β̂_h, β_h) [m]",
    "final_smcc_inference": "final SMCC(β̂_h, β_h) [m]",
    "final_smcc_robot": "final SMCC(β_r, β_true) [m]",
    "final_coverage_robot": "coverage β_r (95 %)",
    "final_coverage_human": "coverage β̂_h (95 %)",
}


def comparison_table(rows: list[dict]) -> str:
    """Mean ± std over seeds per perception and estimator, and the per-seed ratio of inference errors."""
    lines = []
    heads = ["perception", "estimator", *METRICS.values()]
    cells = []
    for det in dict.fromkeys(r["detection"] for r in rows):
        for est in ESTIMATORS:
            sub = [r for r in rows if r["detection"] == det and r["estimator"] == est]
            row = [det, est]
            for key in METRICS:
                a = aggregate(sub, ("estimator",), key)[0]
                row.append("–" if a["n"] == 0 else f"{a['mean']:.3f} ± {a['std']:.3f}")
            cells.append(row)
    lines.append(markdown_table(heads, cells))
    lines.append("")
    for det in dict.fromkeys(r["detection"] for r in rows):
        by_seed = {}
        for r in rows:
            if r["detection"] == det:
                by_seed.setdefault(r["seed"], {})[r["estimator"]] = r["mean_smcc_inference"]
        ratios = {s: v["factor_graph"] / v["deterministic"] for s, v in sorted(by_seed.items()) if len(v) == 2}
        per_seed = ", ".join(f"{s}: {q:.2f}" for s, q in ratios.items())
        lost = [s for s, q in ratios.items() if q > 1.0]
        worst = max(ratios, key=ratios.get) if ratios else None
        lines.append(f"- {det}: mean inference error ratio factor_graph / deterministic = "
                     f"{np.mean(list(ratios.values())):.3f} over {len(ratios)} seeds; seeds lost (ratio > 1): "
                     f"{len(lost)} of {len(ratios)}" + (f", worst seed {worst} at {ratios[worst]:.2f}" if lost else "")
                     + f" (per seed {per_seed})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-9"))
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--perception", nargs="+", default=None,
                    help="perception back ends (default ground_truth noise_model:paper_like); with --from-results, "
                         "only these rows of the saved run go into the table")
    ap.add_argument("--provenance", default="",
                    help="with --from-results: how the saved run was made, written into the README block")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--out", default=str(ROOT / "results" / "compare"))
    ap.add_argument("--no-readme", action="store_true")
    ap.add_argument("--from-results", action="store_true",
                    help="rebuild the table (and the README block) from --out's summary, without running")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.from_results:
        from tmm_prob.experiments import load_rows

        rows = load_rows(args.out).to_dict("records")
        if args.perception:
            rows = [r for r in rows if r["detection"] in args.perception]
            if not rows:
                ap.error(f"--out {args.out} has no rows of --perception {' '.join(args.perception)}")
        text = comparison_table(rows)
        print(text)
        if not args.no_readme:
            seeds = sorted({int(r["seed"]) for r in rows})
            span = f"{seeds[0]}-{seeds[-1]}"
            only = f" --perception {' '.join(args.perception)}" if args.perception else ""
            replace_block("comparison", "\n".join([
                f"ParentsAreOut, default household, seeds {span}, mean ± std over seeds; "
                + (args.provenance or f"produced by `python experiments/compare_seeds.py --seeds {span}`")
                + f" (table rebuilt with `--from-results{only}`).",
                "",
                text,
            ]))
        return 0
    args.perception = args.perception or ["ground_truth", "noise_model:paper_like"]
    base = RunConfig(duration_s=args.duration, curve_every=2, metrics_every=10, expected_smcc_samples=32)
    # one job per seed: one simulated episode feeds every perception x estimator variant
    jobs = make_jobs(base, [Variant(e, det, det, "astar") for det in args.perception for e in ESTIMATORS], args.seeds)
    rows, errors = run_jobs(jobs, args, "compare")
    for e in errors:
        print("failed:", e)
    out = Path(args.out)
    save_rows(rows, out)
    text = comparison_table(rows)
    (out / "table.md").write_text(text + "\n")
    print(text)
    wall = time.perf_counter() - t0
    seeds = f"{min(args.seeds)}-{max(args.seeds)}"
    if not args.no_readme:
        replace_block("comparison", "\n".join([
            f"ParentsAreOut, default household, seeds {seeds}, mean ± std over seeds; produced by "
            f"`python experiments/compare_seeds.py --seeds {seeds}` ({wall / 60:.0f} min on this 2-core machine).",
            "",
            text,
        ]))
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())

"""The paper's ablation table (detection × pose × trajectory), both estimators side by side.

    python experiments/ablation_table.py [--seeds 0-4] [--workers 2] [--out results/ablation] [--force]

Mean ± std over seeds of the mean inference error SMCC(β̂_human, β_human)
per object over a ParentsAreOut episode.  All 24 variants of a seed run on
one simulated episode.  ``learned`` rows (OWLv2 / a pose network) need model
weights not available here and are not run.  Rewrites the ``ablation``
block of the README.  Every finished episode is saved under ``--out/rows`` at once, so an interrupted run
resumes where it stopped.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))

from _readme import replace_block  # noqa: E402

from tmm_prob.cli.common import parse_seeds, run_jobs  # noqa: E402
from tmm_prob.experiments import RunConfig, ablation_variants, finished_job, make_jobs, save_rows  # noqa: E402
from tmm_prob.report import ablation_table, markdown_table  # noqa: E402


def _episode_seconds(rows_dir: Path, jobs: list) -> float:
    """Sum of the finished episodes' own run times (``timings.total`` of each saved record), seconds."""
    records = (finished_job(rows_dir, job) for job in jobs)
    return sum(float(r.get("timings", {}).get("total", 0.0)) for r in records if r is not None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-4"))
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--out", default=str(ROOT / "results" / "ablation"))
    ap.add_argument("--no-readme", action="store_true")
    ap.add_argument("--force", action="store_true", help="re-run episodes already saved under --out/rows")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    base = RunConfig(duration_s=args.duration, curve_every=10, metrics_every=30, expected_smcc_samples=16)
    jobs = make_jobs(base, ablation_variants(), args.seeds)
    out = Path(args.out)
    rows, errors = run_jobs(jobs, args, "ablation", rows_dir=out / "rows")  # one file per episode: resumable
    for e in errors:
        print("failed:", e)
    save_rows(rows, out)
    heads, cells = ablation_table(rows)
    text = markdown_table(heads, cells)
    (out / "table.md").write_text(text + "\n")
    print(text)
    print(f"this run: {(time.perf_counter() - t0) / 60:.1f} min")
    episode_s = _episode_seconds(out / "rows", jobs)  # what the episodes cost, also when read back from a resume
    seeds = f"{min(args.seeds)}-{max(args.seeds)}"
    if not args.no_readme:
        replace_block("ablation", "\n".join([
            f"Mean inference error SMCC(β̂_human, β_human) per object, averaged over the episode; ParentsAreOut, "
            f"default household, seeds {seeds} (mean ± std over seeds); `noise_model:paper_like` stands in for the "
            f"paper's OWLv2 detection and RTM+MM pose rows. Produced by "
            f"`python experiments/ablation_table.py --seeds {seeds}` ({len(jobs)} episodes of 24 variants, "
            f"{episode_s / 60:.0f} min of episode time on this 2-core machine).",
            "",
            text,
        ]))
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())

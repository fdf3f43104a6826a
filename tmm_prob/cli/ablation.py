"""``tmm-prob ablation``: the paper's ablation — detection × pose × trajectory, both estimators, mean ± std over seeds.

Every combination runs on the same simulated episode per seed (one
simulation feeds all variants).  ``learned`` (OWLv2 + SAM2 + ViTPose) is a
further value of --detection and --pose; it needs the models' weights on this
machine (--model-dir DIR with owlv2/, sam2/ and vitpose/, or the per-model
options), and without them the command refuses, before any work, with one
line naming the missing model and how to obtain it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..experiments import (
    ABLATION_DETECTION,
    ABLATION_POSE,
    TRAJECTORY_MODES,
    SweepInterrupted,
    ablation_variants,
    make_jobs,
    save_rows,
)
from ..io import write_text_atomic
from ..report import ablation_table, markdown_table
from .common import add_episode_args, add_learned_args, check_sweep_out, config_from_args, parse_seeds, run_jobs


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ablation", help="detection x pose x trajectory ablation over seeds", description=__doc__)
    add_episode_args(p, seed=False)
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-2"), help="e.g. 0-9 or 0,3,5 (default 0-2)")
    p.add_argument("--detection", nargs="+", default=list(ABLATION_DETECTION), help="detection back ends")
    p.add_argument("--pose", nargs="+", default=list(ABLATION_POSE), help="person-pose back ends")
    p.add_argument("--trajectory", nargs="+", default=list(TRAJECTORY_MODES), choices=TRAJECTORY_MODES)
    p.add_argument("--workers", type=int, default=None, help="local processes (default: CPUs; 0 = in-process)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="run on a Dask cluster")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder for summary.csv/.parquet/.json, table.md and rows/ (one record per seed; a re-run resumes)")
    p.add_argument("--force", action="store_true", help="rerun seeds that an earlier run into --out finished")
    add_learned_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    base = config_from_args(args, seed=0)
    variants = ablation_variants(args.detection, args.pose, args.trajectory)
    check_sweep_out(args.out)
    out = Path(args.out)
    jobs = make_jobs(base, variants, args.seeds)
    try:
        rows, errors = run_jobs(jobs, args, "ablation", rows_dir=out / "rows")
    except SweepInterrupted as stop:
        save_rows(stop.rows, out)
        print(f"interrupted: {stop.pending} of {len(jobs)} seeds not finished; partial summary in {out}; "
              "run the same command again to resume")
        return 130
    save_rows(rows, out)
    heads, cells = ablation_table(rows)
    text = markdown_table(heads, cells)
    write_text_atomic(out / "table.md", text + "\n")
    print(text)
    for e in errors:
        print(f"failed: {e}")
    return 1 if errors and not rows else 0

"""``tmm-prob sweep``: run episodes over scenarios × households × seeds × estimators, locally or on a Dask cluster.

Every finished episode is saved at once (``OUT/rows/<job>.json`` and its run folder ``OUT/runs/<job>``);
running the same command again resumes, skipping the episodes already finished (``--force`` reruns
them).  Ctrl-C cancels the queued episodes, lets the running ones finish for a few seconds, writes the
partial summary and exits with 130.  A failing episode is recorded with its error and the sweep goes
on; the exit code is then 1.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..experiments import ESTIMATORS, SweepInterrupted, Variant, make_jobs, save_rows
from .common import (
    SCENARIOS,
    add_episode_args,
    add_pipeline_args,
    check_sweep_out,
    config_from_args,
    parse_seeds,
    run_jobs,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="many episodes through a process pool or a Dask cluster", description=__doc__)
    add_episode_args(p, seed=False)
    add_pipeline_args(p)
    p.add_argument("--scenarios", nargs="+", choices=SCENARIOS, default=None, help="default: --scenario")
    p.add_argument("--households", nargs="+", default=None, help="default: --household")
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-3"), help="e.g. 0-9 (default 0-3)")
    p.add_argument("--estimators", nargs="+", choices=ESTIMATORS, default=list(ESTIMATORS))
    p.add_argument("--workers", type=int, default=None, help="local processes (default: CPUs; 0 = in-process)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="run on a Dask cluster")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="sweep folder: summary.*, rows/ (one record per episode) and runs/ (one result folder per episode)")
    p.add_argument("--force", action="store_true", help="rerun episodes that an earlier run into --out finished")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    base = config_from_args(args, seed=0)
    pose = args.pose or args.perception
    variants = [Variant(e, args.perception, pose, args.trajectory) for e in args.estimators]
    check_sweep_out(args.out)
    out = Path(args.out)
    jobs = make_jobs(base, variants, args.seeds, args.scenarios, args.households, out_dir=out / "runs")
    try:
        rows, errors = run_jobs(jobs, args, "sweep", rows_dir=out / "rows")
    except SweepInterrupted as stop:
        paths = save_rows(stop.rows, out)
        print(f"interrupted: {stop.pending} of {len(jobs)} episodes not finished; the partial summary "
              f"({len(stop.rows)} rows) is in {paths[0]}; run the same command again to resume")
        return 130
    paths = save_rows(rows, out)
    print(f"{len(rows)} rows from {len(jobs) - len(errors)} of {len(jobs)} episodes in {paths[0]}")
    for e in errors:
        print(f"failed: {e}")
    return 1 if errors else 0

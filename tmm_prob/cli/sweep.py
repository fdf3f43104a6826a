"""``tmm-prob sweep``: run episodes over scenarios × households × seeds × estimators, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..experiments import ESTIMATORS, Variant, make_jobs, save_rows
from .common import SCENARIOS, add_episode_args, add_pipeline_args, config_from_args, parse_seeds, run_jobs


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
    p.add_argument("--out", required=True, metavar="DIR", help="sweep folder: summary.* and one result folder per job")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    base = config_from_args(args, seed=0)
    pose = args.pose or args.perception
    variants = [Variant(e, args.perception, pose, args.trajectory) for e in args.estimators]
    out = Path(args.out)
    jobs = make_jobs(base, variants, args.seeds, args.scenarios, args.households, out_dir=out / "runs")
    rows, errors = run_jobs(jobs, args, "sweep")
    paths = save_rows(rows, out)
    print(f"{len(rows)} rows from {len(jobs) - len(errors)} of {len(jobs)} episodes in {paths[0]}")
    for e in errors:
        print(f"failed: {e}")
    return 1 if errors else 0

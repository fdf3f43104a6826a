"""``tmm-prob demo``: the main job — simulate the default ParentsAreOut episode, run both estimators, write a report."""

from __future__ import annotations

import argparse

from ..experiments import RESULT_KINDS, RunConfig, default_render_threads, default_sim_process, run_comparison
from ..report import markdown_table, summary_table, write_report
from .common import add_output_args, check_out, progress_bar


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="simulate ParentsAreOut, run both estimators, write a report",
                       description=__doc__)
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="episode length, seconds (default: the scenario's, 60)")
    add_output_args(p, "report folder", default="report")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    config = RunConfig(scenario="ParentsAreOut", seed=args.seed, duration_s=args.duration, curve_every=2, metrics_every=10)
    check_out(args, RESULT_KINDS, config)
    result = run_comparison(config, progress=progress_bar("demo"), render_threads=default_render_threads(),
                            sim_process=default_sim_process())
    out = write_report(result, args.out, overwrite=args.overwrite)
    heads, cells = summary_table(result.summary())
    print(markdown_table(heads, cells))
    print(f"report written to {out}/summary.md ({result.timings['total']:.1f} s)")
    return 0

"""``tmm-prob run`` (one estimator) and ``tmm-prob compare`` (both, side by side): run an episode, save the results."""

from __future__ import annotations

import argparse

from ..experiments import ESTIMATORS, run_variants, Variant
from ..report import markdown_table, summary_table, write_report
from .common import add_episode_args, add_pipeline_args, config_from_args, progress_bar


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run one estimator on a simulated episode", description=__doc__)
    p.add_argument("--estimator", default="factor_graph", choices=ESTIMATORS, help="default factor_graph")
    add_episode_args(p)
    add_pipeline_args(p)
    p.add_argument("--out", required=True, metavar="DIR", help="result folder (created)")
    p.set_defaults(func=run, estimators=None)
    q = sub.add_parser("compare", help="run both estimators on identical inputs and write a report",
                       description=__doc__)
    add_episode_args(q)
    add_pipeline_args(q)
    q.add_argument("--out", required=True, metavar="DIR", help="report folder (created)")
    q.set_defaults(func=run, estimator=None, estimators=ESTIMATORS)


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    pose = args.pose or args.perception
    names = args.estimators or (args.estimator,)
    variants = [Variant(e, args.perception, pose, args.trajectory) for e in names]
    result = run_variants(config, variants, progress=progress_bar(args.command))
    if args.command == "compare":
        out = write_report(result, args.out)
    else:
        out = result.save(args.out)
    heads, cells = summary_table(result.summary())
    print(markdown_table(heads, cells))
    print(f"results in {out}")
    return 0

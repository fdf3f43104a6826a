"""``tmm-prob demo``: the main job — a small end-to-end run that prints SMCC."""

from __future__ import annotations

import argparse

from ..quickstart import run_quickstart


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the end-to-end demo", description=__doc__)
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    r = run_quickstart(seed=args.seed)
    print(f"{r.n_objects} objects, {r.n_moved} moved; deterministic estimator (Algorithm 1)")
    print(f"SMCC per object before updates: {r.smcc_initial:.3f} m")
    print(f"SMCC per object after updates:  {r.smcc_updated:.3f} m")
    return 0

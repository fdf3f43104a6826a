"""The README's demo figure and table: ``tmm-prob demo`` on ParentsAreOut, seed 0, both estimators.

    python experiments/demo_figure.py [--seed 0] [--out results/demo]

Writes the report folder, copies the figure to ``docs/figures/demo.png`` and
rewrites the ``demo`` block of the README (table, command and run time).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))

from _readme import replace_block  # noqa: E402

from tmm_prob.experiments import RunConfig, default_render_threads, default_sim_process, run_comparison  # noqa: E402
from tmm_prob.report import episode_line, markdown_table, summary_table, write_report  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's 60 s)")
    ap.add_argument("--out", default=str(ROOT / "results" / "demo"))
    ap.add_argument("--no-readme", action="store_true", help="do not touch README.md / docs/")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    # as `tmm-prob demo` runs it: ray casts on the cores, the simulation in a child process (same results)
    result = run_comparison(RunConfig(seed=args.seed, duration_s=args.duration, curve_every=2, metrics_every=10),
                            render_threads=default_render_threads(), sim_process=default_sim_process())
    out = write_report(result, args.out, overwrite=True)
    wall = time.perf_counter() - t0
    heads, cells = summary_table(result.summary())
    table = markdown_table(heads, cells)
    print(table)
    if not args.no_readme:
        fig_dir = ROOT / "docs" / "figures"
        fig_dir.mkdir(parents=True, exist_ok=True)
        shutil.copy(out / "figure.png", fig_dir / "demo.png")
        rows = len(next(iter(result.variants.values())).frames["t"])
        replace_block("demo", "\n".join([
            f"ParentsAreOut, default household, seed {args.seed}, "
            f"{episode_line(result.config, len(result.person_path), rows)}; "
            f"ground-truth perception; produced by `python experiments/demo_figure.py --seed {args.seed}` "
            f"({wall:.0f} s on this 2-core machine, of which the run itself {result.timings['total']:.0f} s).",
            "",
            "![demo](docs/figures/demo.png)",
            "",
            table,
        ]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

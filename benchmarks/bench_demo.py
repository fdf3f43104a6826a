"""``tmm-prob demo`` end to end, as a user runs it: wall seconds from the command to the written report.

Each repeat runs the installed command in a fresh process (``python -m tmm_prob demo --out DIR --overwrite
--progress never``; the start-up, the imports, the simulation in its child process, both estimators, the
per-frame metrics and the report's files and figures all count), and the report's own line gives the
episode loop's share.  The target is the speed issue's: at most 15 s on this project's 2-core machine.

Run ``python benchmarks/bench_demo.py`` (3 repeats, about a minute; ``--quick`` for one 2 s episode).
Prints the median and writes ``benchmarks/results/bench_demo.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 15.0


def run_once(out: Path, duration: float | None) -> dict:
    """One ``tmm-prob demo`` in a fresh process: wall seconds, and the loop's seconds from its last line."""
    cmd = [sys.executable, "-m", "tmm_prob", "--progress", "never", "demo", "--out", str(out), "--overwrite"]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(ROOT))
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"tmm-prob demo failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    m = re.search(r"report written to .*\(([0-9.]+) s\)", proc.stdout)
    if m is None:
        raise RuntimeError(f"tmm-prob demo printed no 'report written' line: {proc.stdout[-500:]}")
    return {"wall_s": wall, "loop_s": float(m.group(1))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one 2 s episode")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_demo.json"))
    args = ap.parse_args(argv)
    duration = 2.0 if args.quick else None
    repeats = 1 if args.quick else max(1, args.repeats)
    load = os.getloadavg()[0]
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats):
            runs.append(run_once(Path(tmp) / f"report_{k}", duration))
            print(f"run {k + 1}/{repeats}: {runs[-1]['wall_s']:.1f} s wall ({runs[-1]['loop_s']:.1f} s episode loop)")
    wall = float(np.median([r["wall_s"] for r in runs]))
    r = {
        "quick": bool(args.quick), "duration_s": duration if duration is not None else 60.0, "repeats": repeats,
        "runs": runs, "median_wall_s": wall, "median_loop_s": float(np.median([r["loop_s"] for r in runs])),
        "target_s": TARGET_S, "meets_target": bool(wall <= TARGET_S), "load_average": load,
        "machine": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(r, indent=1))
    print(f"tmm-prob demo: median {wall:.1f} s wall over {repeats} runs (target <= {TARGET_S:g} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Held-out evaluation of the human-belief inference (probabilistic vs deterministic baseline).

Protocol
--------
Every parameter of the human-belief inference (the person model, the gaze
hypotheses, the path prism, the visible-surface placement, ...) is chosen on
seeds 0-9 only, and the acceptance runs of
``experiments/human_inference_acceptance.py`` use seeds 10-19.  This script
never tunes anything: it runs the same pipelines, unchanged, on *other* seeds
(20-39 by default) and on *every* built-in household -- including one layout
that was written only for this evaluation and was never looked at while the
parameters were chosen.  The list of households is read from
:func:`tmm_prob.sim.household.builtin_households` at run time unless
``--households`` names them.

Per (household, seed) one simulated ParentsAreOut episode is run by
:func:`human_inference_acceptance.run_seed` (one row per trajectory mode).
Per household and mode (and pooled over all households) the summary reports

* the mean SMCC of the probabilistic and the deterministic human belief
  (m/object, averaged over the evaluation times), the ratio of the means and
  its bootstrap 90 % interval (seeds resampled with replacement, 2000
  resamples, ``numpy.random.default_rng(0)``, percentiles 5 / 95 of the ratio
  of the resampled means);
* the seeds lost (probabilistic SMCC above the deterministic one), with their
  two values;
* the mean Brier scores of ``p_seen``, the mean 95 % coverage at the end, and
  the SMCC the belief predicts for its own point estimate
  (:func:`~tmm_prob.metrics.predicted_smcc`, no truth needed) against the
  realised SMCC, both averaged over the evaluation times (set-level calibration).

Targets (in ``summary.json``, not in the Markdown): ratio <= 0.75, upper
bound of the interval <= 0.9, seeds lost <= n/5, coverage in [0.93, 0.97],
predicted / realised SMCC in [0.8, 1.2].

The sweep is resumable: each job's rows are written atomically to
``OUT/rows/<household>_seed<seed>.json`` and a job whose file exists is
skipped; a job that raises is logged with its traceback (``OUT/failed/``)
and listed in the summary, and the sweep goes on.

Usage::

    python experiments/evaluation_protocol.py                         # seeds 20-39, every household
    python experiments/evaluation_protocol.py --jobs 4 --readme-block evaluation
    python experiments/evaluation_protocol.py --from-results          # summarise results/evaluation
    python experiments/evaluation_protocol.py --quick                 # default household, seed 20, 12 s
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import logging
import math
import multiprocessing
import os
import re
import subprocess
import sys
import tempfile
import traceback
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import human_inference_acceptance as acceptance  # noqa: E402  (adds ROOT to sys.path)
from _readme import README, replace_block  # noqa: E402

from tmm_prob.sim.household import builtin_households  # noqa: E402

log = logging.getLogger("evaluation_protocol")

POOLED = "all households"
N_BOOTSTRAP = 2000
TARGETS = {
    "ratio_le_0.75": "ratio of mean SMCC prob / det <= 0.75",
    "ci_upper_le_0.9": "upper bound of the 90 % interval of the ratio <= 0.9",
    "lost_le_n/5": "seeds lost (prob > det) <= n/5",
    "coverage_in_[0.93,0.97]": "mean coverage95_final within [0.93, 0.97]",
    "predicted_over_realised_in_[0.8,1.2]": "mean predicted SMCC / mean realised SMCC within [0.8, 1.2]",
}


# ----------------------------------------------------------------------------------------------------------------------
# jobs and their files


def parse_seeds(text: str) -> list[int]:
    """``"20-39"`` or ``"20,21,25"`` (ranges and single seeds may be mixed: ``"20-23,30"``)."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-")
            seeds.extend(range(int(a), int(b) + 1))
        else:
            seeds.append(int(part))
    return list(dict.fromkeys(seeds))


def _file_stem(household: str, seed: int) -> str:
    # a household given as a JSON path is named by its file stem; anything else unusual becomes "_"
    name = Path(household).stem if household.endswith(".json") else household
    return f"{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}_seed{seed}"


def rows_path(out: Path, household: str, seed: int) -> Path:
    return Path(out) / "rows" / f"{_file_stem(household, seed)}.json"


def failed_path(out: Path, household: str, seed: int) -> Path:
    return Path(out) / "failed" / f"{_file_stem(household, seed)}.json"


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (set, frozenset, tuple)):
        return list(x)
    return str(x)


def write_json_atomic(path: Path, obj, **kw) -> None:
    """Write ``obj`` as JSON to a temporary file in ``path``'s folder, then ``os.replace`` it onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(obj, fh, default=_jsonable, **kw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def run_rows(household: str, seed: int, duration_s: float, modes: list[str], eval_every_s: float) -> list[dict]:
    """The per-job runner: one episode of ``household`` / ``seed``, one row per mode (picklable for the pool)."""
    return acceptance.run_seed(seed, duration_s, list(modes), eval_every_s, household=household)


def _save_rows(out: Path, household: str, seed: int, rows: list[dict], config: dict) -> None:
    write_json_atomic(rows_path(out, household, seed), {"household": household, "seed": seed, **config, "rows": rows})
    failed_path(out, household, seed).unlink(missing_ok=True)


def _save_failure(out: Path, household: str, seed: int, tb: str) -> None:
    write_json_atomic(failed_path(out, household, seed), {"household": household, "seed": seed, "traceback": tb},
                      indent=1)
    log.error("job %s seed %d failed:\n%s", household, seed, tb)


def run_job(household: str, seed: int, out: Path, duration_s: float, modes: list[str], eval_every_s: float) -> str:
    """Run one job in this process: ``"skipped"`` when its rows file exists, else ``"done"`` or ``"failed"``."""
    if rows_path(out, household, seed).exists():
        return "skipped"
    try:
        rows = run_rows(household, seed, duration_s, modes, eval_every_s)
    except Exception:
        _save_failure(out, household, seed, traceback.format_exc())
        return "failed"
    _save_rows(out, household, seed, rows, {"duration_s": duration_s, "modes": list(modes),
                                            "eval_every_s": eval_every_s})
    return "done"


def sweep(households: list[str], seeds: list[int], out: Path, duration_s: float, modes: list[str],
          eval_every_s: float, jobs: int = 2) -> dict[tuple[str, int], str]:
    """Every (household, seed) job, skipping those already done; returns each job's status."""
    out = Path(out)
    (out / "rows").mkdir(parents=True, exist_ok=True)
    all_jobs = [(h, s) for s in seeds for h in households]  # seed-major: a partial sweep covers every household
    status = {j: "skipped" for j in all_jobs if rows_path(out, *j).exists()}
    todo = [j for j in all_jobs if j not in status]
    if status:
        log.info("%d of %d jobs already done in %s (skipped)", len(status), len(all_jobs), out / "rows")
    bar = tqdm(total=len(all_jobs), initial=len(status), desc="episodes", unit="job", dynamic_ncols=True)
    config = {"duration_s": duration_s, "modes": list(modes), "eval_every_s": eval_every_s}
    try:
        if jobs <= 1 or len(todo) <= 1:
            for h, s in todo:
                bar.set_postfix_str(f"{h} seed {s}")
                status[(h, s)] = run_job(h, s, out, duration_s, modes, eval_every_s)
                bar.update(1)
        else:
            # spawn: a fresh interpreter per worker (no fork of a process holding threads of open3d / BLAS)
            ctx = multiprocessing.get_context("spawn")
            with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
                futures = {pool.submit(run_rows, h, s, duration_s, list(modes), eval_every_s): (h, s)
                           for h, s in todo}
                for fut in cf.as_completed(futures):
                    h, s = futures[fut]
                    try:
                        rows = fut.result()
                    except Exception as exc:  # the worker's traceback is chained as the cause
                        _save_failure(out, h, s, "".join(traceback.format_exception(exc)))
                        status[(h, s)] = "failed"
                    else:
                        _save_rows(out, h, s, rows, config)
                        status[(h, s)] = "done"
                    bar.update(1)
    finally:
        bar.close()
    return status


def load_rows(out: Path, jobs: list[tuple[str, int]] | None = None) -> list[dict]:
    """The rows saved under ``out/rows`` (only those of ``jobs`` when given), in household, seed order."""
    out = Path(out)
    if jobs is None:
        files = sorted((out / "rows").glob("*.json"))
    else:
        files = [rows_path(out, h, s) for h, s in jobs]
    rows = []
    for f in files:
        if not f.exists():
            continue
        rows.extend(json.loads(f.read_text())["rows"])
    return rows


def load_failures(out: Path, jobs: list[tuple[str, int]] | None = None) -> list[dict]:
    """Jobs whose last run failed and that have no rows file since, with the last line of the traceback."""
    out = Path(out)
    failures = []
    for f in sorted((out / "failed").glob("*.json")):
        rec = json.loads(f.read_text())
        household, seed = rec["household"], int(rec["seed"])
        if (jobs is not None and (household, seed) not in jobs) or rows_path(out, household, seed).exists():
            continue
        lines = [ln for ln in rec["traceback"].splitlines() if ln.strip()]
        failures.append({"household": household, "seed": seed, "error": lines[-1] if lines else "",
                         "traceback_file": str(f)})
    return failures


# ----------------------------------------------------------------------------------------------------------------------
# summary


def _mean(values) -> float:
    a = np.asarray([np.nan if v is None else float(v) for v in values], dtype=float)
    if a.size == 0 or np.all(np.isnan(a)):
        return float("nan")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.nanmean(a))


def _div(a: float, b: float) -> float:
    return a / b if (math.isfinite(a) and math.isfinite(b) and b > 0) else float("nan")


def bootstrap_ratio_ci(prob, det, n_resamples: int = N_BOOTSTRAP, seed: int = 0) -> tuple[float, float]:
    """Percentile 5 / 95 of ``mean(prob[i]) / mean(det[i])`` over seeds resampled with replacement."""
    prob, det = np.asarray(prob, float), np.asarray(det, float)
    n = len(prob)
    if n == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_resamples, n))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = prob[idx].mean(axis=1) / det[idx].mean(axis=1)
    ratios = ratios[np.isfinite(ratios)]
    if ratios.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.percentile(ratios, [5, 95])
    return float(lo), float(hi)


def summarise_group(rows: list[dict]) -> dict:
    """The statistics of one household (or of the pool) for one mode, with the targets."""
    prob = np.array([float(r["smcc_prob_mean"]) for r in rows])
    det = np.array([float(r["smcc_det_mean"]) for r in rows])
    n = len(rows)
    prob_m, det_m = _mean(prob), _mean(det)
    ratio = _div(prob_m, det_m)
    lo, hi = bootstrap_ratio_ci(prob, det)
    lost = [{"household": r["household"], "seed": int(r["seed"]), "smcc_prob": float(r["smcc_prob_mean"]),
             "smcc_det": float(r["smcc_det_mean"])}
            for r in rows if float(r["smcc_prob_mean"]) > float(r["smcc_det_mean"])]
    cov = _mean(r["coverage95_final"] for r in rows)
    # set-level calibration: the SMCC β̂_h predicts for its own point estimate against the realised one,
    # both averaged over the evaluation times
    e_smcc = _mean(r["predicted_smcc_prob_mean"] for r in rows)
    real = prob_m
    e_ratio = _div(e_smcc, real)
    return {
        "n_seeds": n,
        "seeds": sorted({int(r["seed"]) for r in rows}),
        "smcc_prob_mean": prob_m,
        "smcc_det_mean": det_m,
        "ratio_prob_over_det": ratio,
        "ratio_ci90": [lo, hi],
        "n_lost": len(lost),
        "lost": f"{len(lost)} of {n}",
        "lost_seeds": lost,
        "brier_prob": _mean(r["brier_prob"] for r in rows),
        "brier_det": _mean(r["brier_det"] for r in rows),
        "coverage95_final": cov,
        "coverage95_mean": _mean(r["coverage95_mean"] for r in rows),
        "predicted_smcc_prob_mean": e_smcc,
        "expected_smcc_prob_final": _mean(r["expected_smcc_prob_final"] for r in rows),
        "smcc_prob_final": _mean(r["smcc_prob_final"] for r in rows),
        "predicted_over_realised": e_ratio,
        "targets": {
            "ratio_le_0.75": bool(ratio <= 0.75),
            "ci_upper_le_0.9": bool(hi <= 0.9),
            "lost_le_n/5": bool(len(lost) <= n / 5),
            "coverage_in_[0.93,0.97]": bool(0.93 <= cov <= 0.97),
            "predicted_over_realised_in_[0.8,1.2]": bool(0.8 <= e_ratio <= 1.2),
        },
    }


def summarise(rows: list[dict]) -> dict:
    """``{mode: {household: stats, ..., "all households": stats}}`` (households in the order first seen)."""
    out: dict[str, dict] = {}
    for mode in dict.fromkeys(r["mode"] for r in rows):
        rs = [r for r in rows if r["mode"] == mode]
        per = {h: summarise_group([r for r in rs if r["household"] == h])
               for h in dict.fromkeys(r["household"] for r in rs)}
        per[POOLED] = summarise_group(rs)
        out[mode] = per
    return out


def _seed_text(seeds: list[int]) -> str:
    """``[20, 21, 22, 30]`` -> ``"20-22,30"``."""
    seeds = sorted(set(int(s) for s in seeds))
    parts, i = [], 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ",".join(parts)


def _f(x: float, nd: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def command_line(config: dict) -> str:
    """The sweep command that (re)produces the rows summarised under ``config``."""
    def g(x):
        return "/".join(f"{v:g}" for v in x) if isinstance(x, list) else f"{x:g}"
    return (f"python experiments/evaluation_protocol.py --seeds {_seed_text(config['seeds'])} "
            f"--households {','.join(config['households'])} --modes {','.join(config['modes'])} "
            f"--duration {g(config['duration_s'])} --eval-every-s {g(config['eval_every_s'])}")


def markdown(summary: dict, config: dict, failures: list[dict] | None = None) -> str:
    modes = list(summary)
    multi = len(modes) > 1
    head = ["household", "seeds", "SMCC prob [m]", "SMCC det [m]", "ratio", "90 % CI", "seeds lost",
            "Brier prob / det", "coverage 95 % (end)", "predicted / realised SMCC [m]"]
    if multi:
        head = ["mode"] + head
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for mode in modes:
        for h, s in summary[mode].items():
            lo, hi = s["ratio_ci90"]
            cells = [f"**{h}**" if h == POOLED else h, str(s["n_seeds"]), _f(s["smcc_prob_mean"]),
                     _f(s["smcc_det_mean"]), _f(s["ratio_prob_over_det"], 2), f"[{_f(lo, 2)}, {_f(hi, 2)}]",
                     s["lost"], f"{_f(s['brier_prob'])} / {_f(s['brier_det'])}", _f(s["coverage95_final"]),
                     f"{_f(s['predicted_smcc_prob_mean'])} / {_f(s['smcc_prob_mean'])} "
                     f"({_f(s['predicted_over_realised'], 2)})"]
            if multi:
                cells = [mode] + cells
            lines.append("| " + " | ".join(cells) + " |")
    lost_lines = []
    for mode in modes:
        for h, s in summary[mode].items():
            if h == POOLED or not s["lost_seeds"]:
                continue
            seeds = ", ".join(f"{x['seed']} ({x['smcc_prob']:.3f} vs {x['smcc_det']:.3f})" for x in s["lost_seeds"])
            lost_lines.append(f"- {mode + ', ' if multi else ''}{h}: seeds lost (probabilistic vs deterministic "
                              f"SMCC [m]): {seeds}")
    if lost_lines:
        lines += [""] + lost_lines
    commit = config.get("git_commit")
    lines += ["", f"Produced by `{command_line(config)}`"
              + (f" (commit {commit[:10]}{', uncommitted changes' if config.get('git_dirty') else ''})"
                 if commit else "") + "."]
    if failures:
        lines.append("Failed jobs (not in the table): "
                     + ", ".join(f"{f['household']} seed {f['seed']}" for f in failures) + ".")
    return "\n".join(lines) + "\n"


def print_table(summary: dict, failures: list[dict]) -> None:
    for mode, per in summary.items():
        print(f"[{mode}]")
        print(f"  {'household':<16} {'n':>3} {'prob':>7} {'det':>7} {'ratio':>6} {'90% CI':>13} {'lost':>9} "
              f"{'Brier p/d':>13} {'cov95':>6} {'P/real':>6}  targets")
        for h, s in per.items():
            lo, hi = s["ratio_ci90"]
            ok = " ".join(k for k, v in s["targets"].items() if not v)
            print(f"  {h:<16} {s['n_seeds']:>3} {_f(s['smcc_prob_mean']):>7} {_f(s['smcc_det_mean']):>7} "
                  f"{_f(s['ratio_prob_over_det'], 2):>6} {'[' + _f(lo, 2) + ', ' + _f(hi, 2) + ']':>13} "
                  f"{s['lost']:>9} {_f(s['brier_prob']) + '/' + _f(s['brier_det']):>13} "
                  f"{_f(s['coverage95_final']):>6} {_f(s['predicted_over_realised'], 2):>6}  "
                  f"{'all met' if not ok else 'missed: ' + ok}")
            for ls in s["lost_seeds"] if h != POOLED else []:
                print(f"      lost: seed {ls['seed']} prob {ls['smcc_prob']:.3f} > det {ls['smcc_det']:.3f}")
    if failures:
        print(f"{len(failures)} job(s) failed:")
        for f in failures:
            print(f"  {f['household']} seed {f['seed']}: {f['error']} ({f['traceback_file']})")


def _nan_to_none(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    return x


def git_info() -> tuple[str | None, bool | None]:
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                check=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None, None
    try:
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                    capture_output=True, text=True, check=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        dirty = None
    return commit, dirty


def write_summary(out: Path, rows: list[dict], config: dict, failures: list[dict]) -> dict:
    summary = summarise(rows)
    result = {"config": config, "targets": TARGETS, "summary": summary, "failures": failures,
              "markdown": markdown(summary, config, failures)}
    write_json_atomic(Path(out) / "summary.json", _nan_to_none(result), indent=1)
    return result


# ----------------------------------------------------------------------------------------------------------------------
# command line


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="20-39", help="held-out seeds, e.g. 20-39 or 20,25,31")
    parser.add_argument("--households", default=None,
                        help="comma-separated built-in names or JSON paths (default: every built-in household)")
    parser.add_argument("--modes", default="astar", help="comma-separated: astar,ground_truth,none")
    parser.add_argument("--duration", type=float, default=60.0, help="episode length, seconds")
    parser.add_argument("--eval-every-s", type=float, default=1.0)
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "evaluation")
    parser.add_argument("--quick", action="store_true", help="household default, seed 20, 12 s, mode astar")
    parser.add_argument("--readme-block", default=None, metavar="NAME",
                        help="write the Markdown table between <!-- NAME:start --> and <!-- NAME:end --> in README.md")
    parser.add_argument("--readme", type=Path, default=README, help=argparse.SUPPRESS)
    parser.add_argument("--from-results", action="store_true", help="run nothing; summarise what is in --out")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("tmm_prob").setLevel(logging.ERROR)
    logging.getLogger("human_inference_acceptance").setLevel(logging.WARNING)

    if args.quick:
        households, seeds, duration, modes = ["default"], [20], 12.0, ["astar"]
    else:
        households = (builtin_households() if args.households is None
                      else [h.strip() for h in args.households.split(",") if h.strip()])
        seeds, duration, modes = parse_seeds(args.seeds), args.duration, [m.strip() for m in args.modes.split(",")]
    out: Path = args.out
    commit, dirty = git_info()

    if args.from_results:
        order = builtin_households()
        metas = sorted((json.loads(f.read_text()) for f in (out / "rows").glob("*.json")),
                       key=lambda m: (order.index(m["household"]) if m["household"] in order else len(order),
                                      m["household"], int(m["seed"])))
        rows = [r for m in metas for r in m["rows"]]
        if not rows:
            print(f"no rows under {out / 'rows'}", file=sys.stderr)
            return 1
        durations = sorted({m.get("duration_s") for m in metas if m.get("duration_s") is not None})
        evals = sorted({m.get("eval_every_s") for m in metas if m.get("eval_every_s") is not None})
        if len(durations) > 1 or len(evals) > 1:
            log.warning("rows with different settings are pooled: durations %s, eval_every_s %s", durations, evals)
        config = {"seeds": sorted({int(r["seed"]) for r in rows}),
                  "households": list(dict.fromkeys(r["household"] for r in rows)),
                  "modes": list(dict.fromkeys(r["mode"] for r in rows)),
                  "duration_s": durations[0] if len(durations) == 1 else durations,
                  "eval_every_s": evals[0] if len(evals) == 1 else evals}
        failures = load_failures(out)
    else:
        status = sweep(households, seeds, out, duration, modes, args.eval_every_s, jobs=args.jobs)
        jobs = [(h, s) for h in households for s in seeds]
        rows = [r for r in load_rows(out, jobs) if r["mode"] in modes]
        failures = load_failures(out, jobs)
        config = {"seeds": seeds, "households": households, "modes": modes, "duration_s": duration,
                  "eval_every_s": args.eval_every_s,
                  "jobs": {k: sum(v == k for v in status.values()) for k in ("done", "skipped", "failed")}}
        present = {r["mode"] for r in rows}
        missing = [m for m in modes if m not in present]
        if missing and rows:
            log.warning("no rows of mode(s) %s (rows files written by an earlier run with other --modes?)", missing)
    config.update({"scenario": "ParentsAreOut", "perception": "ground_truth", "tuning_seeds": "0-9",
                   "git_commit": commit, "git_dirty": dirty})
    if not rows:
        write_json_atomic(out / "summary.json", _nan_to_none({"config": config, "targets": TARGETS, "summary": {},
                                                              "failures": failures, "markdown": ""}), indent=1)
        print(f"no successful job; {len(failures)} failed (see {out / 'failed'})", file=sys.stderr)
        return 1
    result = write_summary(out, rows, config, failures)
    print_table(result["summary"], failures)
    print()
    print(result["markdown"])
    if args.readme_block:
        if args.readme.exists() and replace_block(args.readme_block, result["markdown"], readme=args.readme):
            print(f"wrote the {args.readme_block!r} block of {args.readme}")
        else:
            print(f"warning: no <!-- {args.readme_block}:start --> / <!-- {args.readme_block}:end --> markers in "
                  f"{args.readme}; README unchanged", file=sys.stderr)
    print(f"wrote {out / 'summary.json'}")
    return 0 if not failures else 2


if __name__ == "__main__":
    raise SystemExit(main())

"""Run every benchmark (or read their last results) and write the README's speed table.

    python benchmarks/run_all.py              # run every benchmark, then write the table
    python benchmarks/run_all.py --from-results   # only rebuild the table from benchmarks/results/*.json
    python benchmarks/run_all.py --quick      # smoke run (the test suite uses it), README untouched
    python benchmarks/run_all.py --only sim,pipeline   # run these; the other rows from their saved results

Each figure in the table is a median measured by the named script in one
run; the table also records the machine's load when the figures were taken.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
NAMES = ("sim", "perception", "factor_graph", "human", "human_scale", "long_run", "pipeline", "demo", "learned")
SIM_EPISODE_TARGET_S = 8.0  # the speed issue's target for simulating the 60 s episode


def _load_module(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "benchmarks" / f"bench_{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def table(results: dict[str, dict]) -> str:
    """Markdown rows: what, figure, target, met?"""
    rows = []

    def add(what, value, target, ok, cmd):
        met = "–" if ok is None else ("yes" if ok else "**no**")
        rows.append(f"| {what} | {value} | {target} | {met} | `{cmd}` |")

    s = results.get("sim")
    if s:
        r = s["render"]["block_px=2"]
        add("render 320×240 RGB-D + instance ids, one thread", f"{r['median_ms_wall']:.1f} ms ({r['fps_wall']:.0f} frames/s)",
            "≥ 100 frames/s per agent", r["fps_wall"] >= 100, "python benchmarks/bench_sim.py")
        e = s["episode"]
        add("simulate a 60 s ParentsAreOut episode at 10 Hz, both agents' frames, one thread",
            f"{e['wall_s']:.1f} s wall ({e['cpu_s']:.1f} s CPU)", f"≤ {SIM_EPISODE_TARGET_S:g} s",
            e["wall_s"] <= SIM_EPISODE_TARGET_S, "python benchmarks/bench_sim.py")
        et = s.get("episode_threads")
        if et:
            add(f"the same episode, ray casts on {et['render_threads']} threads (as `tmm-prob demo`; same images)",
                f"{et['wall_s']:.1f} s wall ({et['cpu_s']:.1f} s CPU)", f"≤ {SIM_EPISODE_TARGET_S:g} s",
                et["wall_s"] <= SIM_EPISODE_TARGET_S, "python benchmarks/bench_sim.py")
    p = results.get("perception")
    if p:
        for name, b in p["backends"].items():
            add(f"perceive one frame, {name}", f"{b['median_ms_per_frame']:.1f} ms ({b['median_cpu_ms_per_frame']:.1f} ms CPU)",
                f"≤ {p['target_ms_per_frame']:.0f} ms (soft)", b["median_ms_per_frame"] <= p["target_ms_per_frame"],
                "python benchmarks/bench_perception.py")
    f = results.get("factor_graph")
    if f:
        t = f["targets"]
        add("factor graph update, 100 objects, ~10 detections", f"{f['update_100']['median_ms']:.2f} ms",
            f"≤ {t['median_ms_100']:g} ms", f["update_100"]["median_ms"] <= t["median_ms_100"],
            "python benchmarks/bench_factor_graph.py")
        add("factor graph update, 1,000 objects", f"{f['update_1000']['median_ms']:.2f} ms",
            f"≤ {t['median_ms_1000']:g} ms", f["update_1000"]["median_ms"] <= t["median_ms_1000"],
            "python benchmarks/bench_factor_graph.py")
        for n in ("100", "1000"):
            u = f[f"update_{n}"]
            if "belief_all_median_ms" in u:
                add(f"factor graph covariance queries after an update, {int(n):,} objects: one object / whole belief",
                    f"{u['covariance_one_median_ms']:.2f} ms / {u['belief_all_median_ms']:.1f} ms", "–", None,
                    "python benchmarks/bench_factor_graph.py")
        st = f["stream"]
        add(f"1-hour CleanUp-like stream ({st['frames']} frames): RSS growth minute 5 → end",
            f"{100 * st['rss_growth']:+.1f} % ({st['rss_checkpoint_mb']:.0f} → {st['rss_end_mb']:.0f} MB)",
            f"< {100 * t['rss_growth']:.0f} %", st["rss_growth"] < t["rss_growth"], "python benchmarks/bench_factor_graph.py")
        add("same stream: per-frame time trend", f"{st['trend_ms_per_minute']:+.4f} ms/minute (median {st['median_ms']:.2f} ms)",
            "no upward trend", st["trend_ms_per_minute"] <= 0.01, "python benchmarks/bench_factor_graph.py")
    h = results.get("human")
    if h:
        add("visibility weights, 200 samples × 500 objects, 400×400 grid", f"{h['weights_median_ms']:.1f} ms",
            f"≤ {h['weights_target_ms']:g} ms", h["weights_median_ms"] <= h["weights_target_ms"],
            "python benchmarks/bench_human.py")
        add("person path across the 400×400 grid", f"{h['path_median_ms']:.1f} ms "
            f"(length ≤ {h['path_length_ratio_to_exact']['max']:.3f} × optimum)", f"≤ {h['path_target_ms']:g} ms",
            h["path_median_ms"] <= h["path_target_ms"], "python benchmarks/bench_human.py")
        if "gaze_hypotheses_views_median_ms" in h:
            add(f"view of the same pairs under {h['gaze_hypotheses']} gaze hypotheses (p_seen)",
                f"{h['gaze_hypotheses_views_median_ms']:.1f} ms", "–", None, "python benchmarks/bench_human.py")
        if "rendered_view_ms_per_sample" in h:
            add(f"view rendered from the house mesh under {h['gaze_hypotheses']} gaze hypotheses, per sample "
                f"({h['rendered_view_pairs_per_sample']:.0f} candidate objects)",
                f"{h['rendered_view_ms_per_sample']:.2f} ms", "–", None, "python benchmarks/bench_human.py")
    hs = results.get("human_scale")
    if hs:
        for row in hs["rows"]:
            n = row["objects"]
            target = f"≤ {hs['target_ms_1000']:g} ms" if n == 1000 else "–"
            add(f"human inference per sighting, {n:,} objects in the robot's map ({hs['duration_s']:g} s ParentsAreOut, "
                f"{hs['grid_resolution_m']:g} m grid, robot map held fixed)",
                f"{row['prob_median_ms']:.1f} ms ({row['ratio']:.2f} × the deterministic baseline's "
                f"{row['det_median_ms']:.1f} ms, same run)", target,
                (row["prob_median_ms"] <= hs["target_ms_1000"]) if n == 1000 else None,
                "python benchmarks/bench_human_scale.py")
    lr = results.get("long_run")
    if lr:
        add(f"whole pipeline, {lr['duration_s']:.0f} s CleanUp at {lr['rate_hz']:g} Hz: RSS growth, first 10 % to the end",
            f"{100 * lr['rss_growth']:+.1f} % ({lr['rss_first_slice_mb']:.0f} → {lr['rss_end_mb']:.0f} MB)",
            f"< {100 * lr['targets']['rss_growth']:.0f} %", lr["meets_rss_target"], "python benchmarks/bench_long_run.py")
        add("same run: per-frame time, last 10 % / median slice",
            f"{lr['time_ratio_last_slice']:.2f} (median {lr['median_ms']['frame']:.0f} ms)",
            f"≤ {lr['targets']['time_ratio_last_slice']}", lr["meets_time_target"], "python benchmarks/bench_long_run.py")
    pl = results.get("pipeline")
    if pl:
        ps = pl["per_sighting"]
        add(f"probabilistic human inference per sighting, {pl['duration_s']:g} s ParentsAreOut (65 objects, 0.05 m grid)",
            f"{ps['prob_median_ms']:.1f} ms ({ps['ratio']:.2f} × the deterministic baseline's "
            f"{ps['det_median_ms']:.1f} ms, same run)", f"≤ {ps['target_prob_ms']:g} ms", ps["meets_target"],
            "python benchmarks/bench_pipeline.py")
        st = pl["stages_s"]
        add(f"one {pl['duration_s']:g} s ParentsAreOut episode, both pipelines and the per-frame metrics "
            "(stages in docs/profile.md)", f"{st['total']:.1f} s wall", "–", None, "python benchmarks/bench_pipeline.py")
    de = results.get("demo")
    if de:
        add("`tmm-prob demo` end to end (60 s ParentsAreOut simulated, both estimators, report written)"
            if not de["quick"] else f"`tmm-prob demo --duration {de['duration_s']:g}` end to end",
            f"{de['median_wall_s']:.1f} s wall (median of {de['repeats']}; episode loop {de['median_loop_s']:.1f} s)",
            f"≤ {de['target_s']:g} s" if not de["quick"] else "–", None if de["quick"] else de["meets_target"],
            "python benchmarks/bench_demo.py")
    le = results.get("learned")
    if le and not le.get("skipped"):
        w, hgt = le["image"]
        for dev, d in le["devices"].items():
            m = d["median_ms"]
            parts = ", ".join(f"{k} {m[k]:.0f} ms" for k in ("detector", "segmenter", "pose") if m.get(k) is not None)
            add(f"learned perception (OWLv2 + SAM2 + ViTPose; {le['models']} models), one {w}×{hgt} frame, {dev}",
                f"{m['perceive']:.0f} ms = {d['frames_per_s']:.2f} frames/s ({parts})", "–", None,
                "python benchmarks/bench_learned.py")
    head = ["| what | median | target | met | command |", "|---|---|---|---|---|"]
    return "\n".join(head + rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smoke-run every benchmark; do not touch the README")
    ap.add_argument("--from-results", action="store_true", help="only rebuild the README table")
    ap.add_argument("--note", default="", help="text added under the table (e.g. the machine's load)")
    ap.add_argument("--only", default=None, metavar="NAMES",
                    help=f"comma-separated benchmarks to run (of {', '.join(NAMES)}); the others' rows come from "
                         "their saved results, where there are any")
    args = ap.parse_args(argv)
    only = NAMES if args.only is None else tuple(n.strip() for n in args.only.split(",") if n.strip())
    unknown = sorted(set(only) - set(NAMES))
    if unknown:
        ap.error(f"--only: unknown benchmark(s) {unknown}; choose from {list(NAMES)}")
    out_dir = RESULTS / ("quick" if args.quick else "")
    if not args.from_results:
        out_dir.mkdir(parents=True, exist_ok=True)
        for name in only:
            argv_b = ["--out", str(out_dir / f"bench_{name}.json")] + (["--quick"] if args.quick else [])
            _load_module(name).main(argv_b)
    results = {n: json.loads((out_dir / f"bench_{n}.json").read_text())
               for n in NAMES if (out_dir / f"bench_{n}.json").exists()}
    text = table(results)
    print(text)
    if not args.quick:
        sys.path.insert(0, str(ROOT / "experiments"))
        from _readme import replace_block

        load = os.getloadavg()[0]
        replace_block("benchmarks", text + "\n\n" + (args.note or f"Load average when the table was written: {load:.1f} "
                      "(on 2 cores)."))
    return 0


if __name__ == "__main__":
    sys.exit(main())

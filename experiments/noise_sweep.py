"""Perception noise: calibrate the noise-model presets, and the comparison as curves over a noise level.

    python experiments/noise_sweep.py calibrate --duration 30      # StaticWalkthrough, seeds 0-9: knob dominance
    python experiments/noise_sweep.py calibrate --scenario ParentsAreOut --tag paper_like --specs paper_like
    python experiments/noise_sweep.py sweep [--seeds 20-27] [--duration 30] [--jobs 1]
    python experiments/noise_sweep.py sweep --from-results --block-out /tmp/noise_block.md
    python experiments/noise_sweep.py presets [--check]            # the table of docs/noise_presets.md
    python experiments/noise_sweep.py sweep --quick                # one 1-s episode (the test suite's smoke test)

``calibrate`` runs Algorithm 1 (the deterministic estimator and the deterministic
human pipeline; ``--estimators`` adds the factor graph) on one simulated episode
per *training* seed (0-9; seeds 20 and above are refused) for every noise spec
given (``noise_model:<spec>``, e.g. ``cluttered@fp=0.1``: see
:meth:`tmm_prob.perception.NoiseModelParams.from_spec`), all specs on identical
frames, and prints per spec the effective perception rates measured on the
episode (false positives per frame, misses and confusions per detection
candidate) beside the deterministic robot-map error SMCC(β_robot, β_true)
(episode mean, final, largest) and, for ParentsAreOut, the inference error
SMCC(β̂_human, β_human), with the paper's reference numbers (its static
walk-through floor and its Table I, read from ``tmm_prob/data/activities.json``).
Its output is the evidence of ``docs/noise_presets.md``.

``sweep`` scales the detector's failure modes of the ``paper_like`` preset by a
level ``s`` (:meth:`~tmm_prob.perception.NoiseModelParams.scaled`: false
positives, misses and confusion together -- ``s = 0`` no detector failures,
``s = 1`` ``paper_like`` -- and each mode alone, the other two off; the depth,
mask and keypoint noise stay ``paper_like``'s), plus the ``cluttered`` preset
as a marked point, and runs both pipelines (factor graph + HumanBeliefInference,
and Algorithm 1 + the deterministic human belief) on *evaluation* seeds (20 and
above; seeds 0-19 are refused).  Per level and pipeline it reports the
robot-map error and the inference error (episode means, metres per object) as
the mean over seeds with a bootstrap 90 % interval (seeds resampled, 2000
resamples, ``default_rng(0)``), and the ratio factor graph / deterministic of
the means with its paired bootstrap interval.  One job per seed -- one
simulated episode feeding every level and both pipelines, on identical frames
(the simulation costs more than a level) -- its record written atomically to
``OUT/rows/<id>.json`` the moment it finishes
(:func:`tmm_prob.experiments.run_sweep`): an interrupted sweep resumes.  Writes
``summary.csv/.json/.parquet``, ``curves.json``, ``table.md`` and
``noise_sweep.png`` under ``--out`` (and ``--figure``, default
``docs/figures/noise_sweep.png``); ``--block-out FILE`` writes the README block
to a file, ``--readme-block NAME`` into the README between its markers.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))

from _readme import replace_block  # noqa: E402

from tmm_prob.cli.common import parse_seeds, progress_bar  # noqa: E402
from tmm_prob.experiments import ESTIMATORS, RunConfig, Variant, load_rows, make_jobs, run_sweep, save_rows  # noqa: E402
from tmm_prob.perception.noise_model import NOISE_KNOBS, PRESETS, NoiseModelParams, noise_spec  # noqa: E402
from tmm_prob.report import markdown_table  # noqa: E402

log = logging.getLogger("noise_sweep")

#: Seeds on which presets and parameters are chosen; the sweep never uses them.
TRAINING_SEEDS = range(10)
#: The sweep's seeds start here (seeds 10-19 are the acceptance runs').
FIRST_EVALUATION_SEED = 20
N_BOOTSTRAP = 2000
FIGURE = ROOT / "docs" / "figures" / "noise_sweep.png"
PRESET_DOC = ROOT / "docs" / "noise_presets.md"
OUT = ROOT / "results" / "noise_sweep"

#: calibrate's default specs: ``cluttered``, each failure mode of it off, and graded false positives and confusion
#: alone (the knob-dominance table of docs/noise_presets.md).
CALIBRATION_SPECS = (
    "cluttered", "cluttered@fp=0", "cluttered@confusion=0", "cluttered@miss=0", "cluttered@confusion=0,fp=0",
    "cluttered@confusion=0,fp=0.03", "cluttered@confusion=0,fp=0.1", "cluttered@confusion=0,fp=0.3",
    "cluttered@confusion=0.25,fp=0", "cluttered@confusion=0.5,fp=0",
)
JOINT_LEVELS = (0.0, 0.5, 1.0, 2.0, 4.0)
ALONE_LEVELS = (1.0, 4.0)
FAMILIES = ("joint", *NOISE_KNOBS)
METRICS = {"mean_smcc_robot": "robot-map error SMCC(β_r, β_true) [m]",
           "mean_smcc_inference": "inference error SMCC(β̂_h, β_h) [m]"}


# ----------------------------------------------------------------------------------------------------------------------
# levels and jobs

class Level(NamedTuple):
    """One point of the sweep: ``family`` (``joint``, ``fp``, ``miss``, ``confusion`` or ``preset``), level ``s``."""

    family: str
    s: float
    spec: str  # the perception spec of both variants, "noise_model:<noise spec>"

    @property
    def tag(self) -> str:
        return f"{self.family}{self.s:g}" if self.family != "preset" else self.spec.split(":", 1)[1]


def level_spec(family: str, s: float, preset: str = "paper_like") -> str:
    """The perception spec of ``family`` at level ``s``: all three failure modes scaled by ``s`` (``joint``) or
    one of them scaled by ``s`` and the other two off."""
    if family == "joint":
        return "noise_model:" + noise_spec(preset, s=s)
    if family not in NOISE_KNOBS:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    return "noise_model:" + noise_spec(preset, **{k: (s if k == family else 0.0) for k in NOISE_KNOBS})


def sweep_levels(joint=JOINT_LEVELS, alone=ALONE_LEVELS, extra_presets=("cluttered",)) -> list[Level]:
    """The sweep's levels: the joint curve, each failure mode alone, and named presets as marked points."""
    levels = [Level("joint", float(s), level_spec("joint", s)) for s in joint]
    levels += [Level(k, float(s), level_spec(k, s)) for k in NOISE_KNOBS for s in alone]
    levels += [Level("preset", preset_position(p), f"noise_model:{p}") for p in extra_presets]
    return levels


def preset_position(preset: str, reference: str = "paper_like") -> float:
    """Where ``preset`` sits on the sweep's axis: its false-positive rate over ``reference``'s (a marked point,
    on no curve when the preset scales its failure modes by different factors)."""
    a, b = NoiseModelParams.preset(preset), NoiseModelParams.preset(reference)
    return float(a.false_positives_per_frame / b.false_positives_per_frame)


def sweep_jobs(base: RunConfig, seeds, levels: list[Level]) -> list[dict]:
    """One job per seed: one simulated episode feeds both estimators at every level (perception and pose at
    the level's spec), so that every level sees identical frames and the simulation is paid once."""
    variants = [Variant(e, lv.spec, lv.spec, "astar") for lv in levels for e in ESTIMATORS]
    return with_noise_hash(make_jobs(base, variants, seeds))


def with_noise_hash(jobs: list[dict]) -> list[dict]:
    """``jobs`` with the parameters behind every noise spec folded into their hash, so that a resumed run
    recomputes a job whose preset's values changed (the spec names alone would not show it)."""
    from tmm_prob.io import config_hash

    for job in jobs:
        specs = sorted({v[k] for v in job["variants"] for k in ("detection", "pose") if v[k].startswith("noise_model:")})
        noise = {sp: repr(NoiseModelParams.from_spec(sp.split(":", 1)[1])) for sp in specs}
        job["hash"] = config_hash({"job": job["hash"], "noise": noise})
    return jobs


def _check_seeds(seeds, mode: str) -> None:
    if mode == "calibrate" and max(seeds) >= FIRST_EVALUATION_SEED:
        raise SystemExit(f"calibrate fits on training seeds (0-9); seeds >= {FIRST_EVALUATION_SEED} are evaluation "
                         f"seeds, got {seeds}")
    if mode == "sweep" and min(seeds) < FIRST_EVALUATION_SEED:
        raise SystemExit(f"sweep evaluates on seeds >= {FIRST_EVALUATION_SEED} (0-9 train the presets, 10-19 are the "
                         f"acceptance runs'), got {seeds}")


def _span(seeds) -> str:
    seeds = sorted(int(s) for s in seeds)
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"{seeds[0]}"
    return ",".join(map(str, seeds))


# ----------------------------------------------------------------------------------------------------------------------
# statistics

def bootstrap_mean(x, n: int = N_BOOTSTRAP, rng=None) -> tuple[float, float, float]:
    """Mean of ``x`` and the 5 / 95 percentiles of the means of ``n`` resamples (seeds with replacement)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(0) if rng is None else rng
    means = x[rng.integers(0, x.size, (n, x.size))].mean(axis=1)
    return float(x.mean()), float(np.percentile(means, 5)), float(np.percentile(means, 95))


def bootstrap_ratio(a, b, n: int = N_BOOTSTRAP, rng=None) -> tuple[float, float, float]:
    """mean(a) / mean(b) over paired seeds, and the 5 / 95 percentiles of the ratio of resampled means."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if a.size == 0 or b.mean() <= 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(0) if rng is None else rng
    idx = rng.integers(0, a.size, (n, a.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = a[idx].mean(axis=1) / b[idx].mean(axis=1)
    r = r[np.isfinite(r)]
    return float(a.mean() / b.mean()), float(np.percentile(r, 5)), float(np.percentile(r, 95))


def sweep_curves(rows: list[dict], levels: list[Level]) -> list[dict]:
    """Per level: each metric's mean and 90 % interval per estimator, and the factor graph / deterministic ratio."""
    out = []
    for lv in levels:
        sub = [r for r in rows if r["detection"] == lv.spec]
        by_seed: dict[int, dict[str, dict]] = {}
        for r in sub:
            by_seed.setdefault(int(r["seed"]), {})[r["estimator"]] = r
        seeds = sorted(s for s, v in by_seed.items() if all(e in v for e in ESTIMATORS))
        rec = {"family": lv.family, "s": lv.s, "spec": lv.spec, "tag": lv.tag, "seeds": seeds}
        for key in METRICS:
            vals = {e: [by_seed[s][e][key] for s in seeds] for e in ESTIMATORS}
            for e in ESTIMATORS:
                rec[f"{key}|{e}"] = bootstrap_mean(vals[e])
            rec[f"{key}|ratio"] = bootstrap_ratio(vals["factor_graph"], vals["deterministic"])
        out.append(rec)
    return out


# ----------------------------------------------------------------------------------------------------------------------
# tables, block and figure

def _ci(t) -> str:
    m, lo, hi = t
    return "–" if not np.isfinite(m) else f"{m:.3f} [{lo:.3f}, {hi:.3f}]"


def curves_table(curves: list[dict]) -> str:
    heads = ["failure modes", "s", "n",
             "robot map: factor graph [m]", "robot map: Algorithm 1 [m]", "robot ratio",
             "inference: factor graph [m]", "inference: deterministic [m]", "inference ratio"]
    cells = []
    for c in curves:
        fam = {"joint": "fp + miss + confusion", "preset": c["tag"]}.get(c["family"], f"{c['family']} alone")
        cells.append([fam, f"{c['s']:g}", str(len(c["seeds"])),
                      *(_ci(c[f"mean_smcc_robot|{e}"]) for e in (*ESTIMATORS, "ratio")),
                      *(_ci(c[f"mean_smcc_inference|{e}"]) for e in (*ESTIMATORS, "ratio"))])
    return markdown_table(heads, cells)


def readme_block(curves: list[dict], meta: dict, figure: str = "docs/figures/noise_sweep.png") -> str:
    """The README block: what was run (with the command), the figure and the table."""
    return "\n".join([
        f"{meta['scenario']}, {meta['household']} household, {meta['duration_s']:g} s, evaluation seeds "
        f"{meta['seeds']} ({meta['n_seeds']}); episode-mean SMCC per object, mean over seeds [bootstrap 90 % "
        f"interval]; ratio = factor graph / deterministic of the means. `s` scales the detector failure modes of "
        f"`paper_like` (s = 1; s = 0: none; the depth, mask and keypoint noise stay `paper_like`'s); "
        f"`cluttered` is placed at its false-positive rate over `paper_like`'s. Produced by `{meta['command']}` "
        f"({meta['core_min']:.0f} min of one core on this 2-core machine).",
        "",
        f"![noise sweep]({figure})",
        "",
        curves_table(curves),
    ])


def plot_sweep(curves: list[dict], path: Path, paper_inference_m: tuple[float, float] | None = None) -> Path:
    """Three panels over ``s``: robot-map error, inference error (both pipelines, mean and 90 % band of the joint
    curve) and the ratio factor graph / deterministic; each failure mode alone in its colour, named presets as
    purple points, ``s = 1`` (``paper_like``) and the paper's Table I range marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    colours = {"joint": "black", "fp": "tab:red", "miss": "tab:blue", "confusion": "tab:green"}
    names = {"joint": "fp + miss + confusion", "fp": "fp alone", "miss": "miss alone", "confusion": "confusion alone"}
    fig, axes = plt.subplots(1, 3, figsize=(11.0, 3.7))
    panels = [("mean_smcc_robot", ("factor_graph", "deterministic"), "robot-map error [m/object]"),
              ("mean_smcc_inference", ("factor_graph", "deterministic"), "inference error [m/object]"),
              (None, ("mean_smcc_inference|ratio", "mean_smcc_robot|ratio"), "factor graph / deterministic")]
    s_max = max([c["s"] for c in curves] + [1.0])
    for ax, (key, series, label) in zip(axes, panels):
        for fam in FAMILIES:
            own = [c for c in curves if c["family"] == fam]
            if not own:
                continue
            zero = [c for c in curves if c["family"] == "joint" and c["s"] == 0.0] if fam != "joint" else []
            pts = sorted(own + zero, key=lambda c: c["s"])
            s = np.array([c["s"] for c in pts])
            for col, ls in zip(series, ("-", "--" if key else ":")):
                col = f"{key}|{col}" if key else col
                m, lo, hi = (np.array([c[col][i] for c in pts]) for i in range(3))
                ax.plot(s, m, ls, color=colours[fam], marker="o", ms=3, lw=1.3 if fam == "joint" else 0.9)
                if fam == "joint":
                    ax.fill_between(s, lo, hi, color=colours[fam], alpha=0.12, lw=0)
        for c in (c for c in curves if c["family"] == "preset"):
            for col, marker in zip(series, ("s", "D")):
                col = f"{key}|{col}" if key else col
                m, lo, hi = c[col]
                ax.errorbar([c["s"]], [m], yerr=[[max(m - lo, 0)], [max(hi - m, 0)]], fmt=marker, color="tab:purple",
                            ms=4, capsize=2, mfc="tab:purple" if marker == "s" else "none")
                if marker == "s":
                    ax.annotate(c["tag"], (c["s"], m), textcoords="offset points", xytext=(-8, 6), fontsize=7,
                                color="tab:purple", ha="right")
        ax.axvline(1.0, color="tab:orange", lw=0.8)
        ax.text(1.05, 0.02, "paper_like", transform=ax.get_xaxis_transform(), fontsize=6.5, color="tab:orange",
                rotation=90, va="bottom")
        if key == "mean_smcc_inference" and paper_inference_m is not None:
            ax.axhspan(*paper_inference_m, color="tab:orange", alpha=0.3, lw=0)
            ax.text(0.02, paper_inference_m[1], "paper, Table I", transform=ax.get_yaxis_transform(), fontsize=6.5,
                    color="tab:orange", va="bottom")
        ax.set_xscale("symlog", linthresh=1.0, linscale=0.6)
        ax.set_xlim(-0.1, s_max * 1.4)
        ax.set_xlabel("noise level s (× paper_like's detector failure rates)", fontsize=7.5)
        ax.set_ylabel(label, fontsize=8)
        if key:
            ax.set_yscale("log")
        else:
            ax.axhline(1.0, color="grey", lw=0.6)
        ax.tick_params(labelsize=7)
    handles = [Line2D([], [], color=colours[f], marker="o", ms=3, label=names[f]) for f in FAMILIES
               if any(c["family"] == f for c in curves)]
    handles += [Line2D([], [], color="grey", ls="-", label="factor graph"),
                Line2D([], [], color="grey", ls="--", label="deterministic (Algorithm 1)")]
    if any(c["family"] == "preset" for c in curves):
        handles.append(Line2D([], [], color="tab:purple", marker="s", ls="none", label="named preset (at its FP ratio)"))
    fig.legend(handles=handles, fontsize=7, loc="lower center", ncol=len(handles), frameon=False)
    axes[0].set_title("robot map", fontsize=8)
    axes[1].set_title("person-belief inference", fontsize=8)
    axes[2].set_title("ratio of the means (solid: inference, dotted: robot map)", fontsize=8)
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------------------------------------------------
# presets table (docs/noise_presets.md)

#: Where each preset's numbers come from (the cells themselves are computed from NoiseModelParams.preset).
PRESET_SOURCES = {
    "clean": "ground truth through the noise model's code path: no detector failures, exact depth",
    "paper_like": "false positives and confusion fitted on StaticWalkthrough (30 s, seeds 0-9) to the paper's static "
                  "walk-through floor, checked on ParentsAreOut (seeds 0-9) against its Table I (`python "
                  "experiments/noise_sweep.py calibrate`, below); recall curve, depth, mask and keypoint noise as "
                  "`cluttered`",
    "cluttered": "a detector run at a low threshold in a cluttered home: 90 % recall on large objects, half at "
                 "150 px; three false positives a second; 10 % confusion within look-alike groups; Kinect depth "
                 "noise (Nguyen et al. 2012: 1.5 mm + 1.9 mm/m² z²)",
    "hard": "a stress test beyond `cluttered`: every failure mode worse, twice the depth noise",
}
PRESET_BLOCK = "preset-table"


def _pct(x: float) -> str:
    return f"{100 * x:.3g} %"


def preset_rows() -> list[list[str]]:
    """One row per preset: the numbers as :meth:`NoiseModelParams.preset` holds them."""
    rows = []
    for name in PRESETS:
        p = NoiseModelParams.preset(name)
        sigma_2m = p.depth_sigma_base_m + p.depth_sigma_quad_per_m * 4.0
        a50 = "–" if p.detect_area50_px <= 0 else f"{p.detect_area50_px:g} px"
        rows.append([f"`{name}`", _pct(1 - p.detect_prob_max), a50, f"{p.false_positives_per_frame:g}",
                     f"{10 * p.false_positives_per_frame:g}", _pct(p.confusion_prob),
                     f"{1e3 * p.depth_sigma_base_m:g} + {1e3 * p.depth_sigma_quad_per_m:g} z² ({1e3 * sigma_2m:.1f} at 2 m)",
                     _pct(p.depth_dropout_prob), PRESET_SOURCES[name]])
    return rows


def preset_table() -> str:
    heads = ["preset", "miss rate, large objects", "recall halves at", "false positives / frame", "per s at 10 Hz",
             "confusion (within group)", "depth σ [mm], z in m", "depth drop-outs", "source"]
    return markdown_table(heads, preset_rows())


def write_preset_table(doc: Path = PRESET_DOC, check: bool = False) -> bool:
    """Replace (or with ``check`` compare) the block ``preset-table`` of ``doc``; True when it is up to date."""
    text = doc.read_text()
    start, end = f"<!-- {PRESET_BLOCK}:start -->\n", f"<!-- {PRESET_BLOCK}:end -->"
    if start not in text or end not in text:
        raise SystemExit(f"{doc} has no {PRESET_BLOCK} markers")
    head, rest = text.split(start, 1)
    body, tail = rest.split(end, 1)
    new = preset_table() + "\n"
    if check:
        return body == new
    doc.write_text(head + start + new + end + tail)
    return True


# ----------------------------------------------------------------------------------------------------------------------
# calibrate

def _paper_reference() -> dict:
    from tmm_prob.assist.activities import load_activity_map

    ref = load_activity_map().paper_reference
    table = ref["ablation_table_mean_inference_error_m"]["rows"]
    return {"static_floor_m": ref["static_walkthrough_floor_m"]["perception_stack"],
            "static_floor_gt_m": ref["static_walkthrough_floor_m"]["ground_truth_perception"],
            "table1_m": (min(r[-1] for r in table), max(r[-1] for r in table))}


def _variant_stats(out_dir: Path) -> dict:
    try:
        return json.loads((out_dir / "paths.json").read_text())["variant_stats"]
    except (OSError, KeyError, ValueError):
        return {}


def _frame_max(out_dir: Path, variant: Variant, skip_s: float = 2.0) -> float:
    """Largest SMCC(β_robot, β_true) of ``variant`` after the first ``skip_s`` seconds (from frames.csv)."""
    import pandas as pd

    try:
        df = pd.read_csv(out_dir / "frames.csv")
    except OSError:
        return float("nan")
    sel = (df["estimator"] == variant.estimator) & (df["detection"] == variant.detection) & (df["t"] >= skip_s)
    return float(df.loc[sel, "smcc_robot"].max()) if sel.any() else float("nan")


def _spread(values) -> str:
    """``mean [min, max]`` of the finite values."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return "–" if v.size == 0 else f"{v.mean():.3f} [{v.min():.3f}, {v.max():.3f}]"


def calibration_table(rows: list[dict]) -> str:
    """Per spec: the effective rates on the episodes and Algorithm 1's errors (mean over seeds, [min, max])."""
    heads = ["perception", "estimator", "n", "FP / frame", "miss / candidate", "confused / detection",
             "robot map, mean [m]", "robot map, final [m]", "robot map, largest [m]", "inference, mean [m]"]
    cells = []
    for spec in dict.fromkeys(r["detection"] for r in rows):
        for est in dict.fromkeys(r["estimator"] for r in rows):
            sub = [r for r in rows if r["detection"] == spec and r["estimator"] == est]
            if not sub:
                continue

            keys = ("fp_per_frame", "miss_rate", "confusion_rate", "mean_smcc_robot", "final_smcc_robot",
                    "max_smcc_robot", "mean_smcc_inference")
            cells.append([spec.replace("noise_model:", ""), est, str(len(sub)),
                          *(_spread([r[k] for r in sub]) for k in keys)])
    return markdown_table(heads, cells)


def calibrate(args) -> int:
    seeds = args.seeds or list(TRAINING_SEEDS)
    _check_seeds(seeds, "calibrate")
    specs = ["ground_truth"] + [s if s.startswith("noise_model:") else f"noise_model:{s}" for s in args.specs]
    variants = [Variant(e, s, s, "astar") for s in specs for e in args.estimators]
    base = RunConfig(scenario=args.scenario, duration_s=args.duration, curve_every=args.curve_every,
                     metrics_every=10 * args.curve_every, expected_smcc_samples=16)
    out = Path(args.out) / f"calibrate_{args.scenario}" / args.tag
    jobs = with_noise_hash(make_jobs(base, variants, seeds, out_dir=out / "runs"))
    t0 = time.perf_counter()
    rows, errors = run_sweep(jobs, max_workers=args.jobs if args.jobs > 1 else 0, rows_dir=out / "rows",
                             progress=progress_bar("calibrate", total=len(jobs), unit="episode"))
    for e in errors:
        print("failed:", e)
    by_id = {j["id"]: j for j in jobs}
    for r in rows:
        job = next(j for j in by_id.values() if j["config"]["seed"] == r["seed"])
        v = Variant(r["estimator"], r["detection"], r["pose"], r["trajectory"])
        st = _variant_stats(Path(job["out"])).get(v.name, {})
        frames = st.get("perception.frames", 0)
        fp = st.get("perception.false_positive", 0)
        det = max(st.get("perception.observations", 0) - fp, 0)
        miss = st.get("perception.missed_detection", 0)
        r["fp_per_frame"] = fp / frames if frames else float("nan")
        r["miss_rate"] = miss / (miss + det) if (miss + det) else float("nan")
        r["confusion_rate"] = st.get("perception.class_confused", 0) / det if det else float("nan")
        r["max_smcc_robot"] = _frame_max(Path(job["out"]), v)
    save_rows(rows, out)
    ref = _paper_reference()
    command = (f"python experiments/noise_sweep.py calibrate --scenario {args.scenario} --tag {args.tag} "
               f"--specs {' '.join(args.specs)}"
               + (f" --estimators {' '.join(args.estimators)}" if list(args.estimators) != ["deterministic"] else "")
               + (f" --duration {args.duration:g}" if args.duration is not None else ""))
    text = "\n".join([
        f"{args.scenario}, default household, {'default length' if args.duration is None else f'{args.duration:g} s'}, "
        f"training seeds {_span(seeds)}; mean over seeds [min, max]; `{command}`.",
        "",
        f"Paper: static walk-through floor {ref['static_floor_m']:g} m with OWLv2 + SAM2 "
        f"({ref['static_floor_gt_m']:g} m with ground-truth perception); Table I inference error "
        f"{ref['table1_m'][0]:g}-{ref['table1_m'][1]:g} m.",
        "",
        calibration_table(rows),
    ])
    (out / "table.md").write_text(text + "\n")
    print(text)
    print(f"({(time.perf_counter() - t0) / 60:.1f} min)")
    if args.doc_block and not replace_block(args.doc_block, text, PRESET_DOC):
        print(f"{PRESET_DOC.relative_to(ROOT)} has no {args.doc_block} markers; not written")
    return 1 if errors else 0


# ----------------------------------------------------------------------------------------------------------------------
# sweep

def _core_minutes(rows_dir: Path, jobs: list[dict]) -> float:
    """Minutes the jobs took, summed over their records (each job runs on one core; a resumed job counts once)."""
    total = 0.0
    for job in jobs:
        try:
            total += float(json.loads((rows_dir / f"{job['id']}.json").read_text())["timings"]["total"])
        except (OSError, KeyError, ValueError, TypeError):
            pass
    return total / 60.0


def sweep(args) -> int:
    quick = args.quick
    seeds = args.seeds or ([FIRST_EVALUATION_SEED] if quick else list(range(FIRST_EVALUATION_SEED, 28)))
    _check_seeds(seeds, "sweep")
    if quick:
        levels = sweep_levels(joint=(0.0, 1.0), alone=(), extra_presets=())
    else:
        levels = sweep_levels(tuple(args.levels), tuple(args.alone_levels))
    duration = 1.0 if quick else args.duration
    base = RunConfig(scenario=args.scenario, household=args.household, duration_s=duration,
                     curve_every=5, metrics_every=25, expected_smcc_samples=8)
    out = Path(args.out or (OUT / ("quick" if quick else "sweep")))
    jobs = sweep_jobs(base, seeds, levels)
    t0 = time.perf_counter()
    meta_path = out / "meta.json"
    if args.from_results:
        rows = load_rows(out).to_dict("records")
        meta = json.loads(meta_path.read_text())
    else:
        rows, errors = run_sweep(jobs, max_workers=args.jobs if args.jobs > 1 else 0, rows_dir=out / "rows",
                                 progress=progress_bar("noise sweep", total=len(jobs), unit="episode"))
        for e in errors:
            print("failed:", e)
        save_rows(rows, out)
        cmd = ["python experiments/noise_sweep.py sweep"] + (["--quick"] if quick else []) + [
            f"--seeds {_span(seeds)}"] + ([f"--duration {duration:g}"] if duration is not None and not quick else [])
        meta = {"scenario": base.scenario, "household": base.household,
                "duration_s": duration if duration is not None else 60.0, "seeds": _span(seeds),
                "n_seeds": len(seeds), "command": " ".join(cmd), "wall_min": (time.perf_counter() - t0) / 60,
                "core_min": _core_minutes(out / "rows", jobs), "levels": [lv._asdict() for lv in levels],
                "failed": errors}
        out.mkdir(parents=True, exist_ok=True)
        meta_path.write_text(json.dumps(meta, indent=1))
    curves = sweep_curves(rows, levels)
    (out / "curves.json").write_text(json.dumps(curves, indent=1))
    table = curves_table(curves)
    (out / "table.md").write_text(table + "\n")
    print(table)
    ref = _paper_reference()
    plot_sweep(curves, out / "noise_sweep.png", ref["table1_m"])
    figure = Path(args.figure) if args.figure else (None if quick else FIGURE)
    if figure is not None:
        figure.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / "noise_sweep.png", figure)
    rel = str(figure.relative_to(ROOT)) if figure is not None and figure.is_relative_to(ROOT) else str(
        figure or out / "noise_sweep.png")
    block = readme_block(curves, meta, rel)
    if args.block_out:
        Path(args.block_out).write_text(block + "\n")
    if args.readme_block:
        replace_block(args.readme_block, block)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="mode", required=True)
    c = sub.add_parser("calibrate", help="the presets' effect on Algorithm 1 on training seeds")
    c.add_argument("--seeds", type=parse_seeds, default=None, help="training seeds (default 0-9)")
    c.add_argument("--scenario", default="StaticWalkthrough", choices=("StaticWalkthrough", "ParentsAreOut"))
    c.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    c.add_argument("--specs", nargs="+", default=list(CALIBRATION_SPECS), help="noise specs (ground truth is added)")
    c.add_argument("--estimators", nargs="+", default=["deterministic"], choices=ESTIMATORS)
    c.add_argument("--tag", default="knobs", help="name of this calibration run's folder")
    c.add_argument("--curve-every", type=int, default=5)
    c.add_argument("--doc-block", default=None, help="write the table into docs/noise_presets.md between its markers")
    s = sub.add_parser("sweep", help="both pipelines over the noise level (evaluation seeds)")
    s.add_argument("--seeds", type=parse_seeds, default=None, help="evaluation seeds (default 20-27)")
    s.add_argument("--scenario", default="ParentsAreOut")
    s.add_argument("--household", default="default")
    s.add_argument("--duration", type=float, default=30.0, help="seconds (default 30)")
    s.add_argument("--levels", type=float, nargs="+", default=list(JOINT_LEVELS))
    s.add_argument("--alone-levels", type=float, nargs="+", default=list(ALONE_LEVELS))
    s.add_argument("--quick", action="store_true", help="seed 20, 1 s, s in {0, 1}: a smoke test")
    s.add_argument("--from-results", action="store_true", help="rebuild table, figure and block from --out")
    s.add_argument("--figure", default=None, help=f"figure path (default {FIGURE.relative_to(ROOT)}; none with --quick)")
    s.add_argument("--block-out", default=None, help="write the README block to this file")
    s.add_argument("--readme-block", default=None, help="write the README block into README.md between its markers")
    c.add_argument("--out", default=str(OUT), help="results folder (a calibrate_<scenario>/<tag> folder in it)")
    s.add_argument("--out", default=None, help="results folder (default results/noise_sweep/sweep, .../quick)")
    for p in (c, s):
        p.add_argument("--jobs", type=int, default=1, help="worker processes (1: in this process)")
    pt = sub.add_parser("presets", help="write (or --check) the preset table of docs/noise_presets.md")
    pt.add_argument("--check", action="store_true")
    pt.add_argument("--readme-block", default=None, help="also write the table into README.md between its markers")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    if args.mode == "calibrate":
        return calibrate(args)
    if args.mode == "sweep":
        return sweep(args)
    ok = write_preset_table(check=args.check)
    if args.check and not ok:
        print(f"{PRESET_DOC.relative_to(ROOT)} is out of date: run python experiments/noise_sweep.py presets")
        return 1
    if args.readme_block and not args.check:
        note = ("Generated from `NoiseModelParams.preset` by `python experiments/noise_sweep.py presets`; sources "
                "and measurements in docs/noise_presets.md.")
        replace_block(args.readme_block, note + "\n\n" + preset_table())
        # the calibrated preset's static walk-through floor, as the calibration run wrote it into the docs page
        import re

        found = re.search(r"<!-- calibration-static:start -->\n(.*?)<!-- calibration-static:end -->",
                          PRESET_DOC.read_text(), re.S)
        if found:
            replace_block("noise-static", f"From {PRESET_DOC.relative_to(ROOT)} (block `calibration-static`):\n\n"
                          + found.group(1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

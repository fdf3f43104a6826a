"""Report folders: the figure, the table, the beliefs and a short Markdown/HTML summary of a run.

This is the file-and-plot layer (evo's ``tools``): it takes result objects
from :mod:`tmm_prob.experiments` and writes them; no estimation happens here.
"""

from __future__ import annotations

import html
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .experiments import EpisodeResult

__all__ = ["write_report", "summary_table", "markdown_table", "aggregate", "ablation_table", "COMPARISON_COLUMNS"]

#: Columns of the comparison table: summary key -> heading.
COMPARISON_COLUMNS = {
    "estimator": "estimator",
    "mean_smcc_inference": "mean SMCC(β̂_h, β_h) [m]",
    "final_smcc_inference": "final SMCC(β̂_h, β_h) [m]",
    "final_smcc_human_truth": "final SMCC(β_h, β_true) [m]",
    "final_smcc_robot": "final SMCC(β_r, β_true) [m]",
    "final_coverage_robot": "coverage β_r (95 %)",
    "final_coverage_human": "coverage β̂_h (95 %)",
    "final_expected_smcc_inference_mean": "E[SMCC(β̂_h, β_h)] [m]",
    "final_expected_smcc_inference_std": "sd SMCC [m]",
    "final_predicted_smcc_inference_mean": "predicted SMCC [m]",
    "robot_update_ms_median": "robot update [ms]",
}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "–" if not np.isfinite(v) else f"{v:.3f}"
    return str(v)


def summary_table(rows: Sequence[dict], columns: dict[str, str] | None = None) -> tuple[list[str], list[list[str]]]:
    """Headings and formatted cells of a summary (``EpisodeResult.summary()`` rows)."""
    columns = columns or COMPARISON_COLUMNS
    heads = list(columns.values())
    cells = [[_fmt(r.get(k, float("nan"))) for k in columns] for r in rows]
    return heads, cells


def markdown_table(heads: Sequence[str], cells: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in cells]
    return "\n".join(lines)


def aggregate(rows: Sequence[dict], by: Sequence[str], value: str) -> list[dict]:
    """Mean ± std of ``value`` over the rows of each group of ``by`` (e.g. over seeds), with the count."""
    groups: dict[tuple, list[float]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in by), []).append(float(r[value]))
    out = []
    for key, vals in groups.items():
        arr = np.asarray(vals, float)
        out.append({**dict(zip(by, key)), "mean": float(np.nanmean(arr)), "std": float(np.nanstd(arr)),
                    "n": int(np.isfinite(arr).sum())})
    return out


def write_report(result: EpisodeResult, out_dir: str | Path, title: str | None = None) -> Path:
    """Write a report folder for one run: results, figure (PNG + PDF), table (CSV + Markdown), summary (MD + HTML).

    Returns the folder.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import plot_calibration, plot_smcc_curves, plot_topdown, save_figure
    from .metrics import calibration_curve

    out = Path(out_dir)
    result.save(out)
    cfg = result.config
    title = title or f"{cfg.scenario}, household {cfg.household}, seed {cfg.seed}"
    frames = {v.variant.estimator: v.frame_table() for v in result.variants.values()}

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1.25, 1]})
    plot_smcc_curves(axes[0], frames)
    axes[0].set_title(title, fontsize=9)
    prob = next((v for v in result.variants.values() if v.variant.estimator == "factor_graph"), None)
    any_v = next(iter(result.variants.values()))
    show = prob or any_v
    plot_topdown(axes[1], result.grid, result.truth["true"], show.beliefs["robot"], show.beliefs["human_inferred"],
                 result.truth["human_true"], result.person_path[:, 1:], show.inferred_path[:, 1:])
    axes[1].set_title(f"final beliefs [{show.variant.estimator}]", fontsize=9)
    fig.tight_layout()
    figure_paths = save_figure(fig, out / "figure")
    plt.close(fig)

    if prob is not None:
        fig, ax = plt.subplots(figsize=(4, 4))
        curves = {
            "β_robot vs β_true": calibration_curve(prob.beliefs["robot"], result.truth["true"]),
            "β̂_human vs β_human": calibration_curve(prob.beliefs["human_inferred"], result.truth["human_true"]),
        }
        plot_calibration(ax, curves)
        fig.tight_layout()
        save_figure(fig, out / "calibration")
        plt.close(fig)

    rows = result.summary()
    heads, cells = summary_table(rows)
    md_table = markdown_table(heads, cells)
    (out / "table.md").write_text(md_table + "\n")
    import csv

    with open(out / "table.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(COMPARISON_COLUMNS))
        for r in rows:
            w.writerow([r.get(k) for k in COMPARISON_COLUMNS])
    t = result.timings
    summary_md = "\n".join([
        f"# tmm_prob report — {title}",
        "",
        f"Episode: {cfg.scenario}, {len(next(iter(frames.values())))} frames at {cfg.rate_hz:g} Hz, "
        f"seed {cfg.seed}, household `{cfg.household}`.",
        "",
        md_table,
        "",
        f"![SMCC curves and final beliefs]({figure_paths[0].name})",
        "",
        f"Timings: total {t['total']:.1f} s (perception {t['perception']:.1f} s, metrics {t['metrics']:.1f} s).",
        "",
        "Files: `config.json` (what produced this), `frames.csv` / `frames.parquet` (per-frame figures of merit), "
        "`summary.json`, `events.json`, `beliefs/*.json` (final and checkpoint beliefs; "
        "`tmm-prob belief FILE --object ID` prints one object), `map.yaml` + `map.pgm`.",
    ])
    (out / "summary.md").write_text(summary_md + "\n")
    table_html = "<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in heads) + "</tr>" + "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in cells) + "</table>"
    (out / "summary.html").write_text(
        "<!doctype html><meta charset='utf-8'><title>tmm_prob report</title>"
        "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}td,th{padding:2px 8px;border-bottom:1px solid #ddd}</style>"
        f"<h1>{html.escape(title)}</h1>{table_html}<p><img src='{figure_paths[0].name}' width='100%'></p>"
        f"<pre>{html.escape(json.dumps(cfg.to_dict(), indent=1))}</pre>\n"
    )
    return out


#: Rows of the ablation table: the variant columns, as headings.
_ABLATION_KEYS = ("detection", "pose", "trajectory")


def ablation_table(rows: Sequence[dict], value: str = "mean_smcc_inference") -> tuple[list[str], list[list[str]]]:
    """The ablation table: one line per (detection, pose, trajectory), both estimators side by side (mean ± std, n).

    ``value`` defaults to the paper's figure, the mean inference error SMCC(β̂_human, β_human) per object over the episode.
    """
    agg = aggregate(rows, by=(*_ABLATION_KEYS, "estimator"), value=value)
    estimators = list(dict.fromkeys(r["estimator"] for r in agg))
    combos = list(dict.fromkeys(tuple(r[k] for k in _ABLATION_KEYS) for r in agg))
    index = {(tuple(r[k] for k in _ABLATION_KEYS), r["estimator"]): r for r in agg}
    heads = ["detection", "pose", "trajectory"] + [f"{e} [m]" for e in estimators] + ["n seeds"]
    cells = []
    for c in combos:
        row = list(c)
        ns = []
        for e in estimators:
            r = index.get((c, e))
            row.append("–" if r is None else f"{r['mean']:.3f} ± {r['std']:.3f}")
            ns.append(0 if r is None else r["n"])
        row.append(str(min(ns)))
        cells.append(row)
    return heads, cells

"""Report folders: the figure, the table, the beliefs and a short Markdown/HTML summary of a run.

This is the file-and-plot layer (evo's ``tools``): it takes result objects
from :mod:`tmm_prob.experiments` and writes them; no estimation happens here.
The summary explains itself to a newcomer: a verdict written from the numbers
(:func:`verdict`), a reading of the uncertainty (:func:`uncertainty_reading`),
what every column and symbol means (:data:`COLUMN_HELP`, :data:`DEFINITIONS`),
and the figure and calibration plot with captions.  The HTML page needs nothing
outside its folder (no script, no external URL; images referenced relatively).
"""

from __future__ import annotations

import html
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .experiments import EpisodeResult

__all__ = [
    "write_report",
    "summary_table",
    "markdown_table",
    "aggregate",
    "ablation_table",
    "verdict",
    "compare_estimators",
    "uncertainty_reading",
    "episode_line",
    "COMPARISON_COLUMNS",
    "COLUMN_HELP",
    "DEFINITIONS",
    "VERDICT_FIGURES",
    "TIE_RTOL",
]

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

#: What each column of the comparison table means (summary key -> sentence); "final" is the episode's last frame.
COLUMN_HELP = {
    "estimator": "`factor_graph`: the probabilistic pipeline (a GTSAM factor graph for the robot's map, a "
                 "probabilistic inference of the person's belief, both with uncertainty); `deterministic`: the "
                 "paper's baseline (Kolb et al., Algorithm 1: every object is where it was last seen, no uncertainty).",
    "mean_smcc_inference": "the inference error SMCC(β̂_human, β_human) averaged over the scored frames of the "
                           "episode — the paper's figure. Lower is better.",
    "final_smcc_inference": "the inference error SMCC(β̂_human, β_human) at the last frame. Lower is better.",
    "final_smcc_human_truth": "how wrong the person is at the end, SMCC(β_human, β_true); the simulator's, the same "
                              "for both estimators. An inference that assumed the person knows what the robot knows "
                              "would be about this far off.",
    "final_smcc_robot": "how wrong the robot's map is at the end, SMCC(β_robot, β_true). Lower is better.",
    "final_coverage_robot": "fraction of the tracked objects whose true position lies inside the robot's 95 % "
                            "credible ellipsoid, at the end; about 0.95 is calibrated, more is conservative, less "
                            "is overconfident.",
    "final_coverage_human": "fraction of the objects whose position in β_human lies inside β̂_human's 95 % credible "
                            "region (the whole mixture), at the end; about 0.95 is calibrated.",
    "final_expected_smcc_inference_mean": "expected SMCC: the mean of SMCC(x, β_human) over positions x drawn "
                                          "from β̂_human (needs the truth), at the end.",
    "final_expected_smcc_inference_std": "the standard deviation of that SMCC over the draws.",
    "final_predicted_smcc_inference_mean": "predicted SMCC: the error β̂_human predicts for its own point "
                                           "estimate, the mean of SMCC(point estimate, x) over x drawn from "
                                           "β̂_human — computed without the truth, so a running system can report "
                                           "it. A calibrated belief's predicted SMCC is close to the realised "
                                           "final SMCC(β̂_h, β_h).",
    "robot_update_ms_median": "median wall time of one robot-estimator update, milliseconds.",
}

#: The symbols and figures of merit the report uses: term -> definition.
DEFINITIONS = {
    "SMCC": "Summed Minimum Cost by Class (Kolb et al., section V): within each object class, the minimum-cost "
            "one-to-one assignment between the positions of the two belief sets (Hungarian algorithm, Euclidean "
            "distance; objects of one class are interchangeable), summed over the classes and divided by the "
            "number of objects — metres per object. 0 means the two sets agree; lower is better.",
    "β_true": "the true positions of the objects (the simulator's).",
    "β_robot (β_r)": "the robot's map: its estimate of every object's position (the factor graph also keeps a "
                     "covariance; the deterministic baseline keeps the last-seen position only).",
    "β_human (β_h)": "what the person really believes about where the objects are — the simulator's ground "
                     "truth (the paper's Algorithm 1 fed what the person's own eyes see). The robot never sees it; "
                     "it is used only to score.",
    "β̂_human (β̂_h)": "the robot's inference of β_human, from its own map and from where it saw the person go "
                      "and look.",
    "coverage (95 %)": "the fraction of true positions inside the belief's 95 % credible regions; about 0.95 means "
                       "the stated uncertainty is right (calibrated), more means the regions are too large "
                       "(conservative), less that they are too small (overconfident).",
    "expected / predicted SMCC": "the error the belief expects of itself: expected SMCC compares draws from "
                                 "β̂_human with the truth β_human; predicted SMCC compares β̂_human's point "
                                 "estimate with draws from β̂_human and needs no truth. When the belief is "
                                 "calibrated, the predicted SMCC matches the realised SMCC(β̂_h, β_h).",
    "–": "not defined: the deterministic baseline reports no uncertainty.",
}

#: The four figures the verdict compares: summary key -> (what, when).
VERDICT_FIGURES = {
    "final_smcc_robot": ("robot", "at the end"),
    "mean_smcc_robot": ("robot", "averaged over the episode"),
    "final_smcc_inference": ("inference", "at the end"),
    "mean_smcc_inference": ("inference", "averaged over the episode"),
}
_PROB, _DET = "factor_graph", "deterministic"
#: Relative difference below which two errors count as a tie (0.5 %).
TIE_RTOL = 0.005
#: Coverage within this distance of the nominal 0.95 reads as calibrated.
COVERAGE_TOL = 0.03
#: A predicted SMCC within this relative distance of the realised one reads as calibrated (the README's target).
PREDICTED_RTOL = 0.2


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "–" if not np.isfinite(v) else f"{v:.3f}"
    return str(v)


def _sig(v: float, digits: int = 3) -> str:
    """``v`` to ``digits`` significant digits, trailing zeros kept (0.250, 11.2, 123)."""
    if v == 0 or not np.isfinite(v):
        return "0" if v == 0 else "n/a"
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(v))))
    return f"{v:.{decimals}f}"


def _m(v: float) -> str:
    """A distance in metres, 3 significant digits; under 0.1 m in millimetres."""
    if not np.isfinite(v):
        return "n/a"
    return f"{_sig(1e3 * v)} mm" if abs(v) < 0.1 else f"{_sig(v)} m"


def _m2(a: float, b: float, *others: float) -> tuple[str, str]:
    """Two distances in one unit (millimetres when they and ``others`` are all under 0.1 m), 3 significant digits."""
    big = [abs(v) >= 0.1 for v in (a, b, *others) if np.isfinite(v)]
    if any(big):
        return tuple(f"{_sig(v)} m" if np.isfinite(v) else "n/a" for v in (a, b))
    return _m(a), _m(b)


def _ratio(v: float) -> str:
    return f"{_sig(v)}×"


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


# -- the verdict: pure functions of the summary rows -------------------------------------------
_PIPELINE_KEYS = ("detection", "pose", "trajectory")
_NAMES = {_PROB: "the factor graph", _DET: "the deterministic baseline"}
_AREAS = {
    "robot": "On the robot's map, SMCC(β_robot, β_true),",
    "inference": "On inferring what the person believes, SMCC(β̂_human, β_human),",
}
_SHORT = {
    "final_smcc_robot": "the final robot map error",
    "mean_smcc_robot": "the mean robot map error",
    "final_smcc_inference": "the final inference error",
    "mean_smcc_inference": "the mean inference error",
}


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _pairs(rows: Sequence[dict]) -> list[tuple[tuple, dict, dict]]:
    """(pipeline, factor-graph row, deterministic row) for each pipeline that ran both estimators."""
    by: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        by.setdefault(tuple(r.get(k) for k in _PIPELINE_KEYS), {}).setdefault(r.get("estimator"), r)
    return [(key, e[_PROB], e[_DET]) for key, e in by.items() if _PROB in e and _DET in e]


def _judge(prob: float, det: float) -> tuple[str | None, float]:
    """Winner (lower error) of one figure and the ratio worse / better; None where a value is missing."""
    if not (np.isfinite(prob) and np.isfinite(det)):
        return None, float("nan")
    if math.isclose(prob, det, rel_tol=TIE_RTOL, abs_tol=1e-6):
        return "tie", 1.0
    lo, hi = sorted((prob, det))
    return (_PROB if prob < det else _DET), (hi / lo if lo > 0 else float("inf"))


def compare_estimators(rows: Sequence[dict]) -> list[dict[str, Any]]:
    """Which estimator did better on each figure of :data:`VERDICT_FIGURES` (lower is better).

    Parameters
    ----------
    rows : sequence of dict
        ``EpisodeResult.summary()`` rows; the factor-graph and deterministic rows of each pipeline
        (detection, pose, trajectory) are compared.

    Returns
    -------
    list of dict
        One per pipeline and figure: ``pipeline``, ``figure`` (summary key), ``area`` (``robot`` or
        ``inference``), ``when``, ``factor_graph`` and ``deterministic`` (metres), ``winner``
        (``"factor_graph"``, ``"deterministic"``, ``"tie"`` — within :data:`TIE_RTOL` — or None when a
        value is missing) and ``ratio`` (the larger error over the smaller).
    """
    out = []
    for key, prob, det in _pairs(rows):
        for fig, (area, when) in VERDICT_FIGURES.items():
            a, b = _num(prob.get(fig)), _num(det.get(fig))
            winner, ratio = _judge(a, b)
            out.append({"pipeline": key, "figure": fig, "area": area, "when": when, _PROB: a, _DET: b,
                        "winner": winner, "ratio": ratio})
    return out


def _phrase(c: dict, *others: float) -> str:
    """One comparison as a clause: who did better, by how much (in the unit that ``others`` need too)."""
    w = c["winner"]
    if w is None:
        return "there is no number to compare"
    if w == "tie":
        return "the two are tied ({} against {})".format(*_m2(c[_PROB], c[_DET], *others))
    lose = _DET if w == _PROB else _PROB
    a, b = _m2(c[w], c[lose], *others)
    return f"{_NAMES[w]} did better ({a} against {b}, {_lower(c['ratio'])})"


def _lower(ratio: float) -> str:
    return f"{_ratio(ratio)} lower" if math.isfinite(ratio) else "lower; the other is exactly 0"


def _area_sentence(area: str, final: dict, mean: dict) -> str:
    """The verdict on one area, its four numbers in one unit."""
    lead = _AREAS[area]
    values = (final[_PROB], final[_DET], mean[_PROB], mean[_DET])
    if final["winner"] == mean["winner"] and final["winner"] in (_PROB, _DET):
        w = final["winner"]
        lose = _DET if w == _PROB else _PROB

        def part(c: dict) -> str:
            a, b = _m2(c[w], c[lose], *values)
            return f"{a} against {b} {c['when']} ({_lower(c['ratio'])})"

        return f"{lead} **{_NAMES[w]} did better**: {part(final)}, and {part(mean)}."
    if final["winner"] == mean["winner"] == "tie":
        (a, b), (c, d) = _m2(*values), _m2(*values[2:], *values[:2])
        return f"{lead} the two are tied: {a} against {b} at the end, {c} against {d} averaged over the episode."
    return (f"{lead} the result is **mixed**: at the end {_phrase(final, *values)}; averaged over the episode "
            f"{_phrase(mean, *values)}.")


def verdict(rows: Sequence[dict]) -> str:
    """A short paragraph, written from the numbers, on which estimator did better on which figure.

    It compares the factor graph (probabilistic) with the deterministic baseline on the robot's map
    error SMCC(β_robot, β_true) and the human-belief inference error SMCC(β̂_human, β_human), each at
    the end and averaged over the episode (:func:`compare_estimators`), says by what ratio, and counts
    the figures each wins — including when the probabilistic estimator loses.  A pure function of the
    summary rows (``EpisodeResult.summary()``); Markdown inline markup (``**bold**``, backticks).
    """
    pairs = _pairs(rows)
    if not pairs:
        names = ", ".join(sorted({str(r.get("estimator")) for r in rows})) or "none"
        return (f"Only one estimator ran ({names}), so there is no comparison: the numbers in the table "
                "describe it alone. Run `tmm-prob compare` for both side by side. Lower SMCC is better.")
    comps = compare_estimators(rows)
    paragraphs = []
    for key, prob, _ in pairs:
        mine = {c["figure"]: c for c in comps if c["pipeline"] == key}
        head = ("" if len(pairs) == 1 else
                f"Detection `{key[0]}`, pose `{key[1]}`, trajectory `{key[2]}`: ")
        parts = [head + "The probabilistic estimator (`factor_graph`) and the deterministic baseline "
                 "(`deterministic`) ran on identical inputs; for every SMCC, lower is better."]
        for area in ("robot", "inference"):
            parts.append(_area_sentence(area, mine[f"final_smcc_{area}"], mine[f"mean_smcc_{area}"]))
        judged = [c for c in mine.values() if c["winner"] is not None]
        won = [c for c in judged if c["winner"] == _PROB]
        lost = [c for c in judged if c["winner"] == _DET]
        tied = [c for c in judged if c["winner"] == "tie"]
        if judged:
            tally = f"In all, the factor graph is better on {len(won)} of the {len(judged)} figures"
            if tied:
                tally += f", tied on {len(tied)}"
            if lost:
                tally += "; it loses on " + _join([_SHORT[c["figure"]] for c in lost])
            parts.append(tally + ".")
        human = _num(prob.get("final_smcc_human_truth"))
        if np.isfinite(human):
            parts.append(f"For scale: the person's own belief is {_m(human)} per object from the truth at the end "
                         "(SMCC(β_human, β_true)); an inference that assumed the person knows what the robot knows "
                         "would be about that far off.")
        parts.append("This is one episode; the README's comparison over seeds says how often each one wins.")
        paragraphs.append(" ".join(parts))
    return "\n\n".join(paragraphs)


def _join(items: Sequence[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _coverage_phrase(c: float) -> str:
    if not np.isfinite(c):
        return "not computed"
    if abs(c - 0.95) <= COVERAGE_TOL:
        return "about right: calibrated"
    if c > 0.95:
        return "conservative: the regions are larger than they need to be"
    return "overconfident: the regions are too small"


def uncertainty_reading(rows: Sequence[dict]) -> str:
    """How to read the factor graph's uncertainty figures in ``rows`` (coverage, expected / predicted SMCC).

    A pure function of the summary rows; coverage within :data:`COVERAGE_TOL` of 0.95 and a predicted
    SMCC within :data:`PREDICTED_RTOL` of the realised one read as calibrated.
    """
    prob = [r for r in rows if r.get("estimator") == _PROB]
    if not prob:
        return "No estimator in this run reports uncertainty (the deterministic baseline has none)."
    r = prob[0]
    cr, ch = _num(r.get("final_coverage_robot")), _num(r.get("final_coverage_human"))
    parts = [("Only the factor graph reports uncertainty (the deterministic baseline's cells are –). Coverage is "
              "the fraction of true positions inside the 95 % credible regions; about 0.95 is calibrated.")]
    parts.append(f"At the end, {_pct(cr)} of the objects' true positions lie inside the robot's 95 % ellipsoids "
                 f"({_coverage_phrase(cr)}), and {_pct(ch)} of β_human's positions inside β̂_human's 95 % regions "
                 f"({_coverage_phrase(ch)}).")
    pm, ps = _num(r.get("final_predicted_smcc_inference_mean")), _num(r.get("final_predicted_smcc_inference_std"))
    real = _num(r.get("final_smcc_inference"))
    if np.isfinite(pm) and np.isfinite(real) and pm > 0:
        q = real / pm
        if abs(q - 1) <= PREDICTED_RTOL:
            reading = "within ± 20 %: the belief knows about how wrong it is"
        elif q > 1:
            reading = "the belief underestimates its own error"
        else:
            reading = "the belief overestimates its own error"
        sd = f" ± {_m(ps)}" if np.isfinite(ps) else ""
        parts.append(f"Without the truth, β̂_human predicted its own final error at {_m(pm)}{sd} (predicted SMCC); "
                     f"the realised SMCC(β̂_human, β_human) is {_m(real)}, {_ratio(q)} the prediction ({reading}).")
    em, es = _num(r.get("final_expected_smcc_inference_mean")), _num(r.get("final_expected_smcc_inference_std"))
    if np.isfinite(em):
        parts.append(f"A random draw from β̂_human is {_m(em)}" + (f" ± {_m(es)}" if np.isfinite(es) else "")
                     + " from β_human (expected SMCC): more than the point estimate's error, because a draw adds "
                     "the belief's spread to the error of its most probable place.")
    return " ".join(parts)


def _pct(v: float) -> str:
    return "n/a" if not np.isfinite(v) else f"{100 * v:.1f} %"


def _ordinal(k: int) -> str:
    if k == 1:
        return "every frame"
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"every {k}{suffix} frame"


def episode_line(config: Any, n_frames: int, n_rows: int) -> str:
    """``"600 frames at 10 Hz (60 s), scored every 2nd frame and the last: 301 rows per estimator ..."``.

    ``n_frames`` is the episode's length in frames (``len(result.person_path)``), ``n_rows`` the number
    of scored rows per estimator (``config.curve_every`` thins them).
    """
    rate = float(config.rate_hz)
    k, km = int(config.curve_every), int(config.metrics_every)
    scored = "every frame" if k == 1 else f"{_ordinal(k)} and the last"
    return (f"{n_frames} frames at {rate:g} Hz ({_sig(n_frames / rate)} s), scored {scored}: {n_rows} rows per "
            f"estimator; the uncertainty figures (coverage, expected and predicted SMCC) {_ordinal(km)} and the last")


# -- the report folder -------------------------------------------------------------------------
def write_report(result: EpisodeResult, out_dir: str | Path, title: str | None = None, overwrite: bool = False) -> Path:
    """Write a report folder for one run: results, figure (PNG + PDF), table (CSV + Markdown), summary (MD + HTML).

    The summary opens with a verdict written from the numbers (:func:`verdict`), explains every column
    and symbol, reads the uncertainty (:func:`uncertainty_reading`) and shows the figure and the
    calibration plot; ``summary.html`` needs nothing outside the folder.
    The folder appears complete or not at all (built in a temporary sibling, renamed into place with
    its manifest); :func:`~tmm_prob.experiments.load_result` reads it back.  An existing folder is
    replaced only with ``overwrite`` or when it holds a complete report of the same config.
    Returns the folder.
    """
    from .experiments import RESULT_KINDS
    from .io import atomic_directory, same_output

    out = Path(out_dir)
    cfg = result.config.to_dict()
    with atomic_directory(out, "report", cfg, overwrite=overwrite or same_output(out, RESULT_KINDS, cfg)) as tmp:
        _write_report_files(result, tmp, title)
    return out


def _ordered_variants(result: EpisodeResult) -> list[Any]:
    """The variants, the factor graph's first."""
    vs = list(result.variants.values())
    return sorted(vs, key=lambda v: v.variant.estimator != _PROB)


def _comparison_figure(result: EpisodeResult, frames: dict[str, Any], title: str) -> Any:
    """Curves (with the robot's error on a panel of its own) and one final-belief map per estimator."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from .plotting import plot_smcc_curves, plot_topdown


    variants = _ordered_variants(result)
    n_maps = len(variants)
    fig = plt.figure(figsize=(6.4 + 6.2 * n_maps, 7.2), layout="constrained")
    # rows: curves | robot panel | legends (an axis of their own each, so no legend covers a curve or an object)
    gs = fig.add_gridspec(3, 1 + n_maps, width_ratios=[1.25] + [1.0] * n_maps, height_ratios=[2.0, 1.0, 0.55])
    ax_c = fig.add_subplot(gs[0, 0])
    ax_r = fig.add_subplot(gs[1, 0], sharex=ax_c)
    plot_smcc_curves(ax_c, frames, robot_ax=ax_r, legend_loc=None)
    ax_c.set_title(title, fontsize=9)
    ax_c.set_xlabel("")
    ax_c.tick_params(labelbottom=False)
    ax_c.set_ylabel("person-belief SMCC per object [m]")
    curve_handles = ax_c.get_legend_handles_labels()[0] + ax_r.get_legend_handles_labels()[0]
    ax_lc = fig.add_subplot(gs[2, 0])
    ax_lc.axis("off")
    ax_lc.legend(curve_handles, [h.get_label() for h in curve_handles], loc="center", fontsize=7, ncol=1,
                 frameon=False)
    maps = []
    for i, v in enumerate(variants):
        ax = fig.add_subplot(gs[0:2, 1 + i], sharex=maps[0] if maps else None, sharey=maps[0] if maps else None)
        plot_topdown(ax, result.grid, result.truth["true"], v.beliefs["robot"], v.beliefs["human_inferred"],
                     result.truth["human_true"], result.person_path[:, 1:], v.inferred_path[:, 1:], legend_loc=None)
        f = v.frames
        robot = _m(float(f["smcc_robot"][-1])) if f["smcc_robot"] else "n/a"
        inf = _m(float(f["smcc_inference"][-1])) if f["smcc_inference"] else "n/a"
        kind = "probabilistic" if v.variant.estimator == _PROB else "baseline, no uncertainty"
        ax.set_title(f"final beliefs: {v.variant.estimator} ({kind})\nrobot map error {robot}, inference error {inf}",
                     fontsize=9)
        maps.append(ax)
    # one legend for the maps, under them; the first map's labels name the ellipses
    handles = maps[0].get_legend_handles_labels()[0] + [
        Line2D([], [], ls="", marker="D", ms=6, mfc="white", mec="0.3", mew=1.5, label="path start"),
        Line2D([], [], ls="", marker="s", ms=6, color="0.3", mec="black", mew=0.6, label="path end"),
    ]
    ax_lm = fig.add_subplot(gs[2, 1:])
    ax_lm.axis("off")
    ax_lm.legend(handles, [h.get_label() for h in handles], loc="center", fontsize=8, ncol=4, frameon=False)
    return fig


def _calibration_figure(prob: Any, result: EpisodeResult) -> Any:
    import matplotlib.pyplot as plt

    from .metrics import calibration_curve
    from .plotting import plot_calibration

    fig, ax = plt.subplots(figsize=(4.6, 5.4), layout="constrained")
    curves = {
        "β_robot against β_true (the robot's map)": calibration_curve(prob.beliefs["robot"], result.truth["true"]),
        "β̂_human against β_human (the inferred belief)": calibration_curve(prob.beliefs["human_inferred"],
                                                                          result.truth["human_true"]),
    }
    plot_calibration(ax, curves, title="Calibration of the factor graph's beliefs\nat the end of the episode",
                     legend_loc="below")
    return fig


_FIGURE_CAPTION = (
    "Left, top: the inference error SMCC(β̂_human, β_human) (red; solid: factor graph, dashed: deterministic "
    "baseline), how wrong the person is, SMCC(β_human, β_true) (grey), and the shaded band: the inference error "
    "the factor graph predicts for itself, ± 1 σ (a calibrated belief's solid red curve lies inside it most of the "
    "time). Left, bottom: how wrong the robot's map is, SMCC(β_robot, β_true), in millimetres on a scale of its "
    "own (blue; solid: factor graph, dashed: deterministic) — it is far smaller than the person-belief errors. "
    "Middle and right: each estimator's final beliefs on the floor plan (walls and furniture grey): the true "
    "positions β_true (hollow black circles), β_robot (blue +), β_human (green ×) and β̂_human (hollow red "
    "triangles), with 95 % ellipses where a belief has a covariance (the factor graph only), the person's true "
    "path (orange) and the path the robot inferred (purple, dotted), each from ◇ (start) to ■ (end). Where a red "
    "triangle sits on a green cross, the robot guessed right where the person believes that object is."
)
_CALIBRATION_CAPTION = (
    "How to read it: for each credible level p (x axis), the fraction of true positions that lie inside the "
    "belief's p credible region at the end of the episode (y axis) — for the robot's map against the truth, and "
    "for β̂_human against β_human. On the dashed diagonal the stated uncertainty is right; above it the regions "
    "are larger than they need to be (conservative), below it too small (overconfident). The table's coverage "
    "columns are this plot at p = 0.95 (its robot column counts the tracked objects only)."
)
_READING_GUIDE = (
    "In short: β_true is where the objects are, β_robot the robot's map of them, β_human where the person "
    "believes they are and β̂_human the robot's inference of that belief. SMCC measures how far apart two such "
    "sets are, in metres per object: **lower is better**. The full [definitions](#definitions) are at the end."
)


def _files_text(calibration: bool) -> str:
    return (
        "Files: `config.json` (what produced this), `frames.csv` / `frames.parquet` (per-frame figures of merit, "
        "one row per scored frame and estimator), `summary.json` (the table's numbers at full precision), "
        "`table.csv` / `table.md`, `figure.png` / `figure.pdf`, "
        + ("`calibration.png` / `calibration.pdf`, " if calibration else "")
        + "`events.json`, `beliefs/*.json` (final and checkpoint beliefs; `tmm-prob belief FILE --object ID` "
        "prints one object), `map.yaml` + `map.pgm`, `MANIFEST.json`. `tmm_prob.experiments.load_result(folder)` "
        "reads the folder back."
    )


def _report_blocks(result: EpisodeResult, rows: list[dict], title: str, figure: str, calibration: str | None,
                   n_frames: int, n_rows: int) -> list[tuple]:
    """The summary as blocks — ``(kind, content)`` — rendered to Markdown and HTML alike."""
    cfg = result.config
    v0 = _ordered_variants(result)[0].variant
    heads, cells = summary_table(rows)
    blocks: list[tuple] = [
        ("h1", f"tmm_prob report — {title}"),
        ("p", (f"Episode: {cfg.scenario}, household `{cfg.household}`, seed {cfg.seed}; "
               f"{episode_line(cfg, n_frames, n_rows)}. Perception: detection `{v0.detection}`, person pose "
               f"`{v0.pose}`; trajectory between sightings `{v0.trajectory}`.")),
        ("p", _READING_GUIDE),
        ("h2", "Verdict"),
        *[("p", para) for para in verdict(rows).split("\n\n")],
        ("h2", "The numbers"),
        ("table", (heads, cells)),
        ("p", ("Final = at the episode's last frame; SMCC in metres per object, lower is better; every column is "
               "explained under [What the columns mean](#what-the-columns-mean).")),
        ("h2", "The figure"),
        ("img", (figure, "SMCC curves over time and both estimators' final beliefs")),
        ("p", _FIGURE_CAPTION + f" Also as [{Path(figure).with_suffix('.pdf').name}]"
                                f"({Path(figure).with_suffix('.pdf').name})."),
        ("h2", "Uncertainty and calibration"),
        ("p", uncertainty_reading(rows)),
    ]
    if calibration is not None:
        blocks += [("img", (calibration, "calibration plot: nominal against observed coverage")),
                   ("p", _CALIBRATION_CAPTION + f" The plot: [{calibration}]({calibration}).")]
    else:
        blocks.append(("p", "No calibration plot: no probabilistic estimator ran."))
    blocks += [
        ("h2", "What the columns mean"),
        ("dl", [(COMPARISON_COLUMNS[k], COLUMN_HELP.get(k, "")) for k in COMPARISON_COLUMNS]),
        ("h2", "Definitions"),
        ("dl", list(DEFINITIONS.items())),
        ("h2", "Files and timings"),
        ("p", _files_text(calibration is not None)),
    ]
    t = result.timings
    if t:
        nan = float("nan")
        timing = (f"Timings: total {t.get('total', nan):.1f} s (perception {t.get('perception', nan):.1f} s, "
                  f"metrics {t.get('metrics', nan):.1f} s).")
        blocks.append(("p", timing))
    return blocks


def _markdown(blocks: Sequence[tuple]) -> str:
    out = []
    for kind, content in blocks:
        if kind == "h1":
            out.append(f"# {content}")
        elif kind == "h2":
            out.append(f"## {content}")
        elif kind == "p":
            out.append(content)
        elif kind == "table":
            out.append(markdown_table(*content))
        elif kind == "dl":
            out.append("\n".join(f"- **{term}**: {text}" for term, text in content))
        elif kind == "img":
            out.append(f"![{content[1]}]({content[0]})")
    return "\n\n".join(out) + "\n"


_INLINE = re.compile(r"`([^`]+)`|\*\*(.+?)\*\*|\[([^\]]+)\]\(([^)\s]+)\)")


def _inline_html(text: str) -> str:
    """Markdown inline markup (backticks, ``**bold**``, ``[text](href)``) to escaped HTML."""
    out, pos = [], 0
    for mt in _INLINE.finditer(text):
        out.append(html.escape(text[pos:mt.start()]))
        code, bold, label, href = mt.groups()
        if code is not None:
            out.append(f"<code>{html.escape(code)}</code>")
        elif bold is not None:
            out.append(f"<strong>{_inline_html(bold)}</strong>")
        else:
            out.append(f'<a href="{html.escape(href)}">{html.escape(label)}</a>')
        pos = mt.end()
    out.append(html.escape(text[pos:]))
    return "".join(out)


_CSS = ("body{font-family:sans-serif;max-width:1150px;margin:auto;padding:0 1em;line-height:1.45}"
        "table{border-collapse:collapse;font-size:0.9em}td,th{padding:3px 8px;border-bottom:1px solid #ddd;"
        "text-align:left}th{background:#f4f4f4}dt{font-weight:bold;margin-top:0.4em}dd{margin-left:1.5em}"
        "img{max-width:100%;height:auto;border:1px solid #eee}code{background:#f4f4f4;padding:0 3px}"
        "#calibration{max-width:480px}")


def _html(blocks: Sequence[tuple], config: dict) -> str:
    parts = ["<!doctype html>", "<html lang='en'><head><meta charset='utf-8'>",
             f"<title>{html.escape(str(blocks[0][1]))}</title><style>{_CSS}</style></head><body>"]
    for kind, content in blocks:
        if kind in ("h1", "h2"):
            anchor = re.sub(r"[^a-z0-9]+", "-", content.lower()).strip("-")
            parts.append(f"<{kind} id='{anchor}'>{_inline_html(content)}</{kind}>")
        elif kind == "p":
            parts.append(f"<p>{_inline_html(content)}</p>")
        elif kind == "table":
            heads, cells = content
            parts.append("<table id='comparison'><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in heads)
                         + "</tr>" + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                                             for row in cells) + "</table>")
        elif kind == "dl":
            parts.append("<dl>" + "".join(f"<dt>{html.escape(term)}</dt><dd>{_inline_html(text)}</dd>"
                                          for term, text in content) + "</dl>")
        elif kind == "img":
            src, alt = content
            parts.append(f"<p><a href='{html.escape(src)}'><img id='{html.escape(Path(src).stem)}' "
                         f"src='{html.escape(src)}' alt='{html.escape(alt)}' title='open at full size'></a></p>")
    parts.append("<details><summary>Configuration (<code>config.json</code>)</summary><pre>"
                 f"{html.escape(json.dumps(config, indent=1))}</pre></details>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _write_report_files(result: EpisodeResult, out: Path, title: str | None) -> None:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import save_figure

    result.write_files(out)
    cfg = result.config
    title = title or f"{cfg.scenario}, household {cfg.household}, seed {cfg.seed}"
    frames = {v.variant.estimator: v.frame_table() for v in _ordered_variants(result)}

    fig = _comparison_figure(result, frames, title)
    figure_paths = save_figure(fig, out / "figure", dpi=150)
    plt.close(fig)

    prob = next((v for v in result.variants.values() if v.variant.estimator == _PROB), None)
    calibration = None
    if prob is not None:
        fig = _calibration_figure(prob, result)
        calibration = save_figure(fig, out / "calibration", tight=True)[0].name  # its legend is under the axes
        plt.close(fig)

    rows = result.summary()
    heads, cells = summary_table(rows)
    (out / "table.md").write_text(markdown_table(heads, cells) + "\n")
    with open(out / "table.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(COMPARISON_COLUMNS))
        for r in rows:
            w.writerow([r.get(k) for k in COMPARISON_COLUMNS])
    n_rows = len(next(iter(result.variants.values())).frames["t"])
    blocks = _report_blocks(result, rows, title, figure_paths[0].name, calibration, len(result.person_path), n_rows)
    (out / "summary.md").write_text(_markdown(blocks), encoding="utf-8")
    (out / "summary.html").write_text(_html(blocks, cfg.to_dict()), encoding="utf-8")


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

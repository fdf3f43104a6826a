"""The report folder explains itself: a verdict written from the numbers, definitions, frame counts, the
calibration plot, an HTML page that needs nothing outside its folder, and a folder ``load_result`` reads back."""

from __future__ import annotations

import copy
import dataclasses
import html
import re
from html.parser import HTMLParser
from types import SimpleNamespace

import numpy as np
import pytest

from tmm_prob.errors import ValidationError
from tmm_prob.experiments import RunConfig, load_result, run_comparison
from tmm_prob.report import (
    COLUMN_HELP,
    COMPARISON_COLUMNS,
    DEFINITIONS,
    TIE_RTOL,
    VERDICT_FIGURES,
    compare_estimators,
    episode_line,
    uncertainty_reading,
    verdict,
    write_report,
)

# curve_every=2 so that the episode's frames (80) and the scored rows (every 2nd and the last: 41) differ
# (8 s: long enough for the robot's map to be wrong somewhere, so that its comparison is not a tie of zeros)
SHORT = RunConfig(duration_s=8.0, curve_every=2, metrics_every=4, expected_smcc_samples=16, checkpoints=3)
N_FRAMES, N_ROWS = 80, 41
NAMES = {"factor_graph": "the factor graph", "deterministic": "the deterministic baseline"}
LEADS = {"robot": "On the robot's map, SMCC(β_robot, β_true),",
         "inference": "On inferring what the person believes, SMCC(β̂_human, β_human),"}


@pytest.fixture(scope="module")
def result():
    return run_comparison(SHORT)


@pytest.fixture(scope="module")
def report(result, tmp_path_factory):
    return write_report(result, tmp_path_factory.mktemp("report") / "demo")


def _rows(fg: dict, det: dict) -> list[dict]:
    """Two summary rows with the verdict's figures (metres)."""
    base = {"detection": "ground_truth", "pose": "ground_truth", "trajectory": "astar"}
    return [{**base, "estimator": "factor_graph", **fg}, {**base, "estimator": "deterministic", **det}]


def _expected_winner(rows: list[dict], key: str) -> str:
    """The estimator with the lower error, or "tie" within TIE_RTOL."""
    by = {r["estimator"]: r[key] for r in rows}
    if abs(by["factor_graph"] - by["deterministic"]) <= TIE_RTOL * max(by.values()) + 1e-6:
        return "tie"
    return min(by, key=by.get)


def _swapped(rows: list[dict]) -> list[dict]:
    """A copy in which the two estimators' errors are exchanged: the other one wins every figure."""
    out = copy.deepcopy(rows)
    fg, det = out
    for key in VERDICT_FIGURES:
        fg[key], det[key] = det[key], fg[key]
    return out


def _check_verdict(rows: list[dict]) -> str:
    """The verdict names, for each area, the winner the numbers give; the tally counts them."""
    text = verdict(rows)
    winners = []
    for area in ("robot", "inference"):
        final = _expected_winner(rows, f"final_smcc_{area}")
        mean = _expected_winner(rows, f"mean_smcc_{area}")
        winners += [final, mean]
        if final == mean == "tie":
            assert f"{LEADS[area]} the two are tied" in text
        elif final == mean:
            assert f"{LEADS[area]} **{NAMES[final]} did better**" in text
        else:
            assert f"{LEADS[area]} the result is **mixed**" in text
            for when, w in (("at the end", final), ("averaged over the episode", mean)):
                assert f"{when} " + (f"{NAMES[w]} did better" if w != "tie" else "the two are tied") in text
    tally = f"the factor graph is better on {winners.count('factor_graph')} of the 4 figures"
    if "tie" in winners:
        tally += f", tied on {winners.count('tie')}"
    assert tally in text
    assert ("it loses on" in text) == ("deterministic" in winners)
    return text


def test_verdict_names_the_winner_of_the_run(result):
    rows = result.summary()
    assert all(key in r for key in VERDICT_FIGURES for r in rows)
    assert set(COLUMN_HELP) == set(COMPARISON_COLUMNS)  # every column of the table is explained
    text = _check_verdict(rows)
    assert "lower is better" in text
    for c in compare_estimators(rows):
        assert c["winner"] == _expected_winner(rows, c["figure"])
        lo, hi = sorted((c["factor_graph"], c["deterministic"]))
        assert c["ratio"] == pytest.approx(hi / lo)


def test_verdict_follows_the_numbers_when_the_other_estimator_wins(result):
    rows = result.summary()
    swapped = _swapped(rows)
    for a, b in zip(compare_estimators(rows), compare_estimators(swapped)):
        assert {a["winner"], b["winner"]} == {"factor_graph", "deterministic"}
    assert _check_verdict(swapped) != verdict(rows)


def test_verdict_when_the_probabilistic_estimator_loses_everywhere():
    worse = {"final_smcc_robot": 0.05, "mean_smcc_robot": 0.04, "final_smcc_inference": 0.5,
             "mean_smcc_inference": 0.4, "final_smcc_human_truth": 0.43}
    better = {k: v / 2 for k, v in worse.items()}
    text = _check_verdict(_rows(worse, better))
    assert "**the deterministic baseline did better**: 25.0 mm against 50.0 mm at the end (2.00× lower)" in text
    assert "better on 0 of the 4 figures; it loses on the final robot map error, the mean robot map error, " \
           "the final inference error and the mean inference error." in text
    text = _check_verdict(_rows(better, worse))
    assert "**the factor graph did better**: 0.250 m against 0.500 m at the end (2.00× lower)" in text
    assert "better on 4 of the 4 figures." in text


def test_verdict_numbers_ties_and_missing_rows():
    fg = {"final_smcc_robot": 0.0112345, "mean_smcc_robot": 0.0089912, "final_smcc_inference": 2.48123,
          "mean_smcc_inference": 0.3}
    det = {"final_smcc_robot": 0.0362, "mean_smcc_robot": 0.0283, "final_smcc_inference": 2.48123,
           "mean_smcc_inference": 0.3001}
    text = verdict(_rows(fg, det))
    # three significant digits, millimetres under 0.1 m
    assert "11.2 mm against 36.2 mm at the end (3.22× lower)" in text
    assert "8.99 mm against 28.3 mm averaged over the episode (3.15× lower)" in text
    assert "the two are tied: 2.48 m against 2.48 m at the end, 0.300 m against 0.300 m" in text
    assert "better on 2 of the 4 figures, tied on 2." in text
    mixed = verdict(_rows({**fg, "final_smcc_inference": 0.0977}, {**det, "final_smcc_inference": 0.101}))
    assert "at the end the factor graph did better (0.0977 m against 0.101 m, 1.03× lower)" in mixed
    assert not re.search(r"\d\.\d{4}", text)
    assert "Only one estimator ran (factor_graph)" in verdict(_rows(fg, det)[:1])
    nan = {**det, "final_smcc_inference": float("nan")}
    assert "there is no number to compare" in verdict(_rows(fg, nan))


def test_uncertainty_reading():
    fg = {"final_coverage_robot": 0.985, "final_coverage_human": 0.892, "final_predicted_smcc_inference_mean": 0.378,
          "final_predicted_smcc_inference_std": 0.111, "final_smcc_inference": 0.394,
          "final_expected_smcc_inference_mean": 0.561, "final_expected_smcc_inference_std": 0.104}
    text = uncertainty_reading(_rows(fg, {}))
    assert "98.5 % of the objects' true positions lie inside the robot's 95 % ellipsoids (conservative" in text
    assert "89.2 % of β_human's positions inside β̂_human's 95 % regions (overconfident" in text
    assert "0.378 m ± 0.111 m (predicted SMCC)" in text and "1.04× the prediction (within ± 20 %" in text
    assert "0.561 m ± 0.104 m from β_human (expected SMCC)" in text
    calibrated = uncertainty_reading(_rows({**fg, "final_coverage_robot": 0.95, "final_smcc_inference": 0.6}, {}))
    assert "(about right: calibrated)" in calibrated and "underestimates its own error" in calibrated
    assert "No estimator in this run reports uncertainty" in uncertainty_reading(_rows(fg, {})[1:])


def test_episode_line_counts_frames_and_scored_rows():
    cfg = SimpleNamespace(rate_hz=10.0, curve_every=2, metrics_every=10)
    line = episode_line(cfg, 600, 301)
    assert line.startswith("600 frames at 10 Hz (60.0 s), scored every 2nd frame and the last: 301 rows")
    assert "every 10th frame" in line
    assert "scored every frame: 600 rows" in episode_line(SimpleNamespace(rate_hz=10.0, curve_every=1,
                                                                         metrics_every=3), 600, 600)


def test_report_files_and_load_back(result, report):
    for name in ("summary.md", "summary.html", "figure.png", "figure.pdf", "calibration.png", "calibration.pdf",
                 "table.md", "table.csv", "summary.json", "config.json", "MANIFEST.json"):
        assert (report / name).is_file() and (report / name).stat().st_size > 0, name
    back = load_result(report)
    assert back.config == result.config
    assert [r["estimator"] for r in back.summary()] == ["factor_graph", "deterministic"]
    for a, b in zip(back.summary(), result.summary()):
        for key in VERDICT_FIGURES:
            assert a[key] == pytest.approx(b[key])


def _plain(text: str) -> str:
    """Text without HTML tags and Markdown inline markup."""
    return html.unescape(re.sub(r"<[^>]+>", "", text)).replace("**", "").replace("`", "")


def test_summary_explains_itself(result, report):
    assert len(result.person_path) == N_FRAMES
    assert all(len(v.frames["t"]) == N_ROWS for v in result.variants.values())
    rows = result.summary()
    for name in ("summary.md", "summary.html"):
        text = _plain((report / name).read_text(encoding="utf-8"))
        assert f"{N_FRAMES} frames at 10 Hz" in text and f"every 2nd frame and the last: {N_ROWS} rows" in text
        assert f"{N_ROWS} frames" not in text
        assert _plain(verdict(rows)) in text
        assert uncertainty_reading(rows) in text
        assert "lower is better" in text
        for term, definition in DEFINITIONS.items():
            assert term in text and _plain(definition) in text, term
        for key, heading in COMPARISON_COLUMNS.items():
            assert heading in text and _plain(COLUMN_HELP[key]) in text, key
        assert "How to read it: for each credible level p" in text  # the calibration plot's explanation
    md = (report / "summary.md").read_text(encoding="utf-8")
    assert "](calibration.png)" in md and "![" in md and "](figure.png)" in md


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []
        self.tags: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for k, v in attrs:
            if k in ("src", "href"):
                self.refs.append((tag, k, v))


def test_html_opens_offline(report):
    text = (report / "summary.html").read_text(encoding="utf-8")
    parser = _Refs()
    parser.feed(text)
    assert "script" not in parser.tags and "link" not in parser.tags
    assert "http:" not in text and "https:" not in text, "no external URL"
    srcs = [v for tag, k, v in parser.refs if k == "src"]
    assert srcs == ["figure.png", "calibration.png"]
    assert parser.tags.count("table") == 1
    for tag, k, v in parser.refs:
        if v.startswith("#"):
            assert f"id='{v[1:]}'" in text, v  # an anchor of the page itself
            continue
        assert not re.match(r"[a-z]+:", v) and not v.startswith("/"), v
        assert (report / v).is_file(), v


def test_plot_functions_stay_compatible(result):
    import matplotlib.pyplot as plt

    from tmm_prob.plotting import plot_calibration, plot_smcc_curves, plot_topdown

    frames = {v.variant.estimator: v.frame_table() for v in result.variants.values()}
    fg = result["factor_graph"]
    _, axes = plt.subplots(1, 3)
    try:
        # the old calls: curves and robot error on one axes, positional map arguments
        plot_smcc_curves(axes[0], frames)
        assert len(axes[0].lines) == 5
        plot_topdown(axes[1], result.grid, result.truth["true"], fg.beliefs["robot"], fg.beliefs["human_inferred"],
                     result.truth["human_true"], result.person_path[:, 1:], fg.inferred_path[:, 1:])
        labels = axes[1].get_legend_handles_labels()[1]
        assert "path start" in [t.get_text() for t in axes[1].get_legend().get_texts()]
        assert "person (true path)" in labels
        plot_calibration(axes[2], {"a": (np.linspace(0.1, 0.9, 5), np.linspace(0.1, 0.9, 5))}, title="t")
        assert axes[2].get_title() == "t"
        # the robot's error on a scale of its own, in millimetres
        _, (ax, robot_ax) = plt.subplots(2, 1)
        plot_smcc_curves(ax, frames, robot_ax=robot_ax, legend_loc=None)
        assert len(robot_ax.lines) == 2 and len(ax.lines) == 3 and ax.get_legend() is None
        np.testing.assert_allclose(robot_ax.lines[0].get_ydata(), 1e3 * np.asarray(fg.frames["smcc_robot"]))
        plot_smcc_curves(axes[0], frames, robot_ax="inset")
        assert len(axes[0].child_axes) == 1
        with pytest.raises(ValidationError, match="robot_ax must be"):
            plot_smcc_curves(ax, frames, robot_ax="below")
        with pytest.raises(ValidationError, match="legend_loc must be"):
            plot_topdown(ax, legend_loc=3, truth=result.truth["true"])
    finally:
        plt.close("all")


def test_report_of_one_estimator(result, tmp_path):
    det_only = dataclasses.replace(result, variants={k: v for k, v in result.variants.items()
                                                     if v.variant.estimator == "deterministic"})
    out = write_report(det_only, tmp_path / "det")
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert "Only one estimator ran (deterministic)" in md and "No calibration plot" in md
    assert "No estimator in this run reports uncertainty" in md
    assert not (out / "calibration.png").exists() and (out / "figure.png").is_file()
    assert "calibration.png" not in (out / "summary.html").read_text(encoding="utf-8")
    assert [r["estimator"] for r in load_result(out).summary()] == ["deterministic"]

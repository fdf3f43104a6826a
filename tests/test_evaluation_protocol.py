"""experiments/evaluation_protocol.py: the summary on synthetic rows, the resume logic, and one quick real episode."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ep():
    spec = importlib.util.spec_from_file_location("evaluation_protocol", ROOT / "experiments" / "evaluation_protocol.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# (household, seed) -> (smcc_prob_mean, smcc_det_mean); "a" loses seed 3, "b" loses seeds 11 and 12
VALUES = {
    ("a", 0): (0.10, 0.20), ("a", 1): (0.20, 0.30), ("a", 2): (0.15, 0.25), ("a", 3): (0.40, 0.30),
    ("b", 10): (0.30, 0.20), ("b", 11): (0.50, 0.40), ("b", 12): (0.20, 0.40), ("b", 13): (0.25, 0.45),
}


def _row(household, seed, prob, det, k):
    return {"seed": seed, "household": household, "mode": "astar", "smcc_prob_mean": prob, "smcc_det_mean": det,
            "brier_prob": 0.01 * k, "brier_det": 0.02 * k, "coverage95_final": 0.9 + 0.01 * k,
            "coverage95_mean": 0.95, "expected_smcc_prob_final": 0.3, "predicted_smcc_prob_mean": 0.2 + 0.01 * k,
            "smcc_prob_final": 0.25, "track_stats": {"n": k}}


def synthetic_rows():
    return [_row(h, s, p, d, k) for k, ((h, s), (p, d)) in enumerate(VALUES.items())]


def test_summary_on_synthetic_rows(ep):
    rows = synthetic_rows()
    summary = ep.summarise(rows)
    assert set(summary) == {"astar"}
    per = summary["astar"]
    assert list(per) == ["a", "b", ep.POOLED]
    a, b, pooled = per["a"], per["b"], per[ep.POOLED]
    # ratio of means, not mean of ratios
    assert a["smcc_prob_mean"] == pytest.approx(0.2125) and a["smcc_det_mean"] == pytest.approx(0.2625)
    assert a["ratio_prob_over_det"] == pytest.approx(0.85 / 1.05)
    assert b["ratio_prob_over_det"] == pytest.approx(1.25 / 1.45)
    assert pooled["ratio_prob_over_det"] == pytest.approx(2.10 / 2.50)
    assert a["ratio_prob_over_det"] != pytest.approx(np.mean([0.5, 2 / 3, 0.6, 4 / 3]))
    # seeds lost (prob > det)
    assert (a["n_seeds"], b["n_seeds"], pooled["n_seeds"]) == (4, 4, 8)
    assert (a["lost"], b["lost"], pooled["lost"]) == ("1 of 4", "2 of 4", "3 of 8")
    assert [(x["seed"], x["smcc_prob"], x["smcc_det"]) for x in a["lost_seeds"]] == [(3, 0.40, 0.30)]
    assert [x["seed"] for x in b["lost_seeds"]] == [10, 11]
    assert {(x["household"], x["seed"]) for x in pooled["lost_seeds"]} == {("a", 3), ("b", 10), ("b", 11)}
    # the bootstrap interval contains the ratio, is a proper interval and is reproducible
    for s in (a, b, pooled):
        lo, hi = s["ratio_ci90"]
        assert lo < s["ratio_prob_over_det"] < hi
    assert ep.summarise(rows)["astar"]["a"]["ratio_ci90"] == a["ratio_ci90"]
    # the other means, predicted / realised, and the targets
    assert a["brier_prob"] == pytest.approx(0.015) and a["brier_det"] == pytest.approx(0.03)
    assert a["coverage95_final"] == pytest.approx(0.915)
    assert a["predicted_over_realised"] == pytest.approx(0.215 / 0.2125)
    t = a["targets"]
    assert t["ratio_le_0.75"] is False and t["lost_le_n/5"] is False
    assert t["coverage_in_[0.93,0.97]"] is False and t["predicted_over_realised_in_[0.8,1.2]"] is True
    assert b["coverage95_final"] == pytest.approx(0.955) and b["targets"]["coverage_in_[0.93,0.97]"] is True


def test_bootstrap_matches_its_definition(ep):
    prob, det = np.array([0.1, 0.2, 0.15, 0.4]), np.array([0.2, 0.3, 0.25, 0.3])
    rng = np.random.default_rng(0)
    idx = rng.integers(0, 4, size=(2000, 4))
    expected = np.percentile(prob[idx].mean(1) / det[idx].mean(1), [5, 95])
    assert ep.bootstrap_ratio_ci(prob, det) == pytest.approx(tuple(expected))


def test_markdown_and_readme_block(ep, tmp_path):
    config = {"seeds": [20, 21, 22, 23, 30], "households": ["a", "b"], "modes": ["astar"], "duration_s": 60.0,
              "eval_every_s": 1.0, "git_commit": "0123456789abcdef", "git_dirty": False}
    md = ep.markdown(ep.summarise(synthetic_rows()), config)
    lines = md.splitlines()
    assert lines[0].startswith("| household | seeds | SMCC prob [m] | SMCC det [m] | ratio | 90 % CI |")
    assert lines[2].startswith("| a | 4 | 0.213 | 0.263 | 0.81 | [") and "| 1 of 4 |" in lines[2]
    assert lines[4].startswith("| **all households** | 8 |")
    assert "targets" not in md and "ratio_le" not in md
    assert "--seeds 20-23,30 --households a,b --modes astar --duration 60" in lines[-1]
    readme = tmp_path / "README.md"
    readme.write_text("x\n<!-- evaluation:start -->\nPLACEHOLDER\n<!-- evaluation:end -->\ny\n")
    assert ep.replace_block("evaluation", md, readme=readme)
    assert "PLACEHOLDER" not in readme.read_text() and "| **all households** |" in readme.read_text()


def test_resume_skips_an_existing_rows_file(ep, tmp_path, monkeypatch):
    calls = []

    def fake_run_rows(household, seed, duration_s, modes, eval_every_s):
        calls.append((household, seed))
        if seed == 22:
            raise RuntimeError("boom")
        return [_row(household, seed, 0.1, 0.2, 1)]

    monkeypatch.setattr(ep, "run_rows", fake_run_rows)
    # a rows file already there (from an earlier run): that job is not run again
    ep.write_json_atomic(ep.rows_path(tmp_path, "default", 20), {"household": "default", "seed": 20,
                                                                "rows": [_row("default", 20, 0.3, 0.2, 2)]})
    assert ep.run_job("default", 20, tmp_path, 12.0, ["astar"], 1.0) == "skipped"
    assert calls == []
    status = ep.sweep(["default"], [20, 21, 22], tmp_path, 12.0, ["astar"], 1.0, jobs=1)
    assert status == {("default", 20): "skipped", ("default", 21): "done", ("default", 22): "failed"}
    assert calls == [("default", 21), ("default", 22)]
    saved = json.loads(ep.rows_path(tmp_path, "default", 21).read_text())
    assert saved["rows"][0]["track_stats"] == {"n": 1}  # nested dicts are kept
    assert not list((tmp_path / "rows").glob("*.tmp")) and not list((tmp_path / "rows").glob(".*"))
    (failure,) = ep.load_failures(tmp_path)
    assert (failure["household"], failure["seed"]) == ("default", 22) and "boom" in failure["error"]
    assert "RuntimeError" in json.loads(Path(failure["traceback_file"]).read_text())["traceback"]
    # a rerun only retries the failed job; once it succeeds it is no longer listed as failed
    calls.clear()
    monkeypatch.setattr(ep, "run_rows", lambda h, s, *a: calls.append((h, s)) or [_row(h, s, 0.1, 0.2, 1)])
    status = ep.sweep(["default"], [20, 21, 22], tmp_path, 12.0, ["astar"], 1.0, jobs=2)
    assert calls == [("default", 22)] and status[("default", 22)] == "done"
    assert ep.load_failures(tmp_path) == []
    assert [r["seed"] for r in ep.load_rows(tmp_path)] == [20, 21, 22]


def test_from_results_summarises_without_running(ep, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(ep, "run_rows", lambda *a: pytest.fail("--from-results must not run anything"))
    for r in synthetic_rows():
        ep.write_json_atomic(ep.rows_path(tmp_path, r["household"], r["seed"]),
                             {"household": r["household"], "seed": r["seed"], "duration_s": 60.0,
                              "eval_every_s": 1.0, "modes": ["astar"], "rows": [r]})
    assert ep.main(["--from-results", "--out", str(tmp_path), "--readme-block", "no-such-block",
                    "--readme", str(tmp_path / "README.md")]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["summary"]["astar"]) == {"a", "b", "all households"}
    assert summary["summary"]["astar"]["b"]["lost"] == "2 of 4"
    assert summary["config"]["seeds"] == [0, 1, 2, 3, 10, 11, 12, 13]
    assert "warning" in capsys.readouterr().err


def test_parse_seeds(ep):
    assert ep.parse_seeds("20-39") == list(range(20, 40))
    assert ep.parse_seeds("1,4,7") == [1, 4, 7]
    assert ep.parse_seeds("20-22,30") == [20, 21, 22, 30]


@pytest.mark.slow
def test_quick_runs_one_real_episode(ep, tmp_path):
    pytest.importorskip("gtsam")
    pytest.importorskip("open3d")
    assert ep.main(["--quick", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["config"]["seeds"] == [20] and summary["config"]["households"] == ["default"]
    assert summary["config"]["duration_s"] == 12.0 and summary["config"]["modes"] == ["astar"]
    row = summary["summary"]["astar"]["default"]
    assert row["n_seeds"] == 1 and row["smcc_prob_mean"] > 0 and row["smcc_det_mean"] > 0
    assert set(row["targets"]) == set(summary["targets"])
    assert summary["summary"]["astar"]["all households"]["n_seeds"] == 1
    saved = json.loads((tmp_path / "rows" / "default_seed20.json").read_text())
    assert isinstance(saved["rows"][0]["pipeline_stats"], dict)
    assert "| default | 1 |" in summary["markdown"]

"""The pipeline profile runs in quick mode: stages that add up, per-sighting costs of both pipelines."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_bench_pipeline_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_pipeline", ROOT / "benchmarks" / "bench_pipeline.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out, docs = tmp_path / "bench_pipeline.json", tmp_path / "profile.md"
    assert mod.main(["--quick", "--out", str(out), "--docs", str(docs)]) == 0
    assert not docs.exists()  # quick mode leaves the docs page alone
    r = json.loads(out.read_text())
    st = r["stages_s"]
    assert all(v >= 0 for v in st.values())  # the simulation's share is what the instrumented parts leave
    assert 0 < st["total"] <= r["wall_s"]
    ps = r["per_sighting"]
    assert ps["sightings"] > 0 and ps["prob_median_ms"] > 0 and ps["det_median_ms"] > 0
    assert ps["ratio"] == pytest.approx(ps["prob_median_ms"] / ps["det_median_ms"])
    text = mod.markdown(r)
    assert "| **total** |" in text and f"{ps['prob_median_ms']:.1f} ms" in text
    # the README row built from it
    spec = importlib.util.spec_from_file_location("run_all", ROOT / "benchmarks" / "run_all.py")
    run_all = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run_all)
    table = run_all.table({"pipeline": r})
    assert "probabilistic human inference per sighting" in table and "bench_pipeline.py" in table

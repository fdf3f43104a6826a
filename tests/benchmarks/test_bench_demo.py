"""The end-to-end demo benchmark runs the real command in quick mode, and its result makes a run_all row."""

from __future__ import annotations

import json

import pytest

from ..conftest import load_script


@pytest.mark.slow
def test_bench_demo_quick(tmp_path):
    out = tmp_path / "bench_demo.json"
    assert load_script("benchmarks/bench_demo.py").main(["--quick", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True and r["repeats"] == 1 and r["duration_s"] == 2.0
    run = r["runs"][0]
    assert 0 < run["loop_s"] < run["wall_s"] == r["median_wall_s"]  # start-up and the report come on top
    assert r["meets_target"] == (r["median_wall_s"] <= r["target_s"])
    table = load_script("benchmarks/run_all.py").table({"demo": r})
    assert "`tmm-prob demo --duration 2` end to end" in table and "bench_demo.py" in table and f"{r['median_wall_s']:.1f} s" in table

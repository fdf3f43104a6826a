"""The factor-graph benchmark runs in quick mode and writes its result."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_factor_graph_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_factor_graph", ROOT / "benchmarks" / "bench_factor_graph.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "bench_factor_graph.json"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True
    for key in ("update_100", "update_1000"):
        assert r[key]["median_ms"] > 0 and r[key]["median_detections"] >= 3
        # the queries are timed apart from the update; the whole belief costs at least one object's query
        assert 0 < r[key]["covariance_one_median_ms"] <= r[key]["belief_all_median_ms"]
    s = r["stream"]
    assert s["frames"] == 300 and s["rss_end_mb"] > 0
    assert s["max_window_factors"] <= 2000  # the window bounds the graph
    assert s["identity_accuracy"] > 0.8

"""The human-inference benchmark runs in quick mode and writes its result."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_human_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_human", ROOT / "benchmarks" / "bench_human.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "bench_human.json"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True
    assert r["weights_median_ms"] > 0 and r["path_median_ms"] > 0
    assert 0 < r["nonzero_weight_fraction"] < 1
    ratio = r["path_length_ratio_to_exact"]
    assert ratio["n"] > 0 and 1.0 - 1e-9 <= ratio["median"] <= 1.05

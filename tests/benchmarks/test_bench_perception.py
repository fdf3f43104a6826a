"""The perception benchmark runs in quick mode and writes its result."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_perception_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_perception", ROOT / "benchmarks" / "bench_perception.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "bench_perception.json"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True and set(r["backends"]) == {"ground_truth", "paper_like", "hard"}
    for b in r["backends"].values():
        assert b["median_ms_per_frame"] > 0 and b["n_frames"] == 12
    gt = r["backends"]["ground_truth"]
    assert gt["observations_per_frame"] > 0 and gt["stats"]["frames"] == 12

"""The long-run benchmark (whole pipeline, RSS and per-frame time per 10 % slice) runs in quick mode."""

from __future__ import annotations

import importlib.util
import itertools
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_long_run_quick(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("bench_long_run", ROOT / "benchmarks" / "bench_long_run.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "bench_long_run.json"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True and r["scenario"] == "CleanUp" and r["duration_s"] == 10.0
    assert r["frames"] == 100 and r["observations"] > 0 and r["sightings"] > 0
    slices = r["slices"]
    assert [s["slice"] for s in slices] == list(range(10))
    assert slices[0]["first_frame"] == 0 and slices[-1]["last_frame"] == 99
    assert all(b["first_frame"] == a["last_frame"] + 1 for a, b in itertools.pairwise(slices))
    for s in slices:
        m = s["median_ms"]
        assert set(m) == set(mod.STAGES) and all(v > 0 for v in m.values())
        assert m["frame"] >= max(m["simulation"], m["perception"], m["robots"], m["humans"])
        assert 0 < s["rss_mb"] <= s["peak_rss_mb"]
        assert 0 <= s["robot_factors"] < 2000 and 0 <= s["human_factors"] < 2000  # the windows bound the graphs
        assert 0 < s["robot_views_kept"] <= 60 * r["rate_hz"] + 1  # RobotViewMemory keeps 60 s of views
    assert r["rss_end_mb"] == slices[-1]["rss_mb"] and r["rss_growth"] > -1.0
    assert isinstance(r["meets_rss_target"], bool) and isinstance(r["meets_time_target"], bool)
    assert r["stats"]["robot_factor_graph"]["frames"] == 100
    printed = capsys.readouterr().out
    assert "frame ms" in printed and "RSS" in printed and str(out) in printed

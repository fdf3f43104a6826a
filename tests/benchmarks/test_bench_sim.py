"""The simulator benchmark runs in quick mode and writes its result."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_sim_quick(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_sim", ROOT / "benchmarks" / "bench_sim.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "bench_sim.json"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True and set(r["render"]) == {"block_px=1", "block_px=2"}
    for b in r["render"].values():
        assert b["frames"] == 6 and b["median_ms_wall"] > 0 and b["fps_wall"] > 0
    assert r["render"]["block_px=2"]["rays_per_frame"] < r["render"]["block_px=1"]["rays_per_frame"] == 320 * 240
    assert r["episode"]["steps"] == 30 and r["episode"]["wall_s"] > 0 and r["episode"]["render_threads"] == 1
    et = r["episode_threads"]  # on a machine with more than one core, the episode again on its cores
    assert et is None or (et["steps"] == 30 and et["render_threads"] > 1)
    assert isinstance(r["meets_render_target"], bool) and isinstance(r["meets_episode_target"], bool)

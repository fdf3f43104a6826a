"""The learned-perception benchmark runs in quick mode (tiny models) and its result makes a run_all row."""

from __future__ import annotations

import json

from ..conftest import load_script


def test_bench_learned_quick(tmp_path, tiny_learned_models):
    out = tmp_path / "bench_learned.json"
    # the session's tiny models (as --quick would build) and the CPU only, to keep the suite quick
    bench = load_script("benchmarks/bench_learned.py")
    assert bench.main(["--quick", "--model-dir", str(tiny_learned_models), "--device", "cpu", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True and r["n_frames"] == 2 and list(r["devices"]) == ["cpu"]
    cpu = r["devices"]["cpu"]
    assert cpu["device"] == "cpu" and cpu["n_timed_frames"] == 2
    assert cpu["median_ms"]["detector"] > 0 and cpu["median_ms"]["perceive"] > 0 and cpu["frames_per_s"] > 0
    assert all(n > 0 for n in cpu["parameters"].values()) and cpu["stats"]["frames"] == 3  # one warm-up frame
    rows = load_script("benchmarks/run_all.py").table({"learned": r}).splitlines()
    assert len(rows) == 3 and "learned perception (OWLv2 + SAM2 + ViTPose" in rows[2] and "frames/s" in rows[2]
    assert load_script("benchmarks/run_all.py").table({"learned": {"skipped": "torch is not installed"}}).count("\n") == 1

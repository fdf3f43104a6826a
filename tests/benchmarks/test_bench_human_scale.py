"""The map-size benchmark of the human pipelines runs in quick mode, and its result makes run_all rows."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_bench_human_scale_quick(tmp_path):
    mod = _load("bench_human_scale")
    out = tmp_path / "bench_human_scale.json"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True and r["sightings"] > 0 and r["grid_resolution_m"] == 0.05
    assert [row["objects"] for row in r["rows"]] == [65, 200]
    for row in r["rows"]:
        assert row["prob_median_ms"] > 0 and row["det_median_ms"] > 0
        assert row["ratio"] == pytest.approx(row["prob_median_ms"] / row["det_median_ms"])
    assert r["meets_target"] is None  # no 1,000-object row in quick mode
    table = _load("run_all").table({"human_scale": r})
    assert "200 objects" in table and "bench_human_scale.py" in table


def test_extra_objects_are_seeded_on_free_cells_with_catalogue_classes():
    mod = _load("bench_human_scale")
    from tmm_prob.sim import iter_episode

    stream = iter_episode("ParentsAreOut", 0, duration_s=0.1)
    a = mod.extra_objects(stream, 50, np.random.default_rng(3))
    b = mod.extra_objects(stream, 50, np.random.default_rng(3))
    assert [o.mean.tolist() for o in a] == [o.mean.tolist() for o in b]
    assert len({o.id for o in a}) == 50 and {o.cls for o in a} <= set(stream.initial_robot_belief.class_labels())
    xy = np.array([o.mean[:2] for o in a])
    assert not stream.grid.is_blocked(xy).any()

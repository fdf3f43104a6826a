"""The map-size benchmark of the human pipelines runs in quick mode, and its result makes run_all rows."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ..conftest import load_script


@pytest.mark.slow
def test_bench_human_scale_quick(tmp_path):
    mod = load_script("benchmarks/bench_human_scale.py")
    out = tmp_path / "bench_human_scale.json"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["quick"] is True and r["sightings"] > 0 and r["grid_resolution_m"] == 0.05
    assert [row["objects"] for row in r["rows"]] == [65, 200]
    for row in r["rows"]:
        assert row["prob_median_ms"] > 0 and row["det_median_ms"] > 0
        assert row["ratio"] == pytest.approx(row["prob_median_ms"] / row["det_median_ms"])
    assert r["meets_target"] is None  # no 1,000-object row in quick mode
    table = load_script("benchmarks/run_all.py").table({"human_scale": r})
    assert "200 objects" in table and "bench_human_scale.py" in table


def test_extra_objects_are_seeded_on_free_cells_with_catalogue_classes():
    mod = load_script("benchmarks/bench_human_scale.py")
    from tmm_prob.sim import iter_episode

    stream = iter_episode("ParentsAreOut", 0, duration_s=0.1)
    a = mod.extra_objects(stream, 50, np.random.default_rng(3))
    b = mod.extra_objects(stream, 50, np.random.default_rng(3))
    assert [o.mean.tolist() for o in a] == [o.mean.tolist() for o in b]
    assert len({o.id for o in a}) == 50 and {o.cls for o in a} <= set(stream.initial_robot_belief.class_labels())
    xy = np.array([o.mean[:2] for o in a])
    assert not stream.grid.is_blocked(xy).any()

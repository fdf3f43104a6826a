"""The quick mode of experiments/visibility_reliability.py (the geometry-vs-rendered-truth check)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytest.importorskip("open3d")
pytest.importorskip("gtsam")


def _module():
    spec = importlib.util.spec_from_file_location("visibility_reliability",
                                                  ROOT / "experiments" / "visibility_reliability.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_quick_run_counts_the_cone_against_the_rendered_view(tmp_path, capsys):
    mod = _module()
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["config"]["seeds"] == [0] and doc["config"]["duration_s"] == 8.0
    (row,) = doc["per_seed"]
    steps = row["per_step"]
    # every step x object pair that is in the cone or seen is counted once, in exactly one category
    by_band = row["per_step_by_elevation"]
    for key in ("tp", "fp", "fn"):
        assert sum(c[key] for c in steps.values()) == sum(b[key] for b in by_band.values())
    assert steps["open"]["tp"] > 0  # the person sees objects in the first 8 s, and the cone agrees on some
    open_ = doc["summary"]["per_step"]["open"]
    assert 0.0 < open_["precision"] <= 1.0 and 0.0 < open_["recall"] <= 1.0
    assert open_["precision"] == pytest.approx(open_["tp"] / (open_["tp"] + open_["fp"]))
    episode = row["per_episode_moved"]
    assert row["n_moved"] > 0 and sum(c["n_objects"] for c in episode.values()) == row["n_moved"]
    for c in episode.values():
        assert c["tp"] + c["fp"] + c["fn"] <= c["n_objects"]
    # the rendered view is counted on the same steps: everything the person saw is a tp or an fn of both views
    rend = row["per_step_rendered"]
    for c in mod.CATEGORIES:
        assert rend[c]["tp"] + rend[c]["fn"] == steps[c]["tp"] + steps[c]["fn"]
    assert rend["open"]["tp"] > 0
    rend_ep = row["per_episode_moved_rendered"]
    assert all(rend_ep[c]["n_objects"] == episode[c]["n_objects"] for c in mod.CATEGORIES)
    out = capsys.readouterr().out
    assert "| open |" in out and "RenderedView" in out


def test_rates_of_empty_groups_are_nan_not_errors():
    mod = _module()
    r = mod._rates({"tp": 0, "fp": 0, "fn": 0})
    assert r["precision"] != r["precision"] and r["recall"] != r["recall"]
    r = mod._rates({"tp": 3, "fp": 1, "fn": 2})
    assert r["precision"] == 0.75 and r["recall"] == 0.6

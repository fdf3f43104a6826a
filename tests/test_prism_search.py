"""Smoke test of the search script that chose the path-hypothesis defaults (experiments/prism_search.py)."""

from __future__ import annotations

import json

import pytest

from .conftest import load_script

pytest.importorskip("gtsam")
pytest.importorskip("open3d")


def _module():
    return load_script("experiments/prism_search.py")


def test_the_search_refuses_evaluation_seeds():
    with pytest.raises(SystemExit):
        _module().main(["--seeds", "8-12"])


@pytest.mark.slow
def test_quick_search_writes_rows_and_a_summary(tmp_path):
    mod = _module()
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    rows = list((tmp_path / "rows").glob("*.json"))
    assert [p.name for p in rows] == ["default_seed0.json"]
    summary = json.loads((tmp_path / "summary.json").read_text())["summary"]
    det = summary["default"]["deterministic"]
    for name in ("shortest_path", "default"):
        s = summary["default"][name]
        assert s["smcc"] >= 0 and s["ratio"] == pytest.approx(s["smcc"] / det)
    # a rerun skips the episode already there
    before = rows[0].stat().st_mtime_ns
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    assert rows[0].stat().st_mtime_ns == before

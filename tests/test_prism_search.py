"""Smoke test of the search script that chose the path-hypothesis defaults (experiments/prism_search.py)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("gtsam")
pytest.importorskip("open3d")

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("prism_search", ROOT / "experiments" / "prism_search.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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

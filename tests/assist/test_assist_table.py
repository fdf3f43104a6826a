"""Smoke test of experiments/assist_table.py in its quick mode (imports the script, runs main)."""

import importlib.util
import json
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "assist_table.py"


def test_assist_table_quick(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("assist_table", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert [r["reasoner"] for r in res["pooled"]] == ["embedding", "random"]
    assert res["pooled"][0]["cross_validated"] is True
    assert 0.0 < res["pooled"][0]["overall"]["f1"] <= 1.0
    assert res["vocabulary"]["overall"]["n_queries"] == 9
    table = (tmp_path / "table.md").read_text()
    assert "embedding (this work)" in table and "random (paper)" in table

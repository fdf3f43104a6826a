"""The robot-estimator acceptance experiment runs on a short simulated episode (sim + perception + both estimators)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytest.importorskip("open3d")


def test_acceptance_experiment_quick(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "robot_estimator_acceptance", ROOT / "experiments" / "robot_estimator_acceptance.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    summary = json.loads(next(tmp_path.glob("summary_*.json")).read_text())
    assert summary["config"]["seeds"] == [0] and summary["config"]["params"]["window_frames"] >= 1
    rows = (next(tmp_path.glob("per_seed_*.csv")).read_text().splitlines())
    assert len(rows) == 2
    row = dict(zip(rows[0].split(","), rows[1].split(",")))
    assert int(row["frames"]) == 80 and int(row["matches"]) > 0
    # on identical observations the factor graph is at least as accurate as Algorithm 1
    assert float(row["smcc_fg"]) <= float(row["smcc_det"]) + 1e-9
    assert 0.5 <= float(row["coverage95_tracked"]) <= 1.0

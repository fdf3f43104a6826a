"""A small version of experiments/human_inference_acceptance.py: one short simulated ParentsAreOut episode."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytest.importorskip("gtsam")
pytest.importorskip("open3d")


@pytest.mark.slow
def test_both_pipelines_run_on_a_simulated_episode(tmp_path):
    spec = importlib.util.spec_from_file_location("acceptance", ROOT / "experiments" / "human_inference_acceptance.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    (row,) = mod.run_seed(seed=3, duration_s=10.0, modes=["astar"], eval_every_s=2.0)
    assert row["n_moved"] > 0 and row["n_sightings"] > 0
    for key in ("smcc_prob_mean", "smcc_det_mean", "brier_prob", "brier_det", "coverage95_final",
                "expected_smcc_prob_final"):
        assert math.isfinite(row[key]), key
    assert 0.0 <= row["brier_prob"] <= 1.0 and 0.0 <= row["coverage95_final"] <= 1.0
    # the person walks past moved objects in 10 s: inferring their view beats assuming they saw nothing
    if row["n_moved_seen_by_person"] > 0:
        assert row["smcc_prob_mean"] < row["smcc_no_update_mean"]
    summary = mod.summarise([row])
    assert set(summary) == {"astar"} and "smcc_ratio_prob_over_det" in summary["astar"]


@pytest.mark.slow
def test_overrides_reach_the_probabilistic_pipeline_only():
    spec = importlib.util.spec_from_file_location("acceptance", ROOT / "experiments" / "human_inference_acceptance.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    (base,) = mod.run_seed(seed=3, duration_s=6.0, modes=["astar"], eval_every_s=2.0)
    (indep,) = mod.run_seed(seed=3, duration_s=6.0, modes=["astar"], eval_every_s=2.0,
                            overrides={"gaze_hypotheses": 0})
    assert indep["smcc_det_mean"] == base["smcc_det_mean"] and indep["brier_det"] == base["brier_det"]
    assert indep["brier_prob"] != base["brier_prob"]

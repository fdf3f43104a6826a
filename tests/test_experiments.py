"""The experiment layer on short simulated episodes: both estimators, saving, sweeps (local and Dask), the notebook."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tmm_prob.errors import FormatError, ValidationError
from tmm_prob.experiments import (
    RunConfig,
    Variant,
    ablation_variants,
    load_result,
    load_rows,
    make_jobs,
    run_comparison,
    run_sweep,
    save_rows,
)
from tmm_prob.io import seal_directory

ROOT = Path(__file__).resolve().parents[1]
SHORT = RunConfig(duration_s=3.0, metrics_every=3, expected_smcc_samples=16, checkpoints=3)


@pytest.fixture(scope="module")
def comparison():
    return run_comparison(SHORT)


def test_comparison_has_both_estimators_on_identical_inputs(comparison):
    fg, det = comparison["factor_graph"], comparison["deterministic"]
    n = 30
    for v in (fg, det):
        assert all(len(col) == n for col in v.frames.values())
    # identical frames and observations reach both pipelines
    assert fg.frames["n_observations"] == det.frames["n_observations"]
    assert fg.frames["n_sightings"] == det.frames["n_sightings"]
    # the person's own error does not depend on the estimator
    np.testing.assert_allclose(fg.frames["smcc_human_truth"], det.frames["smcc_human_truth"])
    # the probabilistic figures exist for the factor graph only (every metrics_every frames and the last)
    cov = np.asarray(fg.frames["coverage_robot"], float)
    assert np.isfinite(cov[[0, 3, 29]]).all() and np.isnan(cov[1])
    assert np.isnan(np.asarray(det.frames["coverage_robot"], float)).all()
    assert all(o.cov is None for o in det.beliefs["robot"].objects())
    assert all(o.cov is not None for o in fg.beliefs["robot"].objects())
    assert len(fg.checkpoints) == len(comparison.truth_checkpoints) == 3
    assert comparison.person_path.shape == (n, 3)


def test_summary_and_dataframe(comparison):
    rows = comparison.summary()
    assert [r["estimator"] for r in rows] == ["factor_graph", "deterministic"]
    for r in rows:
        assert r["final_smcc_inference"] == pytest.approx(comparison[r["estimator"]].frames["smcc_inference"][-1])
    df = comparison.to_dataframe()
    assert set(df["estimator"]) == {"factor_graph", "deterministic"} and len(df) == 60


def test_save_and_load_round_trip(comparison, tmp_path):
    comparison.save(tmp_path / "r")
    back = load_result(tmp_path / "r")
    assert back.config == comparison.config
    assert list(back.variants) == list(comparison.variants)
    for key, v in comparison.variants.items():
        np.testing.assert_allclose(back.variants[key].frames["smcc_inference"], v.frames["smcc_inference"])
        np.testing.assert_allclose(back.variants[key].beliefs["robot"].positions(), v.beliefs["robot"].positions())
        assert len(back.variants[key].checkpoints) == len(v.checkpoints)
    np.testing.assert_array_equal(back.grid.occupied, comparison.grid.occupied)
    assert not list((tmp_path / "r").rglob("*.pkl"))


def test_load_result_errors(tmp_path):
    with pytest.raises(FormatError, match="no MANIFEST.json"):
        load_result(tmp_path)
    (tmp_path / "config.json").write_text('{"format": "tmm_prob.result", "format_version": 99}')
    with pytest.raises(FormatError, match="no MANIFEST.json"):
        load_result(tmp_path)
    seal_directory(tmp_path, "result")
    with pytest.raises(FormatError, match="format_version"):
        load_result(tmp_path)


def test_same_seed_same_result(comparison):
    again = run_comparison(SHORT)
    for key, v in comparison.variants.items():
        assert again.variants[key].frames["smcc_inference"] == v.frames["smcc_inference"]
        assert again.variants[key].frames["smcc_robot"] == v.frames["smcc_robot"]


def test_config_and_variant_validation():
    with pytest.raises(ValidationError, match="duration_s"):
        RunConfig(duration_s=-1)
    with pytest.raises(ValidationError, match="seed"):
        RunConfig(seed=-3)
    with pytest.raises(ValidationError, match="estimator"):
        Variant(estimator="kalman")
    with pytest.raises(ValidationError, match="trajectory"):
        Variant(trajectory="teleport")
    with pytest.raises(ValidationError, match="detection"):
        Variant(detection="yolo")
    with pytest.raises(ValidationError, match="unknown config field"):
        RunConfig.from_dict({"scenario": "ParentsAreOut", "colour": "red"})
    assert Variant(detection="noise_model").detection == "noise_model:paper_like"
    assert len(ablation_variants()) == 2 * 2 * 3 * 2


def test_learned_perception_without_weights_is_a_clear_error(tmp_path, monkeypatch):
    from tmm_prob.experiments import make_perception
    from tmm_prob.perception import ModelWeightsError

    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path))  # an empty cache: the default model ids are not there
    with pytest.raises(ModelWeightsError, match="perception 'learned': the OWLv2 detector model "
                                                "'google/owlv2-base-patch16-ensemble' is not on this machine"):
        make_perception("learned", 0)


def _strip_timings(rows):
    import pandas as pd

    return pd.DataFrame([{k: v for k, v in r.items() if not (k.startswith("time_") or k.endswith("_ms_median"))}
                         for r in rows])


def test_sweep_on_a_dask_cluster_equals_the_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    base = RunConfig(duration_s=1.0, metrics_every=5, expected_smcc_samples=8, checkpoints=2)
    variants = [Variant("factor_graph"), Variant("deterministic")]
    jobs = make_jobs(base, variants, seeds=[0, 1])
    local, errors = run_sweep(jobs, max_workers=0)
    assert not errors and len(local) == 4
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote, errors = run_sweep(jobs, scheduler=cluster.scheduler_address)
    assert not errors
    a, b = _strip_timings(remote), _strip_timings(local)
    assert list(a.columns) == list(b.columns) and a.equals(b)  # NaN-aware: identical numbers, not just close
    paths = save_rows(local, tmp_path)
    assert all(p.exists() for p in paths)
    df = load_rows(tmp_path)
    assert len(df) == 4 and set(df["seed"]) == {0, 1}


def test_bad_scheduler_address():
    with pytest.raises(ValidationError, match="scheduler"):
        run_sweep([], scheduler="localhost")


def test_notebook_makes_its_sweep_on_a_fresh_clone_and_shows_its_figure(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("matplotlib_inline")
    nb = nbformat.read(ROOT / "notebooks" / "analysis.ipynb", as_version=4)
    # papermill-style: a cell after the one tagged "parameters" makes the sweep tiny
    k = next(i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))
    nb.cells.insert(k + 1, nbformat.v4.new_code_cell("SEEDS = [0, 1]\nDURATION_S = 1.0\nWORKERS = 0"))
    # a fresh clone: the notebook's folder beside a results/ without a sweep (here under tmp_path, not the repo's)
    (tmp_path / "notebooks").mkdir()
    monkeypatch.delenv("TMM_SWEEP_DIR", raising=False)
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")  # what Jupyter's kernel uses
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path / "notebooks")}})
    client.execute()
    sweep = tmp_path / "results" / "sweep"
    assert (sweep / "summary.parquet").is_file() and len(list((sweep / "runs").iterdir())) == 2
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "holds no sweep: making a small one (2 seeds x 1 s of ParentsAreOut)" in text
    assert "mean inference error ratio over 2 seeds" in text
    assert "1-sigma" in text
    figure = next(c for c in nb.cells if c.get("id") == "figure")
    assert any("image/png" in o.get("data", {}) for o in figure.outputs)  # drawn inline, not into Agg


def test_render_threads_change_no_image_and_are_validated():
    """The simulator's ray casts on several threads give the same images (a single-episode run uses the cores)."""
    from tmm_prob.errors import ValidationError
    from tmm_prob.experiments import default_render_threads, run_variants
    from tmm_prob.sim.render import RenderParams
    from tmm_prob.sim.simulator import SimParams, simulate

    a = simulate("ParentsAreOut", seed=3, duration_s=1.5, params=SimParams(render=RenderParams(nthreads=1)))
    b = simulate("ParentsAreOut", seed=3, duration_s=1.5, params=SimParams(render=RenderParams(nthreads=2)))
    for x, y in zip(a.steps, b.steps):
        assert np.array_equal(x.robot_frame.depth, y.robot_frame.depth)
        assert np.array_equal(x.robot_frame.instance, y.robot_frame.instance)
        assert x.visible_to_person == y.visible_to_person
    assert 1 <= default_render_threads() <= 4 and default_render_threads(1) == 1
    with pytest.raises(ValidationError, match="render_threads"):
        run_variants(RunConfig(duration_s=1.0), [Variant("deterministic", "ground_truth", "ground_truth", "none")],
                     render_threads=0)


def test_simulating_in_a_child_process_changes_no_result():
    """A single-episode run simulates beside the estimation (sim_process); every per-frame figure is the same."""
    from tmm_prob.experiments import default_sim_process, run_comparison

    config = RunConfig(scenario="CleanUp", seed=6, duration_s=3.0, metrics_every=3)
    a = run_comparison(config)
    b = run_comparison(config, sim_process=True)
    skip = {"robot_update_ms", "human_update_ms"}  # timings
    for name, va in a.variants.items():
        vb = b.variants[name]
        for col, values in va.frames.items():
            if col not in skip:
                assert np.array_equal(np.asarray(values, float), np.asarray(vb.frames[col], float), equal_nan=True), col
        assert va.beliefs["human_inferred"].to_dict() == vb.beliefs["human_inferred"].to_dict()
        assert va.stats == vb.stats
    assert a.sim_events == b.sim_events and a.sim_stats == b.sim_stats
    assert isinstance(default_sim_process(), bool)

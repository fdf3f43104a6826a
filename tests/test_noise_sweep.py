"""experiments/noise_sweep.py: levels and jobs, the bootstrap statistics, the preset table, one quick real sweep."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import time
from pathlib import Path

import numpy as np
import pytest

from tmm_prob.errors import ValidationError
from tmm_prob.experiments import ESTIMATORS, RunConfig, Variant
from tmm_prob.perception import NoiseModelParams

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ns():
    spec = importlib.util.spec_from_file_location("noise_sweep", ROOT / "experiments" / "noise_sweep.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_variants_take_noise_specs_in_canonical_form():
    v = Variant("deterministic", "noise_model:paper_like@fp=2,s=0.5", "noise_model:paper_like@s=1")
    assert v.detection == "noise_model:paper_like@s=0.5,fp=2" and v.pose == "noise_model:paper_like"
    assert Variant(detection="noise_model:cluttered").detection == "noise_model:cluttered"
    with pytest.raises(ValidationError, match="KEY=NUMBER"):
        Variant(detection="noise_model:paper_like@level=2")
    with pytest.raises(ValidationError, match="preset"):
        Variant(detection="noise_model:easy@s=2")


def test_levels_scale_paper_like(ns, monkeypatch):
    levels = ns.sweep_levels(joint=(0.0, 1.0, 2.0), alone=(4.0,), extra_presets=("cluttered",))
    specs = [lv.spec for lv in levels]
    assert specs[:3] == ["noise_model:paper_like@s=0", "noise_model:paper_like", "noise_model:paper_like@s=2"]
    assert "noise_model:paper_like@fp=4,miss=0,confusion=0" in specs and specs[-1] == "noise_model:cluttered"
    assert len(set(specs)) == len(specs) and len({lv.tag for lv in levels}) == len(levels)
    p = NoiseModelParams.from_spec(ns.level_spec("fp", 4.0).split(":", 1)[1])
    base = NoiseModelParams.preset("paper_like")
    assert p.false_positives_per_frame == pytest.approx(4 * base.false_positives_per_frame)
    assert p.confusion_prob == 0.0 and p.detect_prob_max == 1.0
    cl = NoiseModelParams.preset("cluttered")
    assert levels[-1].s == pytest.approx(cl.false_positives_per_frame / base.false_positives_per_frame)
    assert levels[-1].s > 1
    jobs = ns.sweep_jobs(RunConfig(duration_s=2.0), [20, 21], levels)  # one episode per seed feeds every level
    assert len(jobs) == 2 and len({j["id"] for j in jobs}) == len({j["hash"] for j in jobs}) == 2
    variants = [Variant(**v) for v in jobs[0]["variants"]]
    assert len(variants) == 2 * len(levels) and all(v.detection == v.pose for v in variants)
    assert {v.detection for v in variants} == set(specs) and {v.estimator for v in variants} == set(ESTIMATORS)
    # the hash follows the presets' values, not only their names
    again = ns.sweep_jobs(RunConfig(duration_s=2.0), [20, 21], levels)
    assert [j["hash"] for j in again] == [j["hash"] for j in jobs]
    real = NoiseModelParams.preset.__func__

    def changed(cls, name, **kw):
        p = real(cls, name, **kw)
        return dataclasses.replace(p, false_positives_per_frame=0.5) if name == "paper_like" else p

    monkeypatch.setattr(NoiseModelParams, "preset", classmethod(changed))
    moved = ns.sweep_jobs(RunConfig(duration_s=2.0), [20, 21], levels)
    assert all(a["hash"] != b["hash"] for a, b in zip(moved, jobs))


def test_seed_rules(ns):
    with pytest.raises(SystemExit, match="training seeds"):
        ns._check_seeds([0, 20], "calibrate")
    with pytest.raises(SystemExit, match=">= 20"):
        ns._check_seeds([9, 20], "sweep")
    ns._check_seeds(list(range(10)), "calibrate")
    ns._check_seeds([20, 27], "sweep")


def test_bootstrap_reference_values(ns):
    m, lo, hi = ns.bootstrap_mean([1.0, 1.0, 1.0])
    assert (m, lo, hi) == (1.0, 1.0, 1.0)
    x = np.random.default_rng(3).normal(2.0, 1.0, 400)
    m, lo, hi = ns.bootstrap_mean(x)
    se = x.std() / np.sqrt(x.size)  # the percentile interval of a mean of 400 is mean ± 1.645 se
    assert m == pytest.approx(x.mean()) and lo == pytest.approx(m - 1.645 * se, abs=0.3 * se)
    assert hi == pytest.approx(m + 1.645 * se, abs=0.3 * se)
    assert ns.bootstrap_ratio([1.0, 2.0, 3.0], [2.0, 4.0, 6.0]) == pytest.approx((0.5, 0.5, 0.5))
    r, lo, hi = ns.bootstrap_ratio([1.0, 3.0, np.nan], [2.0, 2.0, 1.0])
    assert r == pytest.approx(1.0) and lo < 1.0 < hi
    assert np.isnan(ns.bootstrap_mean([np.nan])[0])


def _rows(levels):
    rows = []
    for k, lv in enumerate(levels):
        for seed in (20, 21, 22):
            for est, scale in (("factor_graph", 1.0), ("deterministic", 2.0 + k)):
                rows.append({"detection": lv.spec, "pose": lv.spec, "trajectory": "astar", "estimator": est,
                             "seed": seed, "mean_smcc_robot": 0.01 * scale * (seed - 19),
                             "mean_smcc_inference": 0.1 * scale * (seed - 19)})
    return rows


def test_curves_table_block_and_figure(ns, tmp_path):
    levels = ns.sweep_levels(joint=(0.0, 1.0), alone=(2.0,), extra_presets=("cluttered",))
    rows = _rows(levels)
    rows.append({**rows[0], "seed": 23})  # a seed with one estimator only is left out
    curves = ns.sweep_curves(rows, levels)
    assert [c["seeds"] for c in curves] == [[20, 21, 22]] * len(levels)
    c1 = curves[1]  # k = 1: the deterministic pipeline 3 x the factor graph on every seed
    assert c1["mean_smcc_inference|ratio"] == pytest.approx((1 / 3, 1 / 3, 1 / 3))
    assert c1["mean_smcc_robot|factor_graph"][0] == pytest.approx(0.02)
    table = ns.curves_table(curves)
    assert table.count("\n") == len(levels) + 1 and "fp alone" in table and "cluttered" in table
    meta = {"scenario": "ParentsAreOut", "household": "default", "duration_s": 30.0, "seeds": "20-22",
            "n_seeds": 3, "command": "python experiments/noise_sweep.py sweep --seeds 20-22", "core_min": 12.0}
    block = ns.readme_block(curves, meta, "docs/figures/noise_sweep.png")
    assert "![noise sweep](docs/figures/noise_sweep.png)" in block and meta["command"] in block
    png = ns.plot_sweep(curves, tmp_path / "f.png", (0.344, 0.378))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_preset_table_in_docs_matches_the_presets(ns):
    assert ns.write_preset_table(check=True), "docs/noise_presets.md: run python experiments/noise_sweep.py presets"
    text = (ROOT / "docs" / "noise_presets.md").read_text()
    p = NoiseModelParams.preset("paper_like")
    row = next(line for line in text.splitlines() if line.startswith("| `paper_like`"))
    assert f"| {p.false_positives_per_frame:g} |" in row and f"| {100 * p.confusion_prob:g} % |" in row


def test_quick_sweep_end_to_end(ns, tmp_path):
    t0 = time.perf_counter()
    out = tmp_path / "quick"
    block = tmp_path / "block.md"
    assert ns.main(["sweep", "--quick", "--out", str(out), "--block-out", str(block)]) == 0
    rows = json.loads((out / "summary.json").read_text())
    assert {r["detection"] for r in rows} == {"noise_model:paper_like@s=0", "noise_model:paper_like"}
    assert {r["estimator"] for r in rows} == {"factor_graph", "deterministic"} and len(rows) == 4
    assert len(list((out / "rows").glob("*.json"))) == 1
    curves = json.loads((out / "curves.json").read_text())
    assert all(np.isfinite(c["mean_smcc_robot|deterministic"][0]) for c in curves)
    assert (out / "noise_sweep.png").is_file() and "--quick" in block.read_text()
    # resumed: nothing runs again, the same table comes back
    first = (out / "table.md").read_text()
    t1 = time.perf_counter()
    assert ns.main(["sweep", "--quick", "--out", str(out)]) == 0
    assert (out / "table.md").read_text() == first and time.perf_counter() - t1 < 0.5 * (t1 - t0) + 1.0

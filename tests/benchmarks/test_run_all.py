"""benchmarks/run_all.py builds its table from real benchmark output (the quick results of the other tests)."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_table_from_benchmark_results(tmp_path):
    spec = importlib.util.spec_from_file_location("run_all", ROOT / "benchmarks" / "run_all.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    human = {"weights_median_ms": 40.0, "weights_target_ms": 50.0, "path_median_ms": 35.0, "path_target_ms": 30.0,
             "path_length_ratio_to_exact": {"max": 1.02}}
    text = mod.table({"human": human})
    lines = text.splitlines()
    assert len(lines) == 4
    assert "| yes |" in lines[2] and "| **no** |" in lines[3]


def test_only_rejects_unknown_names_before_running_anything(capsys):
    import pytest

    spec = importlib.util.spec_from_file_location("run_all", ROOT / "benchmarks" / "run_all.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with pytest.raises(SystemExit) as e:
        mod.main(["--only", "sim,warp_drive", "--quick"])
    assert e.value.code == 2
    assert "warp_drive" in capsys.readouterr().err

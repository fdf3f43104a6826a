"""experiments/ablation_table.py: the episode time of the README block comes from the saved rows."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("ablation_table", ROOT / "experiments" / "ablation_table.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_episode_seconds_sums_the_saved_rows_and_skips_missing_ones(tmp_path):
    mod = _module()
    rows = tmp_path / "rows"
    rows.mkdir()
    (rows / "a.json").write_text(json.dumps({"id": "a", "timings": {"total": 12.5}}))
    (rows / "b.json").write_text(json.dumps({"id": "b", "timings": {"total": 7.5}}))
    (rows / "c.json").write_text(json.dumps({"id": "c"}))  # no timings: counts 0
    jobs = [{"id": "a"}, {"id": "b"}, {"id": "c"}, {"id": "not_run"}]
    assert mod._episode_seconds(rows, jobs) == 20.0
    assert mod._episode_seconds(rows, jobs[:1]) == 12.5

"""experiments/ablation_table.py: the episode time of the README block comes from the saved rows."""

import json

from .conftest import load_script


def _module():
    return load_script("experiments/ablation_table.py")


def test_episode_seconds_sums_the_finished_episodes_only(tmp_path):
    mod = _module()
    rows = tmp_path / "rows"
    rows.mkdir()

    def record(oid, hash_="h", status="ok", timings=None):
        rec = {"id": oid, "hash": hash_, "status": status, "rows": []}
        if timings is not None:
            rec["timings"] = {"total": timings}
        (rows / f"{oid}.json").write_text(json.dumps(rec))

    record("a", timings=12.5)
    record("b", timings=7.5)
    record("c")  # no timings: counts 0
    record("stale", hash_="old", timings=100.0)  # another configuration's episode: not counted
    record("failed", status="error", timings=50.0)  # not finished: not counted
    jobs = [{"id": k, "hash": "h"} for k in ("a", "b", "c", "stale", "failed", "not_run")]
    assert mod._episode_seconds(rows, jobs) == 20.0
    assert mod._episode_seconds(rows, jobs[:1]) == 12.5

"""Reliability: outputs appear complete or not at all, runs never mix, sweeps keep every finished job.

The interruption tests run the real ``tmm-prob sweep`` in a subprocess on tiny episodes and stop it
with SIGKILL and SIGINT; the write tests interrupt real writers (an exception, Ctrl-C, SIGKILL).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from tmm_prob.cli import main
from tmm_prob.errors import FormatError, ValidationError
from tmm_prob.experiments import (
    EpisodeResult,
    RunConfig,
    Variant,
    load_result,
    load_rows,
    make_jobs,
    run_sweep,
    run_variants,
    save_rows,
)
from tmm_prob.io import MANIFEST_NAME, atomic_directory, read_manifest, seal_directory
from tmm_prob.sim import load_episode, save_episode

ROOT = Path(__file__).resolve().parents[1]
TINY = RunConfig(duration_s=1.0, metrics_every=5, expected_smcc_samples=8, checkpoints=4)
DET = [Variant(estimator="deterministic")]


@pytest.fixture(scope="module")
def tiny_result() -> EpisodeResult:
    return run_variants(TINY, DET)


def _visible(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


# -- atomic folders -----------------------------------------------------------------------------
@pytest.mark.parametrize("stop", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_an_interrupted_write_leaves_nothing(tmp_path, stop):
    target = tmp_path / "out"
    with pytest.raises(type(stop)):
        with atomic_directory(target, "result") as tmp:
            (tmp / "config.json").write_text("{}")
            raise stop
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []  # the temporary folder is gone too


def test_a_killed_writer_leaves_nothing_a_reader_accepts(tmp_path):
    target = tmp_path / "run"
    code = ("import os, signal, sys\n"
            "from tmm_prob.io import atomic_directory\n"
            "with atomic_directory(sys.argv[1], 'result') as tmp:\n"
            "    (tmp / 'config.json').write_text('{}')\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(target)], timeout=120)
    assert proc.returncode == -signal.SIGKILL
    assert not target.exists()
    (partial,) = list(tmp_path.iterdir())  # the killed writer's hidden temporary folder
    assert partial.name.startswith(".run.partial-")
    for folder in (target, partial):
        with pytest.raises(FormatError):
            load_result(folder)


def test_result_save_is_atomic_and_refuses_to_mix(tiny_result, tmp_path, monkeypatch):
    out = tiny_result.save(tmp_path / "r")
    assert read_manifest(out, "result")["files"]["config.json"] > 0
    # the same config again: reproduces the folder, so it may be replaced
    tiny_result.save(out)
    other = replace(tiny_result, config=replace(TINY, seed=1))
    with pytest.raises(ValidationError, match="already exists and is not empty: pass --overwrite"):
        other.save(out)
    assert load_result(out).config.seed == 0
    # interrupted half-way through replacing: the old result stays whole
    real = EpisodeResult.write_files

    def half(self, d):
        (Path(d) / "config.json").write_text("{}")
        raise KeyboardInterrupt

    monkeypatch.setattr(EpisodeResult, "write_files", half)
    with pytest.raises(KeyboardInterrupt):
        other.save(out, overwrite=True)
    monkeypatch.setattr(EpisodeResult, "write_files", real)
    assert load_result(out).config.seed == 0
    assert _visible(tmp_path) == ["r"] and len(list(tmp_path.iterdir())) == 1


def test_a_shorter_run_never_reads_back_stale_checkpoints(tiny_result, tmp_path):
    out = tiny_result.save(tmp_path / "r")
    n = len(tiny_result.truth_checkpoints)
    assert n >= 2
    shorter = replace(tiny_result, config=replace(TINY, checkpoints=2), truth_checkpoints=tiny_result.truth_checkpoints[:2],
                      variants={k: replace(v, checkpoints=v.checkpoints[:2]) for k, v in tiny_result.variants.items()})
    shorter.save(out, overwrite=True)
    back = load_result(out)
    assert len(back.truth_checkpoints) == 2
    assert not (out / "beliefs" / f"checkpoint_{n - 1}_true.json").exists()  # replaced, not written over
    # a file dropped into the folder afterwards is not read; an edited listed file is refused
    (out / "beliefs" / "checkpoint_2_true.json").write_text((out / "beliefs" / "checkpoint_0_true.json").read_text())
    (out / "beliefs" / "checkpoint_2_human_true.json").write_text("{}")
    assert len(load_result(out).truth_checkpoints) == 2
    with open(out / "frames.csv", "a") as fh:
        fh.write("1,2,3\n")
    with pytest.raises(FormatError, match="frames.csv changed after the folder was written"):
        load_result(out)


def test_readers_refuse_partial_folders(tiny_result, tmp_path):
    out = tiny_result.save(tmp_path / "r")
    (out / "beliefs" / "final_true.json").unlink()
    with pytest.raises(FormatError, match="incomplete: beliefs/final_true.json"):
        load_result(out)
    (out / MANIFEST_NAME).unlink()
    with pytest.raises(FormatError, match="no MANIFEST.json"):
        load_result(out)


def test_episode_folders_are_atomic(tmp_path):
    from tmm_prob.sim import simulate

    ep = simulate("ParentsAreOut", seed=3, duration_s=0.6, rate_hz=5.0, render=True)
    out = save_episode(ep, tmp_path / "ep", save_frames=True)
    assert len(load_episode(out).steps) == len(ep.steps)
    other = simulate("ParentsAreOut", seed=4, duration_s=0.6, rate_hz=5.0, render=False)
    with pytest.raises(ValidationError, match="already exists"):
        save_episode(other, out)  # a re-simulation never lands in an old folder
    # a frame missing or truncated: refused up front, never a crash in the middle of a replay
    frame = out / "frames" / "robot_000001.npz"
    data = frame.read_bytes()
    frame.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="robot_000001.npz changed"):
        load_episode(out)
    seal_directory(out, "episode")
    with pytest.raises(FormatError, match="cannot read frame"):
        load_episode(out)
    frame.unlink()
    seal_directory(out, "episode")
    with pytest.raises(FormatError, match="robot_000001.npz is not in its manifest"):
        load_episode(out)


def test_summary_tables_are_checked(tmp_path):
    save_rows([{"a": 1.0, "b": "x"}], tmp_path)
    assert load_rows(tmp_path)["a"].tolist() == [1.0]
    data = (tmp_path / "summary.parquet").read_bytes()
    (tmp_path / "summary.parquet").write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="summary.parquet cannot be read"):
        load_rows(tmp_path)


# -- sweeps -------------------------------------------------------------------------------------
def test_run_folders_are_unique_per_household_path(tmp_path):
    text = (ROOT / "tmm_prob" / "sim" / "households" / "loft.json").read_text()
    paths = []
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        paths.append(tmp_path / sub / "house.json")
        paths[-1].write_text(text)
    jobs = make_jobs(TINY, DET, [0], households=[str(p) for p in paths] + ["default"], out_dir=tmp_path / "runs")
    outs = [j["out"] for j in jobs]
    assert len(set(outs)) == 3 and all("house-" in o for o in outs[:2]) and outs[2].endswith("default__seed0")
    with pytest.raises(ValidationError, match="same job twice"):
        make_jobs(TINY, DET, [0, 0])


def test_a_failing_job_is_recorded_and_the_sweep_goes_on(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text((ROOT / "tmm_prob" / "sim" / "households" / "loft.json").read_text())
    jobs = make_jobs(TINY, DET, [0], households=["default", str(bad)], out_dir=tmp_path / "runs")
    bad.write_text("{ not json")  # breaks after the sweep was planned
    rows, errors = run_sweep(jobs, max_workers=0, rows_dir=tmp_path / "rows")
    assert len(rows) == 1 and len(errors) == 1 and "FormatError" in errors[0]
    records = {p.stem: json.loads(p.read_text()) for p in (tmp_path / "rows").iterdir()}
    assert sorted(r["status"] for r in records.values()) == ["failed", "ok"]
    # a re-run skips the finished job (its folder is complete) and retries the failed one
    bad.write_text((ROOT / "tmm_prob" / "sim" / "households" / "loft.json").read_text())
    before = (Path(jobs[0]["out"]) / MANIFEST_NAME).stat().st_mtime_ns
    rows, errors = run_sweep(jobs, max_workers=0, rows_dir=tmp_path / "rows")
    assert len(rows) == 2 and errors == []
    assert (Path(jobs[0]["out"]) / MANIFEST_NAME).stat().st_mtime_ns == before


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for_rows(rows: Path, n: int, proc: subprocess.Popen, timeout_s: float = 300.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if rows.is_dir() and len(list(rows.glob("*.json"))) >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended early with {proc.returncode}: {proc.stderr.read()}")
        time.sleep(0.2)
    proc.kill()
    pytest.fail(f"no {n} finished rows after {timeout_s} s")


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the worker processes")
def test_a_killed_or_interrupted_sweep_keeps_every_finished_row_and_resumes(tmp_path):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "tmm_prob", "-v", "sweep", "--seeds", "0-3", "--duration", "1",
           "--estimators", "deterministic", "--workers", "2", "--out", str(out)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # SIGKILL of the main process: the workers exit, the finished rows stay
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    _wait_for_rows(out / "rows", 1, proc)
    workers = _children(proc.pid)
    assert workers, "the sweep runs in worker processes"
    proc.kill()
    proc.wait(30)
    t0 = time.monotonic()
    while any(_alive(w) for w in workers) and time.monotonic() - t0 < 20:
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers), "workers outlived their killed parent"
    finished = {p.name for p in (out / "rows").glob("*.json")}
    assert finished and all(json.loads((out / "rows" / f).read_text())["status"] == "ok" for f in finished)
    # Ctrl-C (SIGINT) of a resumed run: exit 130, the partial summary, nothing finished lost
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    _wait_for_rows(out / "rows", len(finished) + 1, proc)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "resuming" in stderr and "interrupted" in stdout
    kept = {p.name for p in (out / "rows").glob("*.json")}
    assert finished <= kept and len(kept) > len(finished)
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary) == len(kept)
    # and a last run finishes the rest, computing only what is missing
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"resuming: {len(kept)} of 4 jobs already finished" in done.stderr
    assert len(json.loads((out / "summary.json").read_text())) == 4


# -- arguments checked before the work ----------------------------------------------------------
def test_output_paths_are_checked_before_any_work(tmp_path, capsys):
    afile = tmp_path / "file.txt"
    afile.write_text("x")
    t0 = time.monotonic()
    for argv in (["run", "--out", str(afile)], ["compare", "--out", str(afile / "sub")],
                 ["simulate", "ParentsAreOut", "--seed", "0", "--out", str(afile)],
                 ["sweep", "--out", str(afile)], ["run", "--household", str(tmp_path / "nope.json"), "--out",
                                                   str(tmp_path / "r")]):
        assert main(argv) == 1, argv
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "Traceback" not in err, err
    assert time.monotonic() - t0 < 30  # refused up front, not after simulating
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("keep me")
    assert main(["run", "--duration", "1", "--out", str(tmp_path / "full")]) == 1
    assert "pass --overwrite" in capsys.readouterr().err
    assert (tmp_path / "full" / "x").read_text() == "keep me"


def test_a_bad_scheduler_is_refused_at_once(tmp_path, capsys):
    t0 = time.monotonic()
    assert main(["sweep", "--seeds", "0", "--scheduler", "foo://bar", "--out", str(tmp_path / "s")]) == 1
    assert time.monotonic() - t0 < 15
    err = capsys.readouterr().err.strip()
    assert "scheduler" in err and err.count("\n") == 0


def test_same_seed_same_bytes(tiny_result, tmp_path):
    import pandas as pd

    a = tiny_result.save(tmp_path / "a")
    b = run_variants(TINY, DET).save(tmp_path / "b")
    for name in sorted(read_manifest(a, "result")["files"]):
        if name.startswith("beliefs/") or name in ("map.yaml", "map.pgm", "events.json"):
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
    fa, fb = pd.read_csv(a / "frames.csv"), pd.read_csv(b / "frames.csv")
    cols = [c for c in fa.columns if "time" not in c and not c.endswith(("_s", "_ms"))]
    pd.testing.assert_frame_equal(fa[cols], fb[cols])


def test_assist_reads_a_one_variant_run_through_its_manifest(tiny_result, tmp_path):
    from tmm_prob.assist.episode_io import load_checkpoint_pairs, load_final_pair

    out = tiny_result.save(tmp_path / "r")  # `tmm-prob run --estimator deterministic`: tagged file names
    robot, human = load_final_pair(out)
    assert set(robot.ids) == set(tiny_result.variants[next(iter(tiny_result.variants))].beliefs["robot"].ids)
    assert len(load_checkpoint_pairs(out)) == len(tiny_result.truth_checkpoints)
    (out / MANIFEST_NAME).unlink()
    with pytest.raises(FormatError, match="no MANIFEST.json"):
        load_final_pair(out)

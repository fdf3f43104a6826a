"""``tmm-prob simulate`` → ``run/compare --episode`` → ``assist``: a simulated episode is read back, not re-simulated."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tmm_prob.cli import main
from tmm_prob.experiments import load_result

# not the defaults of `run` (ParentsAreOut, seed 0, 10 Hz), so a config taken from the defaults fails the test
SCENARIO, SEED, DURATION_S, RATE_HZ = "StaticWalkthrough", 1, 1.0, 5.0


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "episode"
    assert main(["simulate", SCENARIO, "--seed", str(SEED), "--duration", str(DURATION_S), "--rate", str(RATE_HZ),
                 "--save-frames", "--no-progress", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def episode_without_frames(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "no_frames"
    assert main(["simulate", "ParentsAreOut", "--seed", "0", "--duration", "0.2", "--no-progress",
                 "--out", str(out)]) == 0
    return out


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


def _beliefs(result) -> dict:
    return {k: {name: b.to_dict() for name, b in v.beliefs.items()} for k, v in result.variants.items()}


@pytest.fixture(scope="module")
def run_dir(episode, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "deterministic"
    assert main(["run", "--episode", str(episode), "--estimator", "deterministic", "--out", str(out)]) == 0
    return out


def test_run_episode_takes_its_config_from_the_episode(episode, run_dir):
    a = load_result(run_dir)
    header = json.loads((episode / "episode.json").read_text())["config"]
    assert (a.config.scenario, a.config.seed, a.config.household) == (SCENARIO, SEED, header["household"])
    assert (a.config.duration_s, a.config.rate_hz) == (DURATION_S, RATE_HZ)
    assert len(a["deterministic|ground_truth|ground_truth|astar"].frames["t"]) == header["n_steps"] == 5


def test_run_episode_twice_gives_the_same_beliefs_as_each_other_and_as_a_live_run(episode, run_dir, tmp_path):
    a = load_result(run_dir)
    # options that agree with the episode are accepted
    assert main(["run", "--episode", str(episode), "--estimator", "deterministic", "--scenario", SCENARIO,
                 "--seed", str(SEED), "--out", str(tmp_path / "b")]) == 0
    assert _beliefs(load_result(tmp_path / "b")) == _beliefs(a)
    # simulating the result's config live gives the same beliefs, to the episode's stored precision (1e-6 m)
    assert main(["run", "--scenario", SCENARIO, "--seed", str(SEED), "--duration", str(DURATION_S), "--rate",
                 str(RATE_HZ), "--estimator", "deterministic", "--out", str(tmp_path / "live")]) == 0
    live = load_result(tmp_path / "live")
    assert live.config == a.config
    for key, v in a.variants.items():
        for name, b in v.beliefs.items():
            other = live[key].beliefs[name]
            assert b.ids == other.ids
            np.testing.assert_allclose(b.positions(b.ids), other.positions(b.ids), atol=1e-5)


def test_simulate_then_run_episode_then_assist(episode, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "--episode", str(episode), "--out", str(run)]) == 0  # factor_graph: what assist reads
    capsys.readouterr()
    assert main(["assist", str(run), "--activity", "washing the dishes", "--reasoner", "random"]) == 0
    assert "activity: washing the dishes" in capsys.readouterr().out


def test_assist_on_a_simulated_episode_points_at_run_episode(episode, capsys):
    assert main(["assist", str(episode), "--activity", "washing the dishes"]) == 1
    err = _one_line_error(capsys)
    assert "is a simulated episode" in err and f"tmm-prob run --episode {episode} --out RUN" in err
    assert main(["assist-eval", "--runs", str(episode), "--reasoners", "random"]) == 1
    assert f"tmm-prob run --episode {episode} --out RUN" in _one_line_error(capsys)


def test_run_episode_refuses_conflicting_options_before_the_work(episode, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--episode", str(episode), "--seed", "3", "--out", str(out)]) == 1
    err = _one_line_error(capsys)
    assert f"--seed 3 conflicts with the episode's seed {SEED}" in err and "--episode replaces" in err
    assert main(["compare", "--episode", str(episode), "--scenario", "CleanUp", "--out", str(out)]) == 1
    assert "--scenario 'CleanUp' conflicts" in _one_line_error(capsys)
    assert not out.exists()


def test_run_episode_without_frames_names_save_frames(episode_without_frames, tmp_path, capsys):
    assert main(["run", "--episode", str(episode_without_frames), "--out", str(tmp_path / "out")]) == 1
    err = _one_line_error(capsys)
    assert "holds no frames" in err and "--save-frames" in err
    assert not (tmp_path / "out").exists()


def test_run_episode_refuses_what_is_not_an_episode(run_dir, tmp_path, capsys):
    assert main(["run", "--episode", str(tmp_path / "missing"), "--out", str(tmp_path / "out")]) == 1
    assert "--episode" in _one_line_error(capsys)
    assert main(["compare", "--episode", str(run_dir), "--out", str(tmp_path / "out")]) == 1
    assert "is a RUN folder" in _one_line_error(capsys)

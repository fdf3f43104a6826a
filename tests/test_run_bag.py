"""`tmm-prob export-bag` then `tmm-prob run-bag` reproduce the beliefs of feeding the same frames directly.

The direct run is :func:`tmm_prob.replay.run_frames` over the episode's own robot frames; the bag run reads
the frames back from a rosbag2 (both storage formats) through :func:`tmm_prob.io.rosbag.read_bag`.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rosbags")

from tmm_prob.belief import load_belief  # noqa: E402
from tmm_prob.cli import main  # noqa: E402
from tmm_prob.errors import FormatError, ValidationError  # noqa: E402
from tmm_prob.io import read_manifest  # noqa: E402
from tmm_prob.replay import run_frames  # noqa: E402
from tmm_prob.sim import load_episode  # noqa: E402


@pytest.fixture(scope="module")
def episode_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("ep") / "episode"
    assert main(["simulate", "ParentsAreOut", "--seed", "2", "--duration", "8", "--rate", "2.5", "--save-frames",
                 "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def direct(episode_dir):
    ep = load_episode(episode_dir, agents=("robot",))
    return run_frames([s.robot_frame for s in ep.steps], ep.initial_robot_belief, ep.grid,
                      initial_person=ep.initial_person_belief, checkpoint_every_s=2.0)


def _same(a, b):
    assert a.ids == b.ids
    for oid in a.ids:
        np.testing.assert_allclose(a[oid].mean, b[oid].mean, atol=1e-9, err_msg=oid)
        if a[oid].cov is None:
            assert b[oid].cov is None
        else:
            np.testing.assert_allclose(a[oid].cov, b[oid].cov, atol=1e-12, err_msg=oid)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_export_then_run_bag_reproduces_the_direct_run(episode_dir, direct, tmp_path, storage, capsys):
    kit = tmp_path / "kit"
    assert main(["export-bag", str(episode_dir), "--storage", storage, "--out", str(kit)]) == 0
    assert "run-bag" in capsys.readouterr().out
    assert read_manifest(kit, "bag_export")["files"]
    run = tmp_path / "run"
    assert main(["run-bag", str(kit / "bag"), "--map", str(kit / "map.yaml"), "--initial", str(kit / "initial.json"),
                 "--person-initial", str(kit / "person_initial.json"),
                 "--checkpoint-every", "2", "--out", str(run)]) == 0
    assert read_manifest(run, "stream")
    assert direct.frames["n_sightings"] and sum(direct.frames["n_observations"]) > 0
    for name in ("robot", "human_inferred"):
        _same(load_belief(run / "beliefs" / f"final_{name}.json"), direct.beliefs[name])
    k = len(direct.checkpoints)
    assert (run / "beliefs" / f"checkpoint_{k - 1}_robot.json").is_file()
    assert not (run / "beliefs" / f"checkpoint_{k}_robot.json").exists()
    _same(load_belief(run / "beliefs" / "checkpoint_0_human_inferred.json"), direct.checkpoints[0]["human_inferred"])


def test_run_bag_refuses_bad_input_before_the_work(episode_dir, tmp_path, capsys):
    kit = tmp_path / "kit"
    assert main(["export-bag", str(episode_dir), "--out", str(kit)]) == 0
    capsys.readouterr()
    base = ["run-bag", str(kit / "bag"), "--map", str(kit / "map.yaml"), "--initial", str(kit / "initial.json")]
    # a topic the bag does not have: one line naming it
    assert main(base + ["--topic", "rgb_topic=/nope/rgb", "--out", str(tmp_path / "r1")]) == 1
    err = capsys.readouterr().err.strip()
    assert "/nope/rgb" in err and err.count("\n") == 0
    assert not (tmp_path / "r1").exists()
    # a bad override, a bad map
    assert main(base + ["--topic", "no_such_field=1", "--out", str(tmp_path / "r2")]) == 1
    assert "--topic" in capsys.readouterr().err
    (tmp_path / "bad.yaml").write_text("image: [")
    assert main(["run-bag", str(kit / "bag"), "--map", str(tmp_path / "bad.yaml"), "--initial",
                 str(kit / "initial.json"), "--out", str(tmp_path / "r3")]) == 1
    assert capsys.readouterr().err.count("\n") == 1
    # the learned back end's options: refused without it, and missing weights are one line before the work
    assert main(base + ["--model-dir", str(tmp_path), "--out", str(tmp_path / "r4")]) == 1
    assert "--model-dir" in capsys.readouterr().err
    assert main(base + ["--perception", "learned", "--model-dir", str(tmp_path / "no_weights"),
                        "--out", str(tmp_path / "r5")]) == 1
    err = capsys.readouterr().err.strip()
    assert "no_weights" in err and err.count("\n") == 0
    assert not (tmp_path / "r5").exists()
    # exporting into the same folder again needs --overwrite
    assert main(["export-bag", str(episode_dir), "--out", str(kit)]) == 1
    assert "--overwrite" in capsys.readouterr().err


def test_run_frames_validates_its_inputs(direct):
    with pytest.raises(ValidationError, match="trajectory"):
        run_frames([], direct.beliefs["robot"], direct.grid, trajectory="ground_truth")
    with pytest.raises(ValidationError, match="no frames"):
        run_frames([], direct.beliefs["robot"], direct.grid)
    with pytest.raises(FormatError):
        load_belief(__file__)  # not JSON: the reader's contract


def test_assist_reads_a_bag_run(episode_dir, tmp_path):
    from tmm_prob.assist.episode_io import load_checkpoint_pairs, load_final_pair

    kit, run = tmp_path / "kit", tmp_path / "run"
    assert main(["export-bag", str(episode_dir), "--out", str(kit)]) == 0
    assert main(["run-bag", str(kit / "bag"), "--map", str(kit / "map.yaml"), "--initial", str(kit / "initial.json"),
                 "--estimator", "deterministic", "--out", str(run)]) == 0
    robot, human = load_final_pair(run)
    assert robot.ids == human.ids and len(load_checkpoint_pairs(run)) >= 1

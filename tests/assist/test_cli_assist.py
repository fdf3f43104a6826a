import json

import numpy as np
import pytest

from tmm_prob.belief import BeliefState, ObjectBelief, save_belief
from tmm_prob.cli import main


@pytest.fixture
def episode(tmp_path):
    """A run directory in the layout the episode runner writes."""
    d = tmp_path / "run" / "beliefs"
    d.mkdir(parents=True)
    cov = np.eye(3) * 0.01
    robot = BeliefState([ObjectBelief("plate_0", "plate", [1, 1, 0.8], cov),
                         ObjectBelief("toothbrush_0", "toothbrush", [4, 2, 0.5], cov),
                         ObjectBelief("book_0", "book", [0, 5, 1.0], cov)])
    human = BeliefState([ObjectBelief("plate_0", "plate", [6, 1, 0.8], cov),
                         ObjectBelief("toothbrush_0", "toothbrush", [8, 2, 0.5], cov),
                         ObjectBelief("book_0", "book", [0, 5, 1.0], cov)])
    for name, (r, h) in {"final": (robot, human), "checkpoint_0": (robot, robot), "checkpoint_1": (robot, human)}.items():
        save_belief(r, d / f"{name}_robot.json")
        save_belief(h, d / f"{name}_human_inferred.json")
    return tmp_path / "run"


def test_assist_prints_what_to_tell(episode, capsys):
    assert main(["assist", str(episode), "--activity", "washing the dishes", "--all"]) == 0
    out = capsys.readouterr().out
    assert "2 unaware objects" in out
    assert "tell: plate_0" in out and "skip: toothbrush_0" in out and "book_0" not in out


def test_assist_belief_files_json_and_checkpoints(episode, capsys):
    b = episode / "beliefs"
    assert main(["assist", "--robot-belief", str(b / "final_robot.json"), "--human-belief",
                 str(b / "final_human_inferred.json"), "--activity", "brushing teeth", "--json",
                 "--rule", "probabilistic"]) == 0
    data = json.loads(capsys.readouterr().out)
    tell = {u["id"]: u["tell"] for u in data["unaware"]}
    assert tell == {"plate_0": False, "toothbrush_0": True}
    assert main(["assist", str(episode), "--checkpoint", "0", "--activity", "reading a book"]) == 0
    assert "nothing to tell" in capsys.readouterr().out
    assert main(["assist", str(episode), "--checkpoint", "7", "--activity", "reading a book"]) == 1
    assert "no checkpoint 7" in capsys.readouterr().err
    assert main(["assist", str(episode / "nope"), "--activity", "reading a book"]) == 1


def test_assist_eval_synthetic_and_episodes(episode, tmp_path, capsys):
    out = tmp_path / "res.json"
    assert main(["assist-eval", "--synthetic-episodes", "1", "--checkpoints", "2", "--reasoners", "embedding,random",
                 "--per-activity", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "embedding (this work)" in text and "deBERTa-v3 zero-shot (paper)" in text and "washing the dishes" in text
    res = json.loads(out.read_text())
    assert [r["reasoner"] for r in res["results"]] == ["embedding", "random"]
    assert res["results"][0]["cross_validated"] is True
    assert main(["assist-eval", "--episodes", str(episode), "--reasoners", "random"]) == 0
    assert "random (this work)" in capsys.readouterr().out

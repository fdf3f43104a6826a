import subprocess
import sys

import pytest

from tmm_prob.belief import BeliefState, GaussianComponent, ObjectBelief, load_belief, save_belief
from tmm_prob.cli import build_parser, main

from .conftest import make_belief


def test_every_command_has_help(capsys):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) >= {"demo", "belief"}
    for name in sub.choices:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
        assert "usage: tmm-prob " + name in capsys.readouterr().out


def test_belief_command(tmp_path, capsys):
    b = make_belief(["mug", "plate"], covs=0.05)
    path = save_belief(b, tmp_path / "b.json")
    assert main(["belief", str(path)]) == 0
    out = capsys.readouterr().out
    assert "mug_0" in out and "plate_0" in out and "max sigma [m]" in out and " 0.050 " in out
    assert main(["belief", str(path), "--object", "mug_0"]) == 0
    out = capsys.readouterr().out
    assert "sigma x, y, z [m]:   (0.050, 0.050, 0.050)" in out and "cov [m^2] row 0:    (0.0025, 0, 0)" in out
    mixed = make_belief(["mug"], covs=0.05)
    obj = mixed[mixed.ids[0]]
    far = obj.mean + [2.0, 0.0, 0.0]
    two = ObjectBelief(obj.id, obj.cls, obj.mean, obj.cov, p_seen=0.25,
                       components=(GaussianComponent(0.75, obj.mean, obj.cov), GaussianComponent(0.25, far, obj.cov)))
    save_belief(BeliefState([two]), tmp_path / "m.json")
    assert main(["belief", str(tmp_path / "m.json"), "--object", obj.id]) == 0
    out = capsys.readouterr().out
    assert "p_seen: 0.250   (probability that the person has seen" in out
    assert "a mixture of 2 places" in out and "1: weight 0.250" in out and "weight 1 - p_seen" in out


def test_bad_arguments_give_one_line_errors(tmp_path, capsys):
    path = save_belief(make_belief(["mug"]), tmp_path / "b.json")
    assert main(["belief", str(path), "--object", "nope"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no object with id 'nope'" in err
    assert main(["belief", str(tmp_path / "missing.json")]) == 1
    assert "No such file" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema_version": 1, "objects": [{"id": "a"}]}')
    assert main(["belief", str(bad)]) == 1
    assert "missing the field 'cls'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2


def test_console_script_entry_point():
    out = subprocess.run([sys.executable, "-m", "tmm_prob", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "usage: tmm-prob" in out.stdout


def test_demo_compare_run_and_ablation_commands(tmp_path, capsys):
    assert main(["demo", "--duration", "1", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert "| factor_graph |" in out and "| deterministic |" in out
    for name in ("figure.png", "figure.pdf", "table.md", "summary.md", "summary.html", "beliefs/final_robot.json"):
        assert (tmp_path / "demo" / name).exists(), name
    robot_file = tmp_path / "demo" / "beliefs" / "final_robot.json"
    first_id = load_belief(robot_file).ids[0]
    assert main(["belief", str(robot_file), "--object", first_id]) == 0
    assert "cov [m^2]" in capsys.readouterr().out
    assert main(["run", "--estimator", "deterministic", "--duration", "1", "--out", str(tmp_path / "run")]) == 0
    assert (tmp_path / "run" / "frames.csv").exists()
    capsys.readouterr()
    assert main(["ablation", "--seeds", "0", "--duration", "1", "--detection", "ground_truth", "--pose",
                 "ground_truth", "noise_model", "--trajectory", "astar", "none", "--workers", "0",
                 "--out", str(tmp_path / "abl")]) == 0
    table = (tmp_path / "abl" / "table.md").read_text()
    assert table.count("\n") == 2 + 4  # header, rule, 2 poses x 2 trajectories
    assert "factor_graph [m]" in table and "deterministic [m]" in table


def test_experiment_commands_reject_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--perception", "yolo", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert main(["run", "--duration", "-2", "--out", str(tmp_path)]) == 1
    assert "--duration must be > 0" in capsys.readouterr().err
    assert main(["run", "--perception", "learned", "--out", str(tmp_path)]) == 1
    assert "learned" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", "--seeds", "x-y", "--out", str(tmp_path)])


def test_progress_bars_only_where_asked(tmp_path, capsys):
    """Not a terminal (pytest's capture): no bar unless ``--progress always``; the bar shows a total."""
    argv = ["simulate", "ParentsAreOut", "--seed", "1", "--duration", "0.3", "--rate", "10"]
    assert main(argv + ["--out", str(tmp_path / "a")]) == 0
    assert "step" not in capsys.readouterr().err
    assert main(["--progress", "always"] + argv + ["--out", str(tmp_path / "b")]) == 0
    assert "/3 [" in capsys.readouterr().err  # 3 steps: the total is known
    assert main(["--progress", "never"] + argv + ["--out", str(tmp_path / "c")]) == 0
    assert "step" not in capsys.readouterr().err

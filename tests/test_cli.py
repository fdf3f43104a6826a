import subprocess
import sys

import numpy as np
import pytest

from tmm_prob.belief import load_belief, save_belief
from tmm_prob.cli import COMMAND_MODULES, build_parser, main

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
    assert "mug_0" in out and "plate_0" in out
    assert main(["belief", str(path), "--object", "mug_0"]) == 0
    out = capsys.readouterr().out
    assert "sigma [m]: [0.05 0.05 0.05]" in out and "cov [m^2]" in out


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
    assert "duration_s must be > 0" in capsys.readouterr().err
    assert main(["run", "--perception", "learned", "--out", str(tmp_path)]) == 1
    assert "learned" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", "--seeds", "x-y", "--out", str(tmp_path)])

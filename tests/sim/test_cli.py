"""``tmm-prob simulate``: writes a loadable episode; bad input ends in a one-line error and exit code 1 (2 for usage)."""

from __future__ import annotations

from tmm_prob.cli import main
from tmm_prob.sim import load_episode


def test_simulate_writes_episode(tmp_path, capsys):
    out = tmp_path / "ep"
    rc = main(["simulate", "StaticWalkthrough", "--seed", "3", "--out", str(out), "--duration", "1",
               "--rate", "5", "--household", "bungalow", "--save-frames", "--no-progress"])
    assert rc == 0
    assert "wrote 5 steps" in capsys.readouterr().out
    ep = load_episode(out)
    assert ep.config["scenario"] == "StaticWalkthrough" and ep.config["seed"] == 3
    assert ep.household.name == "bungalow" and len(ep.steps) == 5
    assert ep.steps[0].robot_frame.rgb.shape == (240, 320, 3)


def test_simulate_bad_input(tmp_path, capsys):
    assert main(["simulate", "ParentsAreOut", "--seed", "0", "--out", str(tmp_path / "a"), "--duration", "-2"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("tmm-prob simulate: error:") and "duration" in err and "\n" not in err
    assert main(["simulate", "ParentsAreOut", "--seed", "0", "--out", str(tmp_path / "b"), "--household",
                 str(tmp_path / "missing.json")]) == 1
    err = capsys.readouterr().err.strip()
    assert "unknown household" in err and "\n" not in err
    try:
        main(["simulate", "Picnic", "--seed", "0", "--out", str(tmp_path / "c")])
    except SystemExit as exc:
        assert exc.code == 2
    else:  # pragma: no cover
        raise AssertionError("argparse accepted an unknown scenario")

"""experiments/gaze_accuracy.py: the ear-line direction and a quick run."""

import json
import math

import numpy as np
import pytest

from .conftest import load_script


def _module():
    return load_script("experiments/gaze_accuracy.py")


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, 3.0])
def test_ear_line_points_forward(yaw):
    """A head facing ``yaw`` has its left ear at yaw + 90 degrees: the ear line's normal is the facing direction."""
    mod = _module()
    from tmm_prob.perception.person import LEFT_EAR, RIGHT_EAR

    P = np.full((17, 3), np.nan)
    c = np.array([2.0, 1.0, 1.6])
    left = np.array([math.cos(yaw + math.pi / 2), math.sin(yaw + math.pi / 2), 0.0]) * 0.08
    P[LEFT_EAR], P[RIGHT_EAR] = c + left, c - left
    assert abs(float(mod.wrap(mod.ear_line_yaw(P) - yaw))) < 1e-9
    P[RIGHT_EAR] = np.nan
    assert mod.ear_line_yaw(P) is None


def test_quick_run_measures_every_back_end(tmp_path, capsys):
    pytest.importorskip("open3d")
    mod = _module()
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "summary.json").read_text())
    gt = doc["summary"]["ground_truth"]
    assert gt["sightings"] > 0 and gt["torso"]["n"] > 0 and gt["ear line"]["n"] > 0
    # the torso normal measures the torso far better than it measures the head
    assert gt["torso vs body"]["median_deg"] < gt["torso"]["median_deg"]
    assert "| perception | measure |" in capsys.readouterr().out

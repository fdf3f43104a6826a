"""experiments/error_breakdown.py: the SMCC breakdown, the inferred-heading trajectory and the quick run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tmm_prob.belief import BeliefState, ObjectBelief
from tmm_prob.metrics import smcc_per_object

from .conftest import load_script


def _module():
    return load_script("experiments/error_breakdown.py")


def _belief(rows) -> BeliefState:
    return BeliefState(ObjectBelief(i, c, np.array(m, dtype=float)) for i, c, m in rows)


def test_breakdown_parts_by_hand_and_sum_to_smcc():
    mod = _module()
    # truth: two mugs moved (m1 to (5,0,0), m2 to (0,5,0)), a book moved to (9,9,0), a plate did not move
    true_state = _belief([("m1", "mug", (5, 0, 0)), ("m2", "mug", (0, 5, 0)), ("m3", "mug", (2, 2, 0)),
                          ("b1", "book", (9, 9, 0)), ("p1", "plate", (-3, 0, 0))])
    moved = ["m1", "m2", "b1"]
    # the person saw m1's move (its slot is at the new place); missed m2's and the book's
    person = _belief([("m1", "mug", (5, 0, 0)), ("m2", "mug", (0, 0, 0)), ("m3", "mug", (2, 2, 0)),
                      ("b1", "book", (1, 1, 0)), ("p1", "plate", (-3, 0, 0))])
    # the inference: believes the book's move was seen (false "seen"), misses m1's move (slot at (4,0,0), 1 m off
    # the new place), places m2 and m3 0.1 m off their person places; the plate 0.5 m off
    believed = _belief([("x1", "mug", (4, 0, 0)), ("x2", "mug", (0, 0.1, 0)), ("x3", "mug", (2, 2.1, 0)),
                        ("y1", "book", (9, 9.2, 0)), ("z1", "plate", (-3, 0.5, 0))])
    parts = mod.error_breakdown(believed, person, true_state, moved)
    n = 5
    # (a) believed seen, not seen: the book slot at (9, 9.2) is 0.2 m from the moved book, the person's at (1, 1)
    assert parts["believed_seen_not_seen"] == pytest.approx(math.hypot(8, 8.2) / n)
    # (b) seen, believed unseen: the person's m1 slot is at the new place, the believed (4, 0) is 1 m from it
    assert parts["seen_believed_unseen"] == pytest.approx(1.0 / n)
    # (c) placement: the mug slots matched to (0,0) and (2,2) (0.1 each) and the plate (0.5)
    assert parts["placement"] == pytest.approx((0.1 + 0.1 + 0.5) / n)
    assert parts["total"] == pytest.approx(sum(parts[k] for k in mod.PARTS))
    assert parts["total"] == pytest.approx(smcc_per_object(believed, person))


def test_breakdown_within_tolerance_is_placement():
    mod = _module()
    true_state = _belief([("a", "cup", (1, 0, 0))])
    # both at the new place (within 0.3 m): placement
    parts = mod.error_breakdown(_belief([("a", "cup", (1.2, 0, 0))]), _belief([("a", "cup", (1, 0.1, 0))]),
                                true_state, ["a"])
    assert parts["placement"] == pytest.approx(math.hypot(0.2, 0.1))
    assert parts["believed_seen_not_seen"] == parts["seen_believed_unseen"] == 0.0
    # nothing moved: everything is placement
    parts = mod.error_breakdown(_belief([("a", "cup", (1.2, 0, 0))]), _belief([("a", "cup", (3, 0, 0))]),
                                true_state, [])
    assert parts["placement"] == pytest.approx(1.8) and parts["total"] == pytest.approx(1.8)


def test_inferred_heading_follows_motion_and_is_kept_while_standing():
    mod = _module()
    t = np.arange(0, 4.0, 0.1)
    # 2 s east at 1 m/s, then 1 s north, then 1 s standing still
    x = np.where(t <= 2.0, t, 2.0)
    y = np.clip(t - 2.0, 0.0, 1.0)
    h = mod.motion_headings(t, np.column_stack([x, y]))
    east = t <= 1.5
    assert np.allclose(h[east], 0.0, atol=1e-9)
    north = (t >= 2.4) & (t <= 2.7)
    assert np.allclose(h[north], np.pi / 2, atol=1e-9)
    standing = t > 3.05
    assert standing.any() and np.allclose(h[standing], h[np.flatnonzero(t <= 3.0)[-1]])
    assert np.allclose(h[standing], np.pi / 2, atol=1e-6)
    # standing first: the first movement's heading; given an initial heading, that one
    t2 = np.arange(0, 2.0, 0.1)
    x2 = np.clip(t2 - 1.0, 0.0, None)
    assert np.allclose(mod.motion_headings(t2, np.column_stack([x2, 0 * x2])), 0.0)
    h2 = mod.motion_headings(t2, np.column_stack([0 * x2, -x2]), initial_heading=1.0)
    assert np.allclose(h2[t2 < 0.95], 1.0) and np.allclose(h2[t2 > 1.15], -np.pi / 2)


def test_positions_trajectory_adds_the_head_sigma():
    mod = _module()
    from tmm_prob.human.trajectory import TrajectoryParams

    t = np.arange(0, 2.0, 0.1)
    eyes = np.column_stack([t, 0 * t, np.full_like(t, 1.6)])
    traj = mod.positions_trajectory(t, eyes, np.zeros_like(t), 0.45, 1.5)
    assert traj.mode == "positions" and traj.mode != "ground_truth"
    assert np.allclose(traj.times, t[(t > 0.45) & (t <= 1.5)])
    assert np.allclose(traj.heading_sigma, TrajectoryParams().path_heading_sigma_rad)
    assert traj.dwell_s[0] == pytest.approx(traj.times[0] - 0.45)
    assert mod.positions_trajectory(t, eyes, np.zeros_like(t), 5.0, 6.0) is None


@pytest.mark.slow
def test_true_head_sighting_keeps_all_but_the_gaze():
    mod = _module()
    from tmm_prob.observation import PersonSighting

    s = PersonSighting(2.0, np.array([1.0, 2.0, 1.0]), np.eye(3) * 0.01, np.array([1.0, 0.0, 0.0]), 0.3)
    yaw = 0.7
    T = np.eye(4)
    T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    T[:3, :3] = T[:3, :3] @ np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # optical axes: z forward
    h = mod.with_true_head(s, T, 0.1)
    assert np.allclose(h.gaze, [np.cos(yaw), np.sin(yaw), 0.0]) and h.gaze_sigma_rad == 0.1
    assert h.t == s.t and np.array_equal(h.position, s.position) and np.array_equal(h.position_cov, s.position_cov)
    assert np.array_equal(s.gaze, [1.0, 0.0, 0.0])  # the original is unchanged


def test_torso_trajectory_has_its_own_mode_and_sigma():
    mod = _module()
    t = np.arange(0, 1.0, 0.1)
    eyes = np.column_stack([t, 0 * t, np.full_like(t, 1.6)])
    traj = mod.positions_trajectory(t, eyes, np.full_like(t, 0.3), -np.inf, 1.0, mod.TORSO_SIGMA_RAD, mode="torso")
    assert traj.mode == "torso" and np.allclose(traj.heading_sigma, mod.TORSO_SIGMA_RAD)
    assert np.allclose(traj.headings, 0.3)


def test_quick_run_writes_every_mode(tmp_path, capsys):
    pytest.importorskip("gtsam")
    pytest.importorskip("open3d")
    mod = _module()
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert set(doc["summary"]) == set(mod.MODES) == {"astar", "astar_head", "positions", "torso", "ground_truth",
                                                      "none"}
    for mode, by_pipe in doc["summary"].items():
        assert set(by_pipe) == {"prob", "det"}
        for s in by_pipe.values():
            assert s["total"] == pytest.approx(sum(s[k] for k in mod.PARTS), abs=1e-9)
    (episode,) = [json.loads(f.read_text()) for f in (tmp_path / "rows").glob("*.json")]
    for r in episode["rows"]:
        assert r["smcc_check"] == pytest.approx(r["total"], abs=1e-9)
    assert "| mode | pipeline |" in capsys.readouterr().out

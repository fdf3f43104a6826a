"""Scenario invariants, determinism and the person's ground-truth belief."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tmm_prob.errors import FormatError, InputTypeError, ValidationError
from tmm_prob.metrics import smcc_per_object
from tmm_prob.sim import PERSON_ID, SCENARIOS, SimParams, iter_episode, object_models, simulate
from tmm_prob.world.geometry import CameraIntrinsics


def _resting_surface(hh, cls, pos, tol=1e-6):
    """The surface the object of ``cls`` with centre ``pos`` rests on, or None."""
    size = np.asarray(object_models()[cls]["size_m"])
    for s in hh.surfaces:
        if cls not in s.allowed or abs(pos[2] - (s.height_m + size[2] / 2)) > tol:
            continue
        local = s.to_local(pos[None, :2])[0]
        if np.all(np.abs(local) <= s.half_extents + tol):
            return s
    return None


def _check_resting(episode, state, skip=()):
    hh = episode.household
    walls = hh.occupancy_grid(0.05, furniture=False)
    for o in state.objects():
        if o.id in skip:
            continue
        assert _resting_surface(hh, o.cls, o.mean) is not None, f"{o.id} at {o.mean} rests on no surface"
        assert not walls.is_blocked(o.mean)[()], f"{o.id} is inside a wall"


def test_parents_are_out_set_up(pao_episode):
    ep = pao_episode
    assert ep.config["scenario"] == "ParentsAreOut" and ep.config["duration_s"] == 60.0
    assert len(ep.steps) == 300 and ep.steps[1].t == pytest.approx(0.2)
    assert len(ep.tidy_state) >= 60
    _check_resting(ep, ep.tidy_state)
    _check_resting(ep, ep.initial_robot_belief)
    # at least 70 % moved, each to a surface of another piece of furniture
    assert ep.moved_fraction() >= 0.7
    setup = [e for e in ep.events if e.by == "setup"]
    assert len(setup) >= 0.7 * len(ep.tidy_state)
    for e in setup:
        assert e.from_surface.split("/")[0] != e.to_surface.split("/")[0]
        assert e.t == 0.0
    # beliefs: the robot starts from the (shuffled) truth, the person from the tidy state
    ids = ep.object_ids
    assert np.array_equal(ep.initial_robot_belief.positions(ids), ep.steps[0].true_state.positions(ids))
    assert np.array_equal(ep.initial_person_belief.positions(ids), ep.tidy_state.positions(ids))
    # nothing moves during the walk-through
    assert all(s.true_state is ep.steps[0].true_state for s in ep.steps)


def test_walkthrough_visits_every_room_and_robot_trails(pao_episode):
    ep = pao_episode
    rooms = {ep.household.room_of([s.person_pose.x, s.person_pose.y]) for s in ep.steps}
    assert rooms == {r.name for r in ep.household.rooms}
    d = np.array([math.hypot(s.person_pose.x - s.robot_pose.x, s.person_pose.y - s.robot_pose.y) for s in ep.steps])
    assert 1.0 <= np.median(d) <= 3.0
    assert d.min() > 0.4  # the robot keeps its distance
    # person speed while walking within 0.8-1.4 m/s
    xy = np.array([[s.person_pose.x, s.person_pose.y] for s in ep.steps])
    speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) * ep.config["rate_hz"]
    walking = speed[speed > 0.3]
    assert len(walking) > 50 and np.percentile(walking, 95) <= 1.4 + 1e-6
    # both agents stay on free floor (walls and furniture, robot radius)
    grid = ep.grid
    assert not grid.is_blocked(xy).any()
    rxy = np.array([[s.robot_pose.x, s.robot_pose.y] for s in ep.steps])
    assert not grid.is_blocked(rxy).any()
    # the head turns: head yaw spans a range while walking and looking
    hy = np.array([s.person_pose.head_yaw for s in ep.steps])
    assert hy.max() - hy.min() > 0.6


def test_person_visible_fraction(pao_episode):
    frac = pao_episode.person_visible_fraction()
    assert 0.2 <= frac <= 0.8, frac
    # visibility changes along the way (lost at doorways and corners, regained)
    vis = np.array([s.person_visible_to_robot for s in pao_episode.steps])
    assert np.count_nonzero(np.diff(vis.astype(int))) >= 4


def test_person_ground_truth_belief(pao_episode):
    ep = pao_episode
    ids = ep.object_ids
    seen_ever: set[str] = set()
    for s in ep.steps:
        seen_ever |= s.visible_to_person
        truth = s.true_state
        for oid in s.visible_to_person:
            # Algorithm 1 assigns per class: the true place of a seen object is now held by an object of its class
            cls = truth[oid].cls
            cand = np.array([o.mean for o in s.person_belief.objects() if o.cls == cls])
            # the visible-surface mean lies within the object's box (half diagonal) of its centre
            tol = 0.5 * np.linalg.norm(object_models()[cls]["size_m"]) + 0.03
            assert np.min(np.linalg.norm(cand - truth[oid].mean, axis=1)) < tol
    last = ep.steps[-1].person_belief
    never = [i for i in ids if i not in seen_ever]
    assert len(seen_ever) >= 20 and never
    # classes that were never seen keep the tidy belief
    seen_classes = {ep.tidy_state[i].cls for i in seen_ever}
    for i in never:
        if ep.tidy_state[i].cls not in seen_classes:
            assert np.array_equal(last[i].mean, ep.initial_person_belief[i].mean)
    # the walk-through reduces the person's error
    assert smcc_per_object(last, ep.steps[-1].true_state) < 0.8 * smcc_per_object(ep.initial_person_belief,
                                                                                   ep.steps[-1].true_state)


def test_frames(short_episode):
    ep = short_episode
    s = ep.steps[0]
    for fr, agent in ((s.robot_frame, "robot"), (s.person_frame, "person")):
        assert fr.agent == agent and fr.rgb.shape == (240, 320, 3) and fr.depth.shape == (240, 320)
        assert fr.depth.dtype == np.float32 and fr.instance.dtype == np.int32
        assert fr.instance_labels is ep.instance_labels
        assert (fr.depth > 0).mean() > 0.9  # closed rooms: almost every ray returns
    assert s.robot_frame.pose_cov.shape == (6, 6) and s.person_frame.pose_cov is None
    assert s.robot_frame.person_keypoints.shape == (17, 3)
    labels = ep.instance_labels
    person_value = next(k for k, v in labels.items() if v == (PERSON_ID, "person"))
    assert all(v[1] != "person" for k, v in labels.items() if k != person_value)
    # where the person is visible, the keypoints project onto the person's pixels
    checked = 0
    for s in ep.steps:
        if not s.person_visible_to_robot:
            continue
        fr = s.robot_frame
        T = s.robot_T_world_cam
        pc = (s.person_keypoints - T[:3, 3]) @ T[:3, :3]
        uv, z = fr.camera.project(pc)
        ok = fr.camera.in_image(uv)
        rows, cols = uv[ok, 1].astype(int), uv[ok, 0].astype(int)
        assert np.mean(fr.instance[rows, cols] == person_value) > 0.6
        checked += 1
    assert checked > 0
    # the localised pose is near the true one (2 cm, 0.01 rad noise)
    for s in ep.steps:
        assert np.linalg.norm(s.robot_frame.T_world_cam[:3, 3] - s.robot_T_world_cam[:3, 3]) < 0.15


def test_same_seed_same_episode():
    a = simulate("CleanUp", seed=11, duration_s=2.0, rate_hz=5.0)
    b = simulate("CleanUp", seed=11, duration_s=2.0, rate_hz=5.0)
    c = simulate("CleanUp", seed=12, duration_s=2.0, rate_hz=5.0)
    ids = a.object_ids
    assert np.array_equal(a.tidy_state.positions(ids), b.tidy_state.positions(ids))
    assert not np.array_equal(a.tidy_state.positions(ids), c.tidy_state.positions(ids))
    for sa, sb in zip(a.steps, b.steps, strict=True):
        assert sa.person_pose == sb.person_pose and sa.robot_pose == sb.robot_pose
        assert np.array_equal(sa.robot_frame.rgb, sb.robot_frame.rgb)
        assert np.array_equal(sa.robot_frame.depth, sb.robot_frame.depth)
        assert np.array_equal(sa.person_frame.instance, sb.person_frame.instance)
        assert np.array_equal(sa.robot_frame.T_world_cam, sb.robot_frame.T_world_cam)
        assert np.array_equal(sa.person_belief.positions(ids), sb.person_belief.positions(ids))
        assert sa.visible_to_person == sb.visible_to_person


def test_static_walkthrough():
    ep = simulate("StaticWalkthrough", seed=4, household="loft", duration_s=8.0, rate_hz=5.0, render=False)
    ids = ep.object_ids
    assert ep.events == [] and ep.moved_fraction() == 0.0
    for s in (ep.steps[0], ep.steps[-1]):
        assert np.array_equal(s.true_state.positions(ids), ep.tidy_state.positions(ids))
    assert np.array_equal(ep.initial_person_belief.positions(ids), ep.tidy_state.positions(ids))
    assert ep.steps[0].robot_frame is None and ep.steps[0].person_frame is None
    # the person's belief stays within the perception error of the truth (the error floor)
    assert smcc_per_object(ep.steps[-1].person_belief, ep.steps[-1].true_state) < 0.05


def test_clean_up_keeps_relocating():
    stream = iter_episode("CleanUp", seed=1, household="bungalow", duration_s=60.0, rate_hz=5.0, render=False,
                          camera=CameraIntrinsics.from_fov(160, 120, 60.0), params=SimParams(robot_task_every_s=20.0))
    last = None
    carried_seen = 0
    for s in stream:
        last = s
        carried_seen += bool(s.carried)
        for oid, who in s.carried.items():  # a carried object is at its carrier's hand, off every surface
            assert who in ("person", "robot")
            assert _resting_surface(stream.household, s.true_state[oid].cls, s.true_state[oid].mean) is None
    by = {e.by for e in stream.events}
    assert "person" in by and "robot" in by
    assert len(stream.events) >= 4 and carried_seen > 0
    for e in stream.events:
        assert 0 <= e.t_pick <= e.t <= 60.0
        assert e.to_surface in stream.household.surface_by_id
    ep_like = type("E", (), {"household": stream.household})()
    _check_resting(ep_like, last.true_state, skip=set(last.carried))


def test_bad_arguments():
    with pytest.raises(ValidationError, match="unknown scenario 'Picnic'"):
        simulate("Picnic", seed=0)
    with pytest.raises(ValidationError, match="duration_s must be a positive"):
        simulate("ParentsAreOut", seed=0, duration_s=-1.0)
    with pytest.raises(ValidationError, match="seed must be a non-negative integer"):
        simulate("ParentsAreOut", seed=-3)
    with pytest.raises(ValidationError, match="rate_hz"):
        simulate("ParentsAreOut", seed=0, rate_hz=0.0)
    with pytest.raises(FormatError, match="unknown household 'castle'"):
        simulate("ParentsAreOut", seed=0, household="castle")
    with pytest.raises(InputTypeError, match="camera must be a CameraIntrinsics"):
        simulate("ParentsAreOut", seed=0, camera=(320, 240))
    assert SCENARIOS == ("ParentsAreOut", "StaticWalkthrough", "CleanUp")

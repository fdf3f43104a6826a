"""Path hypotheses inside the space-time prism, the robot's negative evidence about the person, and their
integration with the gaze hypotheses of the human-belief inference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tmm_prob.belief import BeliefState, ObjectBelief
from tmm_prob.errors import InputTypeError, ValidationError
from tmm_prob.estimators.base import UpdateResult
from tmm_prob.human.inference import HumanBeliefInference, HumanInferenceParams
from tmm_prob.human.prism import (
    Places,
    PrismParams,
    RobotViewMemory,
    WhereaboutsModel,
    assign_branches,
    merge_branches,
    select_branches,
)
from tmm_prob.human.trajectory import PathPlanner, trajectory_between
from tmm_prob.human.visibility import VisibilityParams
from tmm_prob.observation import SensorView
from tmm_prob.world.geometry import CameraIntrinsics, camera_pose

from .conftest import sighting

CAM = CameraIntrinsics(277.128, 277.128, 160.0, 120.0, 320, 240)  # 60° wide
# a place in room B (x > 4 m) where a person stands to look at a shelf in its north-east corner
PLACE = Places(np.array([[6.5, 3.0]]), np.array([[7.3, 3.6, 1.0]]))
FAR = Places(np.array([[7.6, 0.4]]), np.array([[7.8, 0.2, 1.0]]))


@pytest.fixture(scope="module")
def planner(flat):
    return PathPlanner(flat)


def _gap(dt: float):
    """The person seen at (1.0, 2.0) in room A and again at (1.5, 2.0) ``dt`` seconds later, looking west (room B,
    east of the wall at x = 4 m, is behind them)."""
    return sighting(0.0, (1.0, 2.0), yaw=np.pi), sighting(dt, (1.5, 2.0), yaw=np.pi)


def _views_of(xy, t0: float, t1: float, rate_hz: float = 10.0) -> RobotViewMemory:
    """A robot camera that stares at ``xy`` from 1.5 m west of it, at 1.2 m height, through the gap."""
    mem = RobotViewMemory()
    eye = np.array([xy[0] - 1.5, xy[1], 1.2])
    for t in np.arange(t0, t1, 1.0 / rate_hz):
        mem.add(float(t), SensorView(CAM, camera_pose(eye, 0.0), None, None, 6.0))
    return mem


def test_a_gap_without_spare_time_is_the_shortest_path(planner):
    start, end = _gap(0.6)
    path = planner.plan(start.position, end.position)
    hyp = WhereaboutsModel(planner, places=PLACE).hypotheses(path, start, end, None, np.random.default_rng(0))
    assert len(hyp.trajectories) == 1 and hyp.slack_s < PrismParams().min_slack_s
    direct = trajectory_between(path, start, end)
    np.testing.assert_allclose(hyp.trajectories[0].eyes, direct.eyes)
    np.testing.assert_allclose(hyp.weights, [1.0])


def test_a_gap_with_spare_time_adds_a_stop_at_each_reachable_place(planner):
    start, end = _gap(16.0)
    path = planner.plan(start.position, end.position)
    model = WhereaboutsModel(planner, places=Places(np.vstack([PLACE.xy, FAR.xy]), np.vstack([PLACE.look_at,
                                                                                             FAR.look_at])))
    hyp = model.hypotheses(path, start, end, None, np.random.default_rng(0))
    assert len(hyp.trajectories) == 3
    assert np.isclose(hyp.weights.sum(), 1.0) and np.all(hyp.weights > 0)
    for tr in hyp.trajectories:  # common sample times, all end at the second sighting
        np.testing.assert_array_equal(tr.times, hyp.trajectories[0].times)
        np.testing.assert_allclose(tr.eyes[-1, :2], path.points[-1], atol=1e-9)
    stop = hyp.trajectories[1]
    at_place = np.linalg.norm(stop.eyes[:, :2] - PLACE.xy[0], axis=1) < 0.15
    # the time the walk (at walking speed) leaves is spent standing at the place, facing the shelf
    stand = (16.0 - stop.length_m / PrismParams().walk_speed_m_s) / 16.0
    assert stand > 0.2 and abs(at_place.mean() - stand) < 0.08
    standing = stop.speed_m_s == 0.0
    assert np.all(at_place[standing])
    facing = np.arctan2(PLACE.look_at[0, 1] - stop.eyes[standing, 1], PLACE.look_at[0, 0] - stop.eyes[standing, 0])
    np.testing.assert_allclose(np.cos(stop.headings[standing] - facing), 1.0, atol=1e-6)
    # the nearer detour is the more probable a priori
    assert hyp.prior[1] > hyp.prior[2]


def test_places_outside_the_prism_are_not_hypotheses(planner):
    start, end = _gap(3.0)  # 1.5 m/s x 3 s cannot reach room B's far corner and come back
    path = planner.plan(start.position, end.position)
    hyp = WhereaboutsModel(planner, places=FAR).hypotheses(path, start, end, None, np.random.default_rng(0))
    assert len(hyp.trajectories) == 1


def test_without_places_the_prism_is_sampled_reproducibly(planner):
    start, end = _gap(16.0)
    path = planner.plan(start.position, end.position)
    model = WhereaboutsModel(planner, PrismParams(max_places=6))
    a = model.hypotheses(path, start, end, None, np.random.default_rng(3))
    b = model.hypotheses(path, start, end, None, np.random.default_rng(3))
    assert len(a.trajectories) == 7
    for ta, tb in zip(a.trajectories, b.trajectories):
        np.testing.assert_array_equal(ta.eyes, tb.eyes)
    # every sampled stop is within the time budget
    for tr in a.trajectories[1:]:
        assert tr.length_m <= PrismParams().max_speed_m_s * 16.0 + 1e-9


def test_the_robot_looking_at_a_place_and_seeing_nobody_there_rules_it_out(planner):
    start, end = _gap(16.0)
    path = planner.plan(start.position, end.position)
    model = WhereaboutsModel(planner, places=PLACE)
    blind = model.hypotheses(path, start, end, None, np.random.default_rng(0))
    watched = model.hypotheses(path, start, end, _views_of(PLACE.xy[0], 0.0, 16.0), np.random.default_rng(0))
    assert watched.seen_s[1] > 3.0 and watched.seen_s[0] == 0.0
    assert watched.weights[1] < 1e-3 < blind.weights[1]
    # a view blocked by a wall right in front of the camera sees nothing (depth image closer than the person)
    mem = RobotViewMemory(depth_stride=4)
    eye = np.array([PLACE.xy[0][0] - 1.5, PLACE.xy[0][1], 1.2])
    for t in np.arange(0.0, 16.0, 0.1):
        mem.add(float(t), SensorView(CAM, camera_pose(eye, 0.0), None, np.full((240, 320), 0.5), 6.0))
    occluded = model.hypotheses(path, start, end, mem, np.random.default_rng(0))
    assert occluded.seen_s[1] == 0.0


def test_view_memory_is_bounded_and_refuses_bad_input():
    mem = RobotViewMemory(horizon_s=5.0)
    for t in np.arange(0.0, 20.0, 0.1):
        mem.add(float(t), SensorView(CAM, camera_pose(np.zeros(3), 0.0)))
    assert len(mem) <= 52
    mem.add(float("nan"), SensorView(CAM, camera_pose(np.zeros(3), 0.0)))  # skipped, not stored
    assert len(mem) <= 52
    with pytest.raises(InputTypeError, match="sensor"):
        mem.add(1.0, "camera")
    with pytest.raises(ValidationError, match="horizon_s"):
        RobotViewMemory(horizon_s=0.0)


def test_branch_selection_and_assignment():
    rng = np.random.default_rng(0)
    index, share = select_branches(np.array([0.5, 0.0, 0.3, 0.2]), 8, rng)
    assert 1 not in index and np.isclose(share.sum(), 1.0)
    np.testing.assert_allclose(share * 8, np.round(share * 8))
    follow = assign_branches(share, 64, 8)
    counts = np.bincount(follow, minlength=len(share))
    np.testing.assert_allclose(counts / 64, share)
    np.testing.assert_array_equal(follow[:32], follow[32:])  # antithetic pairs follow one path


def test_merged_branches_interleave_in_time_order(planner):
    start, end = _gap(16.0)
    path = planner.plan(start.position, end.position)
    hyp = WhereaboutsModel(planner, places=PLACE).hypotheses(path, start, end, None, np.random.default_rng(0))
    merged = merge_branches(hyp.trajectories, hyp.weights)
    n = len(hyp.trajectories[0])
    assert len(merged) == 2 * n and np.all(np.diff(merged.times) >= 0)
    np.testing.assert_array_equal(merged.branch, np.tile([0, 1], n))
    np.testing.assert_allclose(merged.eyes[1::2], hyp.trajectories[1].eyes)


def test_params_are_validated():
    with pytest.raises(ValidationError, match="walk_speed_m_s"):
        PrismParams(walk_speed_m_s=2.0, max_speed_m_s=1.5)
    with pytest.raises(ValidationError, match="n_paths"):
        PrismParams(n_paths=0)
    with pytest.raises(ValidationError, match="detect_prob"):
        PrismParams(detect_prob=1.5)
    with pytest.raises(ValidationError, match="xy and look_at"):
        Places(np.zeros((2, 2)), np.zeros((1, 3)))
    with pytest.raises(InputTypeError, match="prism"):
        HumanInferenceParams(prism="yes")


# ------------------------------------------------------------------ in the inference
def _pipeline(flat, prism, places, views_of=None, seed: int = 0):
    """The person is seen in room A at t = 0 and t = 16 s; a book moved onto the shelf of PLACE in room B."""
    tidy = BeliefState([ObjectBelief("book_0", "book", (1.0, 0.5, 0.9), np.eye(3) * 0.05**2)], t=0.0)
    now = BeliefState([ObjectBelief("book_0", "book", tuple(PLACE.look_at[0]), np.eye(3) * 0.03**2)], t=0.0)
    from tmm_prob.estimators.factor_graph import FactorGraphEstimator

    robot = FactorGraphEstimator()
    robot.initialize(now)
    params = HumanInferenceParams(visibility=VisibilityParams(fov_deg=60.0), prism=prism, seed=seed)
    inf = HumanBeliefInference(robot, flat, params, places=places)
    inf.initialize(tidy)
    start, end = _gap(16.0)
    inf.on_sighting(start)
    if views_of is not None:
        for t in np.arange(0.1, 16.0, 0.1):
            eye = np.array([views_of[0] - 1.5, views_of[1], 1.2])
            inf.observe_robot(UpdateResult(float(t)), SensorView(CAM, camera_pose(eye, 0.0), None, None, 6.0))
    inf.on_sighting(end)
    return inf


def test_p_seen_integrates_over_the_paths_the_person_may_have_taken(flat):
    pytest.importorskip("gtsam")
    shortest = _pipeline(flat, None, PLACE).p_seen()["book_0"]
    wide = PrismParams(detour_scale_m=50.0)  # a prior that does not mind the 11 m detour
    prism = _pipeline(flat, wide, PLACE)
    p = prism.p_seen()["book_0"]
    assert shortest < 0.05  # the shortest path never enters room B
    assert 0.2 < p < 0.95  # a stop at the shelf is one of the hypotheses, not a certainty
    assert prism.stats["prism_gaps"] == 1
    # the robot watched the shelf's stand point through the gap and saw nobody: the stop is ruled out
    watched = _pipeline(flat, wide, PLACE, views_of=PLACE.xy[0]).p_seen()["book_0"]
    assert watched < 0.05
    # seeded: the same seed gives the same belief
    assert _pipeline(flat, wide, PLACE).p_seen()["book_0"] == p


def test_observe_robot_refuses_a_bad_sensor(flat):
    pytest.importorskip("gtsam")
    inf = _pipeline(flat, PrismParams(), PLACE)
    with pytest.raises(InputTypeError, match="sensor"):
        inf.observe_robot(UpdateResult(1.0), sensor="camera")


def test_same_class_neighbours_are_seen_together(flat):
    """Two mugs side by side moved together; a view that takes in one takes in both (regression: the one
    seen took its neighbour's believed place and the person's belief lost a mug)."""
    pytest.importorskip("gtsam")
    from tmm_prob.estimators.factor_graph import FactorGraphEstimator

    tidy = BeliefState([ObjectBelief("mug_0", "mug", (1.0, 0.5, 0.9)), ObjectBelief("mug_1", "mug", (1.2, 0.5, 0.9)),
                        ObjectBelief("mug_2", "mug", (7.5, 0.5, 0.9))], t=0.0)
    now = BeliefState([ObjectBelief("mug_0", "mug", (3.0, 2.0, 0.9), np.eye(3) * 0.03**2),
                       ObjectBelief("mug_1", "mug", (3.0, 2.2, 0.9), np.eye(3) * 0.03**2),
                       ObjectBelief("mug_2", "mug", (7.5, 0.5, 0.9), np.eye(3) * 0.03**2)], t=0.0)
    results = {}
    for r in (0.0, 0.3):
        robot = FactorGraphEstimator()
        robot.initialize(now)
        params = HumanInferenceParams(visibility=VisibilityParams(fov_deg=60.0), covisible_m=r, prism=None)
        inf = HumanBeliefInference(robot, flat, params)
        inf.initialize(tidy)
        # the person at (1.5, 2.0) looks at mug_0 at 1.5 m; mug_1, 0.2 m to its left, sits just outside the
        # sharp 60° view (bearing 7.6° beyond mug_0's, the gaze turned 24° to the right of mug_0)
        yaw = -np.deg2rad(24.0)
        for k in range(3):
            inf.on_sighting(sighting(0.1 * k, (1.5, 2.0), yaw=yaw, gaze_sigma=0.01))
        results[r] = inf
    ps0, ps1 = results[0.0].p_seen(), results[0.3].p_seen()
    assert ps0["mug_0"] > 0.5 and ps0["mug_1"] < 0.5  # without: one seen, its neighbour missed
    assert ps1["mug_1"] >= ps1["mug_0"] - 1e-9 > 0.5  # seen together
    # the person now believes two mugs at the new place (any slot) and the unmoved one where it was
    b = results[0.3].point_belief()
    places = np.sort(np.round(b.positions()[:, :2], 1), axis=0)
    assert np.sum(np.linalg.norm(b.positions()[:, :2] - [3.0, 2.1], axis=1) < 0.3) == 2
    assert np.min(np.linalg.norm(b.positions()[:, :2] - [7.5, 0.5], axis=1)) < 0.05, places
    # a neighbour of another class, or farther than covisible_m, is not pulled in
    assert dataclasses.replace(HumanInferenceParams(), covisible_m=0.0).covisible_m == 0.0


def test_the_direction_the_person_walked_off_in_favours_the_paths_that_set_off_that_way(planner):
    start, end = _gap(16.0)
    path = planner.plan(start.position, end.position)
    west = Places(np.array([[0.4, 3.4]]), np.array([[0.2, 3.8, 1.0]]))
    places = Places(np.vstack([PLACE.xy, west.xy]), np.vstack([PLACE.look_at, west.look_at]))
    model = WhereaboutsModel(planner, places=places)
    rng = np.random.default_rng
    still = model.hypotheses(path, start, end, None, rng(0))
    east_bound = model.hypotheses(path, start, end, None, rng(0), departure_velocity=np.array([1.0, 0.0]))
    west_bound = model.hypotheses(path, start, end, None, rng(0), departure_velocity=np.array([-0.7, 0.7]))
    slow = model.hypotheses(path, start, end, None, rng(0), departure_velocity=np.array([0.1, 0.0]))
    # which hypothesis stops where (they come nearest first)
    e = 1 + int(np.argmin([np.min(np.linalg.norm(tr.eyes[:, :2] - PLACE.xy[0], axis=1))
                           for tr in still.trajectories[1:]]))
    w = 3 - e
    odds = [h.weights[e] / h.weights[w] for h in (still, east_bound, west_bound, slow)]
    assert odds[1] > 3 * odds[0] and odds[2] < odds[0] / 3
    assert odds[3] == pytest.approx(odds[0])  # too slow to say where they were heading

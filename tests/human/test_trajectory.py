"""Path inference between sightings: optimal grid paths, snapping, fallback, time parameterisation."""

from __future__ import annotations

import numpy as np
import pytest

from tmm_prob.errors import InputTypeError, ValidationError
from tmm_prob.human.trajectory import (
    FreeSpace,
    PathPlanner,
    TrajectoryParams,
    trajectory_at_sighting,
    trajectory_between,
    trajectory_from_poses,
)
from tmm_prob.world.occupancy import OccupancyGrid
from tmm_prob.world.planning import shortest_path

from .conftest import sighting


@pytest.fixture(scope="module")
def planners(flat):
    return PathPlanner(flat, 0.2, search_cell_m=0.1), PathPlanner(flat, 0.2, search_cell_m=None)


def _all_free(grid: OccupancyGrid, pts: np.ndarray) -> bool:
    cum = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    s = np.linspace(0, cum[-1], max(2, int(cum[-1] / (grid.resolution / 2))))
    dense = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=1)
    return not grid.is_blocked(dense).any()


def test_path_goes_through_the_door_and_is_near_optimal(planners, flat):
    coarse, exact = planners
    a, b = (1.0, 0.5), (7.0, 3.5)
    pc, pe = coarse.plan(a, b), exact.plan(a, b)
    assert pc.reachable and pe.reachable
    assert coarse.stats["coarse"] == 1 and exact.stats["fine"] == 1
    # the exact planner matches world.planning.shortest_path on the same inflated grid
    ref = shortest_path(flat.inflate(0.2), a, b)
    assert pe.length == pytest.approx(ref.length, rel=1e-9)
    # near-optimal: within 3 % of the exact optimum, never shorter than it
    assert pe.length - 1e-9 <= pc.length <= 1.03 * pe.length
    for p in (pc, pe):
        np.testing.assert_allclose(p.points[0], a)
        np.testing.assert_allclose(p.points[-1], b)
        assert _all_free(coarse.inflated, p.points)
        # it crosses x = 4 m inside the door
        k = np.argmin(np.abs(p.points[:, 0] - 4.0))
        assert 1.5 < p.points[k, 1] < 2.5


def test_unreachable_goal_gives_a_flagged_straight_line():
    occ = np.zeros((40, 80), dtype=bool)
    occ[:, 38:42] = True  # a wall without a door
    grid = OccupancyGrid(occ, 0.05)
    planner = PathPlanner(grid, 0.0)
    path = planner.plan((0.5, 1.0), (3.5, 1.0))
    assert not path.reachable
    assert len(path.points) == 2
    assert planner.stats["unreachable"] == 1 and planner.stats["fine_fallback"] == 1


def test_start_in_a_wall_is_snapped(planners):
    coarse, _ = planners
    path = coarse.plan((4.0, 0.6), (6.0, 2.0))
    assert path.reachable and path.snapped_start and not path.snapped_goal
    assert not coarse.inflated.is_blocked(path.points[0])


def test_narrow_passage_closed_by_pooling_falls_back_to_the_fine_search():
    occ = np.zeros((40, 80), dtype=bool)
    occ[:, 39:42] = True
    occ[20:21, 39:42] = False  # a one-cell gap, misaligned with the 2 x 2 pooling
    grid = OccupancyGrid(occ, 0.05)
    planner = PathPlanner(grid, 0.0, search_cell_m=0.1)
    assert planner.factor == 2
    path = planner.plan((0.5, 0.3), (3.5, 1.7))
    assert path.reachable
    assert planner.stats["fine_fallback"] == 1 and planner.stats["fine"] == 1
    assert _all_free(grid, path.points)


def test_free_space_snap():
    occ = np.ones((10, 10), dtype=bool)
    occ[5, 7] = False
    fs = FreeSpace(OccupancyGrid(occ, 0.1))
    xy, moved = fs.snap(np.array([0.05, 0.05]))
    assert moved
    np.testing.assert_allclose(xy, [0.75, 0.55])
    xy, moved = fs.snap(np.array([0.74, 0.52]))
    assert not moved
    with pytest.raises(InputTypeError):
        FreeSpace("grid")


def test_time_parameterisation(planners):
    coarse, _ = planners
    params = TrajectoryParams(sample_dt_s=0.25, max_spacing_m=0.5)
    s0 = sighting(10.0, (1.0, 0.5), yaw=0.3)
    s1 = sighting(18.0, (7.0, 3.5), yaw=-2.0, gaze_sigma=0.05)
    path = coarse.plan(s0.position, s1.position)
    traj = trajectory_between(path, s0, s1, params)
    n = len(traj)
    assert n == max(int(np.ceil(8.0 / 0.25)), int(np.ceil(path.length / 0.5)))
    assert traj.times[0] > 10.0 and traj.times[-1] == pytest.approx(18.0)
    assert np.all(np.diff(traj.times) > 0)
    assert traj.dwell_s.sum() == pytest.approx(8.0)
    np.testing.assert_allclose(traj.positions[-1], [7.0, 3.5])
    assert traj.headings[-1] == pytest.approx(-2.0)
    assert traj.heading_sigma[-1] == pytest.approx(0.05)
    # constant speed: consecutive samples are (nearly) equally far apart along the path
    step = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1)
    assert step.max() <= path.length / n + 1e-6
    # mid-way the heading follows the direction of travel, with the path uncertainty
    mid = n // 2
    d = traj.positions[mid + 1] - traj.positions[mid - 1]
    assert abs(np.angle(np.exp(1j * (traj.headings[mid] - np.arctan2(d[1], d[0]))))) < 0.8
    assert traj.heading_sigma[mid] == pytest.approx(params.path_heading_sigma_rad)
    np.testing.assert_allclose(traj.eyes[:, 2], 1.6)


def test_standing_still_turns_between_the_two_gazes():
    s0 = sighting(0.0, (2.0, 2.0), yaw=np.pi - 0.1)
    s1 = sighting(2.0, (2.0, 2.0), yaw=-np.pi + 0.1)
    planner = PathPlanner(OccupancyGrid(np.zeros((40, 40), dtype=bool), 0.1), 0.2)
    traj = trajectory_between(planner.plan(s0.position, s1.position), s0, s1)
    # the shorter arc goes through ±π, not through 0
    assert np.all(np.abs(traj.headings) > np.pi - 0.15)
    assert traj.length_m == 0.0


def test_trajectory_between_rejects_reversed_times(planners):
    coarse, _ = planners
    s0, s1 = sighting(2.0, (1, 1)), sighting(1.0, (2, 1))
    with pytest.raises(ValidationError, match="end.t"):
        trajectory_between(coarse.plan(s0.position, s1.position), s0, s1)


def test_pose_and_sighting_trajectories():
    traj = trajectory_from_poses([0.0, 0.1, 0.3], [[0, 0, 1.6], [0.1, 0, 1.6], [0.2, 0, 1.6]], [0, 0, 0])
    assert traj.mode == "ground_truth"
    np.testing.assert_allclose(traj.dwell_s, [0.15, 0.1, 0.2])
    traj = trajectory_from_poses([1.0, 2.0], [[0, 0], [1, 0]], [0, 0], t_start=0.5)
    np.testing.assert_allclose(traj.dwell_s, [0.5, 1.0])
    with pytest.raises(ValidationError, match="non-decreasing"):
        trajectory_from_poses([1.0, 0.0], [[0, 0], [1, 0]], [0, 0])
    with pytest.raises(ValidationError, match="eyes"):
        trajectory_from_poses([0.0, 1.0], [[0, 0, 0, 0], [1, 0, 0, 0]], [0, 0])
    one = trajectory_at_sighting(sighting(3.0, (1, 2), yaw=1.0, head_z=None), dwell_s=0.5)
    assert one.mode == "none" and len(one) == 1
    np.testing.assert_allclose(one.eyes[0], [1, 2, TrajectoryParams().eye_height_m])


@pytest.mark.parametrize("kwargs, match", [({"sample_dt_s": 0}, "sample_dt_s"), ({"max_samples": 0}, "max_samples"),
                                           ({"search_cell_m": -1.0}, "search_cell_m")])
def test_params_are_validated(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        TrajectoryParams(**kwargs)

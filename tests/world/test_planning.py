import numpy as np
import pytest

from tmm_prob.world.occupancy import OccupancyGrid
from tmm_prob.world.planning import shortest_path, snap_to_free


def octile(a, b, res):
    d = np.abs(np.asarray(a) - np.asarray(b)) / res
    return (max(d) + (np.sqrt(2) - 1) * min(d)) * res


def test_empty_grid_path_is_octile_optimal():
    g = OccupancyGrid(np.zeros((100, 100), bool), 0.05)
    a, b = g.cell_to_world([5, 10]), g.cell_to_world([80, 40])
    p = shortest_path(g, a, b)
    assert p.reachable
    assert p.length == pytest.approx(octile(a, b, 0.05), rel=1e-9)


def test_path_goes_through_the_doorway():
    occ = np.zeros((60, 60), bool)
    occ[:, 30] = True
    occ[50:55, 30] = False
    g = OccupancyGrid(occ, 0.1)
    p = shortest_path(g, [0.5, 0.5], [5.5, 0.5])
    assert p.reachable
    assert not g.is_blocked(p.points).any()
    assert p.points[:, 1].max() > 5.0  # detoured to the doorway at y = 5.0 .. 5.5
    # every step is a neighbour move
    steps = np.abs(np.diff(g.world_to_cell(p.points[1:-1]), axis=0))
    assert steps.max() <= 1


def test_unreachable_goal_is_a_flagged_straight_line():
    occ = np.zeros((40, 40), bool)
    occ[:, 20] = True
    g = OccupancyGrid(occ, 0.1)
    p = shortest_path(g, [0.5, 0.5], [3.5, 0.5])
    assert not p.reachable
    np.testing.assert_allclose(p.points, [[0.5, 0.5], [3.5, 0.5]])


def test_start_in_wall_is_snapped():
    occ = np.zeros((40, 40), bool)
    occ[:, 20] = True
    g = OccupancyGrid(occ, 0.1)
    xy, moved = snap_to_free(g, [2.04, 1.0])
    assert moved and not g.is_blocked(xy[None])[0]
    assert abs(xy[0] - 2.04) < 0.15
    p = shortest_path(g, [2.04, 1.0], [0.5, 1.0])
    assert p.reachable and p.snapped_start and not p.snapped_goal

"""Factories for the human-inference tests: a small two-room flat on a 5 cm grid."""

from __future__ import annotations

import numpy as np
import pytest

from tmm_prob.observation import PersonSighting
from tmm_prob.world.occupancy import OccupancyGrid


def two_rooms(resolution: float = 0.05) -> OccupancyGrid:
    """8 m x 4 m: outer walls, a wall at x = 4 m with a 1 m door at y in [1.5, 2.5] m.

    Walls are 0.1 m thick; the grid's origin is (0, 0).
    """
    n_x, n_y = int(round(8.0 / resolution)), int(round(4.0 / resolution))
    t = int(round(0.1 / resolution))
    occ = np.zeros((n_y, n_x), dtype=bool)
    occ[:t] = occ[-t:] = True
    occ[:, :t] = occ[:, -t:] = True
    x = int(round(4.0 / resolution))
    occ[:, x - t // 2 : x + t - t // 2] = True
    occ[int(round(1.5 / resolution)) : int(round(2.5 / resolution)), x - t // 2 : x + t - t // 2] = False
    return OccupancyGrid(occ, resolution)


def sighting(t: float, xy, yaw: float = 0.0, sigma_m: float = 0.05, gaze_sigma: float = 0.1, z: float = 1.0,
             head_z: float | None = 1.6) -> PersonSighting:
    """A sighting at floor position ``xy`` looking along ``yaw``."""
    pos = np.array([xy[0], xy[1], z], dtype=float)
    head = None if head_z is None else np.array([xy[0], xy[1], head_z])
    return PersonSighting(float(t), pos, np.eye(3) * sigma_m**2, np.array([np.cos(yaw), np.sin(yaw), 0.0]),
                          gaze_sigma, None, head)


@pytest.fixture(scope="session")
def flat() -> OccupancyGrid:
    return two_rooms()

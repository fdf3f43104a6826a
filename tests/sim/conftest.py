"""Shared simulator fixtures: one full ParentsAreOut episode (no images kept) and one short rendered one."""

from __future__ import annotations

import pytest

from tmm_prob.sim import simulate
from tmm_prob.world.geometry import CameraIntrinsics


@pytest.fixture(scope="session")
def pao_episode():
    """The full 60 s ParentsAreOut walk-through, frames not kept (poses, states, visibility only).

    At 5 Hz with a 160 x 120 camera of the default 60 degree field of view, to keep the suite fast:
    visibility and the person's belief depend on the field of view, not on the resolution.
    """
    return simulate("ParentsAreOut", seed=2, rate_hz=5.0, render=False, camera=CameraIntrinsics.from_fov(160, 120, 60.0))


@pytest.fixture(scope="session")
def short_episode():
    """4 s of ParentsAreOut at 5 Hz with both agents' frames."""
    return simulate("ParentsAreOut", seed=5, duration_s=4.0, rate_hz=5.0)

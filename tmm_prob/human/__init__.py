"""Human belief inference: what the robot believes the person believes (DESIGN section 5).

``tracking`` (person track, filterpy Kalman filter), ``trajectory`` (optimal
grid paths between sightings, time-parameterised), ``visibility`` (graded
field of view x range x occlusion weights).
"""

from __future__ import annotations

from .tracking import PersonTrack, TrackParams, TrackState, clean_sighting
from .trajectory import (
    FreeSpace,
    PathPlanner,
    Trajectory,
    TrajectoryParams,
    trajectory_at_sighting,
    trajectory_between,
    trajectory_from_poses,
)
from .visibility import VisibilityModel, VisibilityParams, binary_visibility, visibility_weights

__all__ = [
    "PersonTrack",
    "TrackParams",
    "TrackState",
    "clean_sighting",
    "FreeSpace",
    "PathPlanner",
    "Trajectory",
    "TrajectoryParams",
    "trajectory_at_sighting",
    "trajectory_between",
    "trajectory_from_poses",
    "VisibilityModel",
    "VisibilityParams",
    "binary_visibility",
    "visibility_weights",
]

"""Human belief inference: what the robot believes the person believes (DESIGN section 5).

``tracking`` (person track, filterpy Kalman filter), ``trajectory`` (optimal
grid paths between sightings, time-parameterised), ``prism`` (path hypotheses
inside the space-time prism of a gap, weighted by the robot's own views), ``visibility`` (graded
field of view x range x occlusion weights), ``inference`` (the probabilistic
pipeline feeding a second factor graph) and ``deterministic`` (the paper's
baseline on the same inputs).  gtsam is imported only when a
:class:`HumanBeliefInference` is initialised.
"""

from __future__ import annotations

from .deterministic import DeterministicHumanBelief
from .inference import (
    TRAJECTORY_MODES,
    HumanBeliefInference,
    HumanInferenceParams,
    SightingPipeline,
    human_factor_graph_params,
)
from .prism import Places, PrismParams, RobotViewMemory, WhereaboutsModel
from .rendered import RenderedView, RenderedViewParams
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
from .visibility import (
    ViewFactors,
    VisibilityModel,
    VisibilityParams,
    binary_visibility,
    class_ranges_for_camera,
    params_for_camera,
    visibility_weights,
    visible_surface_offset,
)

__all__ = [
    "HumanBeliefInference",
    "HumanInferenceParams",
    "SightingPipeline",
    "TRAJECTORY_MODES",
    "human_factor_graph_params",
    "DeterministicHumanBelief",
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
    "ViewFactors",
    "VisibilityModel",
    "VisibilityParams",
    "binary_visibility",
    "visibility_weights",
    "params_for_camera",
    "class_ranges_for_camera",
    "visible_surface_offset",
    "RenderedView",
    "RenderedViewParams",
    "Places",
    "PrismParams",
    "RobotViewMemory",
    "WhereaboutsModel",
]

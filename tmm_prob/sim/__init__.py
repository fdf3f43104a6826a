"""The household simulator: apartments as data, ray-cast RGB-D + instance rendering, agents, scenarios, episodes.

Public API::

    hh = load_household("default")            # or a path to a household JSON
    grid = hh.occupancy_grid(0.05)             # walls + furniture, map_server conventions
    ep = simulate("ParentsAreOut", seed=0)     # an Episode: frames, poses, true state, the person's belief
    for step in iter_episode("CleanUp", seed=1, duration_s=600):   # streaming, nothing kept
        ...
    save_episode(ep, "out/"); ep2 = load_episode("out/")

Heavy dependencies (open3d, scikit-image) are imported only when rendering or planning.
"""

from .episode import (
    EPISODE_FORMAT_VERSION,
    Episode,
    EpisodeStep,
    EpisodeWriter,
    RelocationEvent,
    load_episode,
    save_episode,
)
from .household import (
    HOUSEHOLD_SCHEMA_VERSION,
    Furniture,
    Household,
    Room,
    Surface,
    builtin_households,
    load_household,
    object_classes,
    object_models,
)
from .person import COCO_KEYPOINTS, PersonBody, PersonPose, person_keypoints
from .agents import RobotPose
from .render import Renderer, RenderParams, RenderResult
from .simulator import DEFAULT_DURATION_S, PERSON_ID, SCENARIOS, EpisodeStream, SimParams, iter_episode, simulate

__all__ = [
    "EPISODE_FORMAT_VERSION",
    "HOUSEHOLD_SCHEMA_VERSION",
    "Episode",
    "EpisodeStep",
    "EpisodeStream",
    "EpisodeWriter",
    "RelocationEvent",
    "load_episode",
    "save_episode",
    "Household",
    "Room",
    "Surface",
    "Furniture",
    "builtin_households",
    "load_household",
    "object_classes",
    "object_models",
    "COCO_KEYPOINTS",
    "PersonBody",
    "PersonPose",
    "person_keypoints",
    "RobotPose",
    "Renderer",
    "RenderParams",
    "RenderResult",
    "SCENARIOS",
    "DEFAULT_DURATION_S",
    "PERSON_ID",
    "SimParams",
    "iter_episode",
    "simulate",
]

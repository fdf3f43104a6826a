"""Perception: frames in, located object observations and person sightings out (DESIGN section 7).

One interface (:class:`Perception`: ``perceive(frame) -> (observations, sightings)``),
back ends behind it:

* :class:`GroundTruthPerception` — the simulator's instance masks and depth,
  still through the mask + depth -> 3-D projection (partial-view error present);
* :class:`NoiseModelPerception` — ground truth plus misses, false positives,
  class confusion, depth and keypoint noise (presets ``clean``, ``paper_like``, ``cluttered``, ``hard``);
* :class:`~tmm_prob.perception.learned.LearnedPerception` — OWLv2 detection, SAM2 masks,
  depth-confirmed people and ViTPose keypoints from real weights (:mod:`tmm_prob.perception.learned`;
  torch and transformers are imported only when its networks are loaded).

Shared building blocks a learned back end reuses (it subclasses
:class:`PerceptionBase` and implements ``_perceive_frame``): :func:`locate_detections`
(its :class:`MaskDetection` s -> observations), :func:`project_mask`
(mask + depth -> robust 3-D centroid with covariance),
:func:`propagate_to_world` (first-order pose-covariance propagation) and
:func:`sighting_from_keypoints` (2-D keypoints + depth -> position and gaze).
Only numpy and scipy are imported (torch and transformers by the learned back end, when it loads its networks).
"""

from __future__ import annotations

from .base import Perception, PerceptionBase, PerceptionStats, screen_frame, valid_depth_mask
from .camera import (
    CameraIntrinsics,
    camera_pose,
    camera_rotation,
    invert_pose,
    make_pose,
    point_pose_jacobian,
    propagate_to_world,
    range_sigma_m,
    transform_points,
)
from .ground_truth import GroundTruthParams, GroundTruthPerception, InstanceRegion, instance_regions
from .learned import LearnedModels, LearnedParams, LearnedPerception, ModelWeightsError
from .noise_model import (
    DEFAULT_CONFUSION_GROUPS,
    PRESETS,
    DetectionRecord,
    NoiseModelParams,
    NoiseModelPerception,
    NoiseReport,
)
from .person import COCO_KEYPOINTS, PersonParams, lift_keypoints, project_keypoints, sighting_from_keypoints, torso_gaze
from .projection import (
    MaskDetection,
    MaskProjection,
    ProjectionParams,
    depth_inliers,
    erode_mask,
    locate_detections,
    observation_from_projection,
    project_mask,
)

__all__ = [
    "Perception",
    "PerceptionBase",
    "PerceptionStats",
    "screen_frame",
    "valid_depth_mask",
    "CameraIntrinsics",
    "camera_pose",
    "camera_rotation",
    "invert_pose",
    "make_pose",
    "transform_points",
    "point_pose_jacobian",
    "propagate_to_world",
    "range_sigma_m",
    "ProjectionParams",
    "MaskProjection",
    "project_mask",
    "observation_from_projection",
    "erode_mask",
    "depth_inliers",
    "MaskDetection",
    "locate_detections",
    "PersonParams",
    "COCO_KEYPOINTS",
    "project_keypoints",
    "lift_keypoints",
    "torso_gaze",
    "sighting_from_keypoints",
    "GroundTruthParams",
    "GroundTruthPerception",
    "InstanceRegion",
    "instance_regions",
    "NoiseModelParams",
    "NoiseModelPerception",
    "NoiseReport",
    "DetectionRecord",
    "DEFAULT_CONFUSION_GROUPS",
    "PRESETS",
    "LearnedPerception",
    "LearnedParams",
    "LearnedModels",
    "ModelWeightsError",
]

"""The learned perception back end: OWLv2 detection, SAM2 masks, depth-confirmed people, ViTPose keypoints.

:class:`LearnedPerception` (DESIGN section 7) loads real weights — Hugging Face model ids in the local
cache, or local folders (:class:`LearnedModels`, e.g. ``model_dir`` with ``owlv2/``, ``sam2/`` and
``vitpose/``) — and turns their masks and keypoints into observations and person sightings through the
same projection and keypoint-lifting functions as the other back ends.  Its decisions (thresholds 0.4
for objects and 0.1 for people, per-class NMS, the 30 % depth confirmation, ...) are
:class:`LearnedParams`.  Missing weights are one :class:`ModelWeightsError` line naming the model and how
to obtain it.

Modules: :mod:`.params` (parameters), :mod:`.boxes` (box geometry, numpy), :mod:`.weights` (finding
weights, devices), :mod:`.networks` (the three networks), :mod:`.backend` (the back end), :mod:`.tiny`
(tiny random models for tests and benchmarks).  Importing this package imports neither torch nor
transformers; they are imported when a network is loaded.
"""

from __future__ import annotations

from .backend import BoxDetection, LearnedPerception, LearnedReport, person_sighting
from .boxes import box_iou, confirm_people, depth_to_rgb, nms, nms_per_class, select_class_detections
from .params import (
    DEFAULT_DETECTOR_MODEL,
    DEFAULT_POSE_MODEL,
    DEFAULT_SEGMENTER_MODEL,
    DEVICES,
    MODEL_FOLDERS,
    LearnedModels,
    LearnedParams,
    catalogue_classes,
)
from .weights import ModelSource, ModelWeightsError, resolve_model, resolve_models, select_device

__all__ = [
    "LearnedPerception",
    "LearnedParams",
    "LearnedModels",
    "LearnedReport",
    "BoxDetection",
    "ModelWeightsError",
    "ModelSource",
    "resolve_model",
    "resolve_models",
    "select_device",
    "person_sighting",
    "box_iou",
    "nms",
    "nms_per_class",
    "select_class_detections",
    "confirm_people",
    "depth_to_rgb",
    "catalogue_classes",
    "DEFAULT_DETECTOR_MODEL",
    "DEFAULT_SEGMENTER_MODEL",
    "DEFAULT_POSE_MODEL",
    "DEVICES",
    "MODEL_FOLDERS",
]

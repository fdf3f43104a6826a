"""The ground-truth back end: the simulator's instance image and depth, through the real projection pipeline.

Detection is perfect (every labelled instance with enough pixels is
detected, with its true class), but localisation is not: each object is
located from its mask and the depth image exactly as a real detection would
be (:func:`~tmm_prob.perception.projection.project_mask`), so the
partial-view error of a real camera — the visible surface's centroid is not
the object's centre — is present.  The person's true keypoints are projected
into the image, only those in view and not occluded are kept, and they are
lifted to 3-D from the depth image
(:func:`~tmm_prob.perception.person.sighting_from_keypoints`).
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ..errors import ValidationError
from ..observation import PERSON_CLASS, Frame, Observation, PersonSighting
from .base import PerceptionBase, annotation_pose, frame_pose_cov
from .person import PersonParams, project_keypoints, sighting_from_keypoints
from .projection import MaskDetection, ProjectionParams, locate_detections

__all__ = ["GroundTruthParams", "GroundTruthPerception", "InstanceRegion", "instance_regions"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class GroundTruthParams:
    """Parameters of :class:`GroundTruthPerception`.

    Attributes
    ----------
    min_pixels : int
        Instances with fewer mask pixels are not detected (default 30: about a
        6 x 5 pixel blob, below which no real detector fires reliably).
    ignore_classes : frozenset of str
        Labelled classes never reported as objects (e.g. furniture); the person is never an object.
    score : float
        Confidence attached to every detection (default 1.0).
    class_radius_m : mapping of str to float
        Typical object radius per class, metres (a prior, e.g. half the diagonal of the
        simulator's object models); sizes the partial-view covariance term.  Classes
        not listed use the visible extent only.
    projection : ProjectionParams
        Mask + depth -> 3-D settings.  The default does not erode the masks
        (``erode_px=0``): a renderer's masks and depth come from the same rays, so
        there is no segmenter bleed and no mixed pixel to remove, and eroding small
        or thin objects would only bias their centroid; the depth-discontinuity
        rejection still runs.
    person : PersonParams
        Keypoints -> sighting settings.
    """

    min_pixels: int = 30
    ignore_classes: frozenset = field(default_factory=frozenset)
    score: float = 1.0
    class_radius_m: dict = field(default_factory=dict)
    projection: ProjectionParams = field(default_factory=lambda: ProjectionParams(erode_px=0))
    person: PersonParams = field(default_factory=PersonParams)

    def __post_init__(self) -> None:
        if self.min_pixels < 1:
            raise ValidationError(f"min_pixels must be >= 1, got {self.min_pixels!r}")
        if not 0.0 <= self.score <= 1.0:
            raise ValidationError(f"score must be in [0, 1], got {self.score!r}")
        object.__setattr__(self, "ignore_classes", frozenset(self.ignore_classes))


@dataclass
class InstanceRegion:
    """One instance of the instance image: its label and its pixels in a bounding box.

    Attributes
    ----------
    value : int
        Instance value in the image.
    object_id, cls : str
        What it is (from ``instance_labels``).
    window : (slice, slice)
        Row and column slices of the bounding box.
    mask : ndarray of bool, shape of the window
    area_px : int
    """

    value: int
    object_id: str
    cls: str
    window: tuple[slice, slice]
    mask: np.ndarray
    area_px: int


def instance_regions(instance: np.ndarray, labels, stats: Counter | None = None) -> list[InstanceRegion]:
    """Every labelled non-background instance of an instance image, with its bounding box and mask.

    Values absent from ``labels`` are counted as ``object_unlabelled_instance`` and left out.
    The list is ordered by instance value (deterministic).
    """
    from scipy import ndimage

    stats = stats if stats is not None else Counter()
    inst = np.asarray(instance)
    if not np.issubdtype(inst.dtype, np.integer):
        inst = inst.astype(np.int64)
    labels = labels or {}
    lo, hi = (int(inst.min()), int(inst.max())) if inst.size else (0, 0)
    if lo >= 0 and hi <= 4 * inst.size + 1024:
        # small non-negative ids (the usual case): bounding boxes straight from the image, no sort
        boxes = ndimage.find_objects(inst)
        values = [v for v in range(1, hi + 1) if boxes[v - 1] is not None]
        found = [(v, boxes[v - 1], None) for v in values]
    else:
        uniq, inverse = np.unique(inst, return_inverse=True)
        inverse = inverse.reshape(inst.shape)
        boxes = ndimage.find_objects(inverse + 1)
        found = [(int(v), boxes[i], i) for i, v in enumerate(uniq) if v != 0 and boxes[i] is not None]
    out = []
    for value, window, index in found:
        if value not in labels:
            stats["object_unlabelled_instance"] += 1
            continue
        object_id, cls = labels[value]
        mask = (inst[window] == value) if index is None else (inverse[window] == index)
        out.append(InstanceRegion(value, str(object_id), str(cls), window, mask, int(np.count_nonzero(mask))))
    return out


def person_mask_of(frame: Frame, regions: list[InstanceRegion]) -> np.ndarray | None:
    """Full-image boolean mask of the person's instance(s), or None when the frame has none."""
    people = [r for r in regions if r.cls == PERSON_CLASS]
    if not people:
        return None
    mask = np.zeros((frame.camera.height, frame.camera.width), dtype=bool)
    for r in people:
        mask[r.window] |= r.mask
    return mask


class GroundTruthPerception(PerceptionBase):
    """Perfect detection, real localisation: the simulator's masks and depth through the projection pipeline.

    Parameters
    ----------
    params : GroundTruthParams, optional

    Attributes
    ----------
    stats : PerceptionStats
        ``frames``, ``observations``, ``person_sightings``, the ``skipped_*`` frame
        reasons and per-object reasons (``object_too_few_pixels``, ...).
    """

    def __init__(self, params: GroundTruthParams | None = None) -> None:
        super().__init__()
        if params is not None and not isinstance(params, GroundTruthParams):
            raise ValidationError(f"params must be a GroundTruthParams, got {type(params).__name__}")
        self.params = params or GroundTruthParams()

    def _perceive_frame(self, frame: Frame) -> tuple[list[Observation], list[PersonSighting]]:
        if frame.instance is None:
            self.stats["no_instance_image"] += 1
            regions: list[InstanceRegion] = []
        else:
            regions = instance_regions(frame.instance, frame.instance_labels, self.stats)
        depth = np.asarray(frame.depth)
        pose_cov = frame_pose_cov(frame)
        T = np.asarray(frame.T_world_cam, dtype=float)
        p = self.params
        detections = []
        for region in regions:
            if region.cls == PERSON_CLASS or region.cls in p.ignore_classes:
                continue
            if region.area_px < p.min_pixels:
                self.stats["object_too_few_pixels"] += 1
                continue
            detections.append(MaskDetection(region.cls, region.mask, p.score, region.window, region.object_id,
                                            p.class_radius_m.get(region.cls)))
        observations = locate_detections(frame, detections, p.projection, depth, self.stats)
        sightings = []
        person_mask = person_mask_of(frame, regions)
        if frame.person_keypoints is not None:
            kp = np.asarray(frame.person_keypoints, dtype=float)
            if kp.shape != (17, 3):
                self.stats["person_bad_keypoints"] += 1
            else:
                uv, visible = project_keypoints(
                    kp, frame.camera, annotation_pose(frame), depth, p.person.occlusion_tolerances()
                )
                if np.any(visible):
                    s = sighting_from_keypoints(
                        uv, visible, depth, frame.camera, T, pose_cov, frame.t, p.person, person_mask,
                        p.score, self.stats,
                    )
                    if s is not None:
                        sightings.append(s)
        elif person_mask is not None:
            self.stats["person_no_keypoints"] += 1
        return observations, sightings

"""The learned back end: OWLv2 detection, SAM2 masks, depth-confirmed people and ViTPose keypoints.

Per frame, :class:`LearnedPerception`:

1. runs OWLv2 once on a batch of two images — the RGB image, and the depth image contrast-scaled to
   three channels (:func:`~tmm_prob.perception.learned.boxes.depth_to_rgb`) — with one text query per
   object class (its display name in ``query_template``) and one for the person;
2. keeps, in the RGB image, each box's best object class when its score is at least
   ``object_threshold`` (0.4) and person boxes scoring at least ``person_threshold`` (0.1), each with
   per-class non-maximum suppression;
3. keeps an RGB person only when a person box of the depth image (same threshold) overlaps it by at
   least ``person_confirm_iou`` (30 %): a picture or a reflection of a person has no person-shaped depth;
4. segments every kept box with SAM2, prompted by the box, in one call (without a segmenter the box is
   the mask, and the projection's depth-outlier rejection keeps the object's surface);
5. locates each object mask in 3-D exactly as the other back ends do
   (:func:`~tmm_prob.perception.projection.locate_detections`: erosion, depth outliers, robust centroid,
   covariance, pose propagation);
6. estimates the COCO-17 keypoints of the best confirmed person (``max_people``) with ViTPose, keeps
   those scoring at least ``keypoint_threshold`` and lifts them to 3-D with the depth image and the
   person's mask, gaze = normal of the hip-shoulder plane
   (:func:`~tmm_prob.perception.person.sighting_from_keypoints`).

References: Minderer et al. 2023 (OWLv2), Ravi et al. 2024 (SAM 2), Xu et al. 2022 (ViTPose).
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ...errors import ValidationError
from ...observation import PERSON_CLASS, Frame, Observation, PersonSighting
from ..base import PerceptionBase, frame_pose_cov
from ..person import sighting_from_keypoints
from ..projection import MaskDetection, locate_detections
from .boxes import box_mask, box_window, clip_boxes, confirm_people, depth_to_rgb, select_class_detections
from .networks import load_network
from .params import LearnedModels, LearnedParams, catalogue_classes
from .weights import resolve_models, select_device

__all__ = ["LearnedPerception", "LearnedReport", "BoxDetection", "person_sighting"]

logger = logging.getLogger(__name__)


@dataclass
class BoxDetection:
    """One kept detection of the last frame.

    Attributes
    ----------
    cls : str
    score : float
    box : ndarray, shape (4,)
        ``(x0, y0, x1, y1)``, pixels.
    mask_px : int
        Pixels of its mask (SAM2's, or the box's), 0 before segmentation.
    """

    cls: str
    score: float
    box: np.ndarray
    mask_px: int = 0


@dataclass
class LearnedReport:
    """What the networks found in the last frame (for tests and diagnostics).

    Attributes
    ----------
    objects : list of BoxDetection
        Object detections after threshold and NMS (best first).
    people_rgb, people_depth : ndarray, shape (n, 4)
        Person boxes in the RGB and in the depth image, after threshold and NMS.
    people_confirmed : ndarray of bool, shape (len(people_rgb),)
    people : list of BoxDetection
        The confirmed people given to the pose network.
    keypoints, keypoint_scores : ndarray, shapes (P, 17, 2) and (P, 17)
        The pose network's output for ``people``.
    timings_ms : dict of str to float
        Wall-clock milliseconds of ``detector``, ``segmenter``, ``pose`` and ``total``.
    """

    objects: list[BoxDetection] = field(default_factory=list)
    people_rgb: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    people_depth: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    people_confirmed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    people: list[BoxDetection] = field(default_factory=list)
    keypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 17, 2)))
    keypoint_scores: np.ndarray = field(default_factory=lambda: np.zeros((0, 17)))
    timings_ms: dict = field(default_factory=dict)


def person_sighting(
    frame: Frame,
    keypoints: np.ndarray,
    scores: np.ndarray,
    params: LearnedParams,
    person_mask: np.ndarray | None = None,
    score: float = 1.0,
    stats: Counter | None = None,
) -> PersonSighting | None:
    """A person sighting from a pose network's 2-D keypoints: threshold, lift with depth, gaze from the torso.

    Parameters
    ----------
    frame : Frame
        A screened frame (its depth, camera, pose and pose covariance are used).
    keypoints : ndarray, shape (17, 2)
        COCO-17 ``(u, v)`` in continuous pixel coordinates.
    scores : ndarray, shape (17,)
        Keypoint confidences; a keypoint counts as seen with ``score >= params.keypoint_threshold``.
    params : LearnedParams
    person_mask : ndarray of bool, shape (H, W), optional
        The person's pixels (SAM2's mask); without one the nearest surface around each keypoint is used.
    score : float
        The person detection's score.
    stats : Counter, optional

    Returns
    -------
    PersonSighting or None
        None with too few lifted keypoints (counted by :func:`sighting_from_keypoints`).
    """
    uv = np.asarray(keypoints, dtype=float).reshape(17, 2)
    s = np.asarray(scores, dtype=float).reshape(17)
    cam = frame.camera
    seen = np.isfinite(s) & (s >= params.keypoint_threshold) & np.all(np.isfinite(uv), axis=1)
    seen &= cam.in_image(np.where(np.isfinite(uv), uv, -1.0))
    return sighting_from_keypoints(
        uv, seen, np.asarray(frame.depth), cam, np.asarray(frame.T_world_cam, dtype=float), frame_pose_cov(frame),
        frame.t, params.person, person_mask, float(score), stats,
    )


class LearnedPerception(PerceptionBase):
    """OWLv2 + SAM2 + ViTPose perception (see the module docstring), loaded from real weights.

    Parameters
    ----------
    models : LearnedModels, optional
        Where the weights are (default: the default model ids, looked up in the Hugging Face cache).
    params : LearnedParams, optional
    classes : sequence of str or mapping of str to str, optional
        The object classes to detect (names), or names -> display names for the text queries
        (default: the project's class catalogue, :func:`~tmm_prob.perception.learned.params.catalogue_classes`).

    Raises
    ------
    ModelWeightsError
        A network's weights are not on this machine (before anything is loaded).
    ValidationError
        A bad parameter, or a device that is not available.

    Attributes
    ----------
    stats : PerceptionStats
        Also counts ``detector_objects`` (after threshold and NMS), ``detector_people_rgb``,
        ``detector_people_depth``, ``person_unconfirmed`` (an RGB person without a depth person),
        ``detection_too_small`` (boxes under ``min_box_px``), ``object_too_few_pixels`` (masks under
        ``min_mask_pixels``), ``person_keypoints_run`` and ``skipped_no_rgb`` / ``skipped_bad_rgb``.
    last_report : LearnedReport
    device : str
        The torch device the networks run on.
    sources : dict of str to ModelSource or None
        Where each network was loaded from.
    """

    def __init__(
        self,
        models: LearnedModels | None = None,
        params: LearnedParams | None = None,
        classes: Sequence[str] | Mapping[str, str] | None = None,
    ) -> None:
        super().__init__()
        models = LearnedModels() if models is None else models
        params = LearnedParams() if params is None else params
        if not isinstance(models, LearnedModels):
            raise ValidationError(f"models must be a LearnedModels, got {type(models).__name__}")
        if not isinstance(params, LearnedParams):
            raise ValidationError(f"params must be a LearnedParams, got {type(params).__name__}")
        self.models, self.params = models, params
        catalogue = catalogue_classes()
        if classes is None:
            names = dict(catalogue)
        elif isinstance(classes, Mapping):
            names = {str(k): str(v) for k, v in classes.items()}
        else:
            names = {str(c): catalogue.get(str(c), str(c)) for c in classes}
        names.pop(PERSON_CLASS, None)
        if not names:
            raise ValidationError("classes must name at least one object class")
        self.classes = tuple(names)
        self.queries = tuple(params.query(names[c]) for c in self.classes) + (params.query(params.person_query),)
        self._object_queries = np.arange(len(self.classes))
        self._person_query = np.array([len(self.classes)])
        self.sources = resolve_models(models)  # every weight checked before any is loaded
        self.device = select_device(models.device)
        self.detector = load_network(self.sources["detector"], self.device, self.queries)
        self.segmenter = load_network(self.sources["segmenter"], self.device)
        self.pose = load_network(self.sources["pose"], self.device)
        self.last_report = LearnedReport()

    # -- stages ------------------------------------------------------------------------------------
    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> LearnedReport:
        """Steps 1-3 on one image pair: objects, and people confirmed on the depth image."""
        p = self.params
        H, W = np.shape(depth)
        report = LearnedReport()
        t0 = time.perf_counter()
        scores, boxes = self.detector.detect([rgb, depth_to_rgb(depth, p.depth_percentiles)])
        report.timings_ms["detector"] = 1e3 * (time.perf_counter() - t0)
        boxes = np.stack([clip_boxes(b, H, W) for b in boxes])
        big = np.all(boxes[..., 2:] - boxes[..., :2] >= p.min_box_px, axis=-1)
        self.stats["detection_too_small"] += int(np.count_nonzero(~big[0]))
        labels, s, b = select_class_detections(scores[0][big[0]], boxes[0][big[0]], self._object_queries,
                                               p.object_threshold, p.nms_iou)
        report.objects = [BoxDetection(self.classes[k], float(sc), bb) for k, sc, bb in
                          zip(labels[:p.max_objects], s[:p.max_objects], b[:p.max_objects])]
        _, s_rgb, b_rgb = select_class_detections(scores[0][big[0]], boxes[0][big[0]], self._person_query,
                                                  p.person_threshold, p.nms_iou)
        _, _, b_depth = select_class_detections(scores[1][big[1]], boxes[1][big[1]], self._person_query,
                                                p.person_threshold, p.nms_iou)
        report.people_rgb, report.people_depth = b_rgb, b_depth
        report.people_confirmed = confirm_people(b_rgb, b_depth, p.person_confirm_iou)
        self.stats["detector_objects"] += len(report.objects)
        self.stats["detector_people_rgb"] += len(b_rgb)
        self.stats["detector_people_depth"] += len(b_depth)
        self.stats["person_unconfirmed"] += int(np.count_nonzero(~report.people_confirmed))
        keep = np.flatnonzero(report.people_confirmed)[:p.max_people]
        report.people = [BoxDetection(PERSON_CLASS, float(s_rgb[i]), b_rgb[i]) for i in keep]
        return report

    def segment(self, rgb: np.ndarray, detections: list[BoxDetection], H: int, W: int) -> list[tuple | None]:
        """Step 4: ``(window, mask)`` of each detection (None when it covers no pixel)."""
        if not detections:
            return []
        if self.segmenter is None:
            out = [box_mask(d.box, H, W) for d in detections]
        else:
            masks, _ = self.segmenter.segment(rgb, np.stack([d.box for d in detections]), self.params.mask_threshold)
            out = []
            for d, m in zip(detections, masks):
                window = box_window(d.box, H, W)  # SAM2 is prompted by the box: what lies outside is not it
                out.append(None if window is None else (window, m[window]))
        for d, wm in zip(detections, out):
            d.mask_px = 0 if wm is None else int(np.count_nonzero(wm[1]))
        return out

    def _perceive_frame(self, frame: Frame) -> tuple[list[Observation], list[PersonSighting]]:
        p = self.params
        t_start = time.perf_counter()
        cam = frame.camera
        H, W = cam.height, cam.width
        if frame.rgb is None:
            self.stats["skipped_no_rgb"] += 1
            return [], []
        rgb = np.asarray(frame.rgb)
        if rgb.shape != (H, W, 3):
            self.stats["skipped_bad_rgb"] += 1
            return [], []
        depth = np.asarray(frame.depth)
        report = self.detect(rgb, depth)
        self.last_report = report
        t0 = time.perf_counter()
        found = self.segment(rgb, report.objects + report.people, H, W)
        report.timings_ms["segmenter"] = 1e3 * (time.perf_counter() - t0)
        obj_masks, person_masks = found[:len(report.objects)], found[len(report.objects):]
        detections = []
        for det, wm in zip(report.objects, obj_masks):
            if wm is None or det.mask_px < p.min_mask_pixels:
                self.stats["object_too_few_pixels"] += 1
                continue
            window, mask = wm
            detections.append(MaskDetection(det.cls, mask, det.score, window))
        observations = locate_detections(frame, detections, p.projection, depth, self.stats)
        sightings = []
        if report.people:
            t0 = time.perf_counter()
            kp, kp_scores = self.pose.estimate(rgb, np.stack([d.box for d in report.people]))
            report.timings_ms["pose"] = 1e3 * (time.perf_counter() - t0)
            report.keypoints, report.keypoint_scores = kp, kp_scores
            self.stats["person_keypoints_run"] += len(report.people)
            for det, wm, k, ks in zip(report.people, person_masks, kp, kp_scores):
                full = None
                if self.segmenter is not None and wm is not None:
                    full = np.zeros((H, W), dtype=bool)
                    full[wm[0]] = wm[1]
                s = person_sighting(frame, k, ks, p, full, det.score, self.stats)
                if s is not None:
                    sightings.append(s)
        report.timings_ms["total"] = 1e3 * (time.perf_counter() - t_start)
        return observations, sightings

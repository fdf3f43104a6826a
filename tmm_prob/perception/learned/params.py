"""Parameters of the learned back end: which weights it loads (:class:`LearnedModels`) and how it decides
(:class:`LearnedParams`).

Both are frozen dataclasses of plain values that round-trip through JSON (``to_dict`` /
``from_dict``), so that a run's config can record them (no pickle).  Nothing here imports torch.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from importlib import resources
from typing import Any

from ...errors import ValidationError
from ...validation import describe
from ..person import PersonParams
from ..projection import ProjectionParams

__all__ = [
    "LearnedModels",
    "LearnedParams",
    "DEFAULT_DETECTOR_MODEL",
    "DEFAULT_SEGMENTER_MODEL",
    "DEFAULT_POSE_MODEL",
    "DEVICES",
    "MODEL_ROLES",
    "MODEL_FOLDERS",
    "catalogue_classes",
]

#: OWLv2 (Minderer et al. 2023), the base model with the ensemble head.
DEFAULT_DETECTOR_MODEL = "google/owlv2-base-patch16-ensemble"
#: SAM 2.1 (Ravi et al. 2024), the smallest Hiera backbone.
DEFAULT_SEGMENTER_MODEL = "facebook/sam2.1-hiera-tiny"
#: ViTPose-B (Xu et al. 2022), COCO-17 keypoints, simple decoder.
DEFAULT_POSE_MODEL = "usyd-community/vitpose-base-simple"
#: Devices the networks can run on; ``auto`` = cuda, else mps, else cpu.
DEVICES = ("auto", "cpu", "cuda", "mps")
#: The three networks, in the order they run.
MODEL_ROLES = ("detector", "segmenter", "pose")
#: Sub-folders of a ``model_dir`` that hold each network (the first that exists is used).
MODEL_FOLDERS = {"detector": ("owlv2", "detector"), "segmenter": ("sam2", "segmenter"), "pose": ("vitpose", "pose")}
_DEFAULT_MODELS = {"detector": DEFAULT_DETECTOR_MODEL, "segmenter": DEFAULT_SEGMENTER_MODEL, "pose": DEFAULT_POSE_MODEL}
#: Values of ``segmenter`` that mean "no segmenter: the detection box is the mask".
NO_SEGMENTER = ("none", "box")


def catalogue_classes() -> dict[str, str]:
    """The project's object classes and their display names (``tmm_prob/data/object_classes.json``), in order.

    Returns
    -------
    dict of str to str
        Class name (simulator naming, e.g. ``cutleryfork``) -> what a person calls it (``cutlery fork``).
    """
    data = json.loads(resources.files("tmm_prob").joinpath("data/object_classes.json").read_text())
    names = data.get("display_names", {})
    return {c: names.get(c, c) for c in data["classes"]}


def _check_optional_str(value: Any, name: str) -> None:
    if value is not None and (not isinstance(value, str) or not value.strip()):
        raise ValidationError(f"{name} must be a model id, a folder or None, got {describe(value)}")



def _check_fields(cls, d: Any, name: str) -> None:
    """Refuse anything but a mapping of ``cls``'s field names (naming the unknown ones)."""
    if not isinstance(d, dict):
        raise ValidationError(f"{name} must be a mapping of fields, got {describe(d)}")
    known = {f.name for f in fields(cls)}
    unknown = set(d) - known
    if unknown:
        raise ValidationError(f"unknown {name} field(s) {sorted(unknown)}; known: {sorted(known)}")

@dataclass(frozen=True)
class LearnedModels:
    """Where the three networks' weights come from, and the device they run on.

    Each of ``detector``, ``segmenter`` and ``pose`` is a Hugging Face model id (looked up in the local
    Hugging Face cache: ``HF_HUB_CACHE``, else ``HF_HOME/hub``, else ``~/.cache/huggingface/hub``) or
    a local folder written by ``save_pretrained`` / ``hf download --local-dir``.  Left at None, it is
    ``model_dir/<folder>`` when ``model_dir`` is given (folders :data:`MODEL_FOLDERS`: ``owlv2/``,
    ``sam2/``, ``vitpose/``), else the default model id.

    Attributes
    ----------
    model_dir : str or None
        A folder holding one sub-folder per network.
    detector : str or None
        OWLv2 weights (default :data:`DEFAULT_DETECTOR_MODEL`).
    segmenter : str or None
        SAM2 weights (default :data:`DEFAULT_SEGMENTER_MODEL`); ``"none"`` = no segmenter, the
        detection box is the mask (the projection's depth-outlier rejection keeps the object's surface).
    pose : str or None
        ViTPose weights, COCO-17 keypoints (default :data:`DEFAULT_POSE_MODEL`).
    device : str
        One of :data:`DEVICES` (default ``auto``).
    allow_download : bool
        Let a model id that is not in the cache be downloaded from the Hub (default False: weights are
        only read from disk, ``local_files_only``; always so when ``HF_HUB_OFFLINE`` is set).
    """

    model_dir: str | None = None
    detector: str | None = None
    segmenter: str | None = None
    pose: str | None = None
    device: str = "auto"
    allow_download: bool = False

    def __post_init__(self) -> None:
        for name in ("model_dir", "detector", "segmenter", "pose"):
            _check_optional_str(getattr(self, name), name)
        if self.device not in DEVICES:
            raise ValidationError(f"device must be one of {DEVICES}, got {describe(self.device)}")
        if not isinstance(self.allow_download, bool):
            raise ValidationError(f"allow_download must be True or False, got {describe(self.allow_download)}")

    def spec(self, role: str) -> str | None:
        """What was asked for ``role`` (``detector``, ``segmenter``, ``pose``) before any look-up.

        An explicit value; else None when ``model_dir`` is set (the folder decides, see
        :func:`~tmm_prob.perception.learned.weights.resolve_model`); else the default model id.
        ``segmenter`` returns None for ``"none"`` / ``"box"`` (no segmenter).
        """
        if role not in MODEL_ROLES:
            raise ValidationError(f"role must be one of {MODEL_ROLES}, got {describe(role)}")
        value = getattr(self, role)
        if role == "segmenter" and value is not None and value.strip().lower() in NO_SEGMENTER:
            return None
        if value is not None:
            return value
        return None if self.model_dir is not None else _DEFAULT_MODELS[role]

    def uses_segmenter(self) -> bool:
        """False when ``segmenter`` is ``"none"`` (box masks)."""
        return not (self.segmenter is not None and self.segmenter.strip().lower() in NO_SEGMENTER)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values (every field)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LearnedModels:
        """Inverse of :meth:`to_dict`; unknown fields are refused (naming them)."""
        if isinstance(d, cls):
            return d
        _check_fields(cls, d, "learned_models")
        return cls(**d)


@dataclass(frozen=True)
class LearnedParams:
    """How the learned back end turns network outputs into observations and sightings.

    Attributes
    ----------
    object_threshold : float
        OWLv2 score (sigmoid of the class logit) an object detection needs (default 0.4, the paper's).
    person_threshold : float
        Score a person detection needs, in the RGB and in the depth image (default 0.1, the paper's:
        low, because a person must also be confirmed on the depth image).
    nms_iou : float
        Per-class non-maximum suppression: a box overlapping a better one of its class by more than this
        intersection over union is dropped (default 0.3, OWL-ViT's own).
    person_confirm_iou : float
        A person detected in RGB is kept only when a person detection on the depth image overlaps its box
        by at least this intersection over union (default 0.3, the paper's 30 %).
    depth_percentiles : (float, float)
        The depth image is contrast-scaled between these percentiles of its valid returns (near = bright,
        no return = black) and repeated to 3 channels for the detector (default (1, 99)).
    query_template : str
        Text query of a class, ``{}`` = its display name (default ``"a photo of a {}"``).
    person_query : str
        Display name of the person class (default ``"person"``).
    min_box_px : float
        Boxes narrower or lower than this (pixels, after clipping to the image) are dropped (default 3).
    min_mask_pixels : int
        Object masks with fewer pixels are dropped (default 30, as the ground-truth back end).
    max_objects : int
        At most this many object detections per frame, best first (default 50).
    max_people : int
        At most this many confirmed people per frame get keypoints, best first (default 1: the
        estimators follow one person).
    mask_threshold : float
        SAM2 mask logit threshold (default 0.0).
    keypoint_threshold : float
        ViTPose heatmap score a keypoint needs to count as seen (default 0.3).
    projection : ProjectionParams
        Mask + depth -> 3-D settings; the masks are eroded by one pixel (segmenter bleed).
    person : PersonParams
        Keypoints -> sighting settings; a pose network's keypoints are taken to be 3 pixels off (1-sigma).
    """

    object_threshold: float = 0.4
    person_threshold: float = 0.1
    nms_iou: float = 0.3
    person_confirm_iou: float = 0.3
    depth_percentiles: tuple[float, float] = (1.0, 99.0)
    query_template: str = "a photo of a {}"
    person_query: str = "person"
    min_box_px: float = 3.0
    min_mask_pixels: int = 30
    max_objects: int = 50
    max_people: int = 1
    mask_threshold: float = 0.0
    keypoint_threshold: float = 0.3
    projection: ProjectionParams = field(default_factory=lambda: ProjectionParams(erode_px=1))
    person: PersonParams = field(default_factory=lambda: PersonParams(keypoint_sigma_px=3.0))

    def __post_init__(self) -> None:
        for name in ("object_threshold", "person_threshold", "nms_iou", "person_confirm_iou", "keypoint_threshold"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise ValidationError(f"{name} must be in [0, 1], got {describe(value)}")
        for name in ("min_box_px", "mask_threshold"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValidationError(f"{name} must be a finite number, got {describe(value)}")
        if self.min_box_px < 0:
            raise ValidationError(f"min_box_px must be >= 0, got {self.min_box_px!r}")
        for name, lo in (("min_mask_pixels", 1), ("max_objects", 0), ("max_people", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < lo:
                raise ValidationError(f"{name} must be an integer >= {lo}, got {describe(value)}")
        try:
            lo, hi = (float(v) for v in self.depth_percentiles)
        except (TypeError, ValueError):
            raise ValidationError(
                f"depth_percentiles must be (low, high), got {describe(self.depth_percentiles)}") from None
        if not 0.0 <= lo < hi <= 100.0:
            raise ValidationError(
                f"depth_percentiles must satisfy 0 <= low < high <= 100, got {describe(self.depth_percentiles)}")
        object.__setattr__(self, "depth_percentiles", (lo, hi))
        for name in ("query_template", "person_query"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name).strip():
                raise ValidationError(f"{name} must be a non-empty string, got {describe(getattr(self, name))}")
        if self.query_template.count("{}") != 1:
            raise ValidationError(
                f"query_template must hold one '{{}}' for the class name, got {self.query_template!r}")
        if not isinstance(self.projection, ProjectionParams):
            raise ValidationError(f"projection must be a ProjectionParams, got {type(self.projection).__name__}")
        if not isinstance(self.person, PersonParams):
            raise ValidationError(f"person must be a PersonParams, got {type(self.person).__name__}")

    def query(self, display_name: str) -> str:
        """The text query of a class."""
        return self.query_template.format(display_name)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values (the nested projection and person parameters as objects)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LearnedParams:
        """Inverse of :meth:`to_dict`; unknown fields (also of ``projection`` / ``person``) are refused."""
        if isinstance(d, cls):
            return d
        _check_fields(cls, d, "learned_params")
        kw = dict(d)
        for name, sub in (("projection", ProjectionParams), ("person", PersonParams)):
            if isinstance(kw.get(name), dict):
                sub_known = {f.name for f in fields(sub)}
                bad = set(kw[name]) - sub_known
                if bad:
                    raise ValidationError(f"unknown learned_params.{name} field(s) {sorted(bad)}")
                kw[name] = sub(**kw[name])
        if isinstance(kw.get("depth_percentiles"), list):
            kw["depth_percentiles"] = tuple(kw["depth_percentiles"])
        return cls(**kw)

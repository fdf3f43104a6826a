"""The three networks of the learned back end, behind small numpy-in / numpy-out wrappers.

* :class:`OwlDetector` — OWLv2 open-vocabulary detection (``Owlv2ForObjectDetection`` +
  ``Owlv2Processor``).  The text queries are embedded once, when the detector is built; each call then
  runs only the image tower and the class and box heads — the same computation as the model's
  ``forward`` (whose text tower would otherwise re-embed every query for every image).
* :class:`Sam2Segmenter` — SAM2 box-prompted masks (``Sam2Model`` + ``Sam2Processor``), every box
  of an image in one call.  ``Sam2Processor`` needs torchvision; without it the same resizing,
  normalisation, box scaling and mask up-sampling are done here with torch.
* :class:`VitPoseEstimator` — COCO-17 keypoints in person boxes (``VitPoseForPoseEstimation`` + its
  image processor), every box of an image in one call.

Every call runs under ``torch.inference_mode``.  torch and transformers are imported when a network
is loaded, never when this module is imported.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ValidationError
from .weights import MODEL_KINDS, ModelSource, ModelWeightsError, require_torch

__all__ = ["OwlDetector", "Sam2Segmenter", "VitPoseEstimator", "load_network"]

logger = logging.getLogger(__name__)

#: model_type of each role's config.json.
MODEL_TYPES = {"detector": ("owlv2",), "segmenter": ("sam2",), "pose": ("vitpose",)}
#: SAM2 image processor defaults (transformers' Sam2ImageProcessor), used when the folder does not say.
_SAM2_DEFAULTS = {"size": {"height": 1024, "width": 1024}, "image_mean": [0.485, 0.456, 0.406],
                  "image_std": [0.229, 0.224, 0.225], "rescale_factor": 1.0 / 255.0, "do_rescale": True,
                  "do_normalize": True, "do_resize": True}


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def _images(images: Sequence[np.ndarray]) -> list[np.ndarray]:
    out = []
    for im in images:
        a = np.asarray(im)
        if a.ndim != 3 or a.shape[2] != 3:
            raise ValidationError(f"images must be (H, W, 3) RGB arrays, got shape {a.shape}")
        out.append(np.ascontiguousarray(a if a.dtype == np.uint8 else np.clip(a, 0, 255).astype(np.uint8)))
    return out


def _check_model_type(source: ModelSource) -> None:
    from transformers import AutoConfig

    name, kw = source.pretrained_args()
    try:
        config = AutoConfig.from_pretrained(name, **kw)
    except (OSError, ValueError, KeyError) as exc:
        raise ModelWeightsError(f"perception 'learned': cannot read the {MODEL_KINDS[source.role]} model config from "
                                f"{source.name!r}: {_first_line(exc)}") from None
    if config.model_type not in MODEL_TYPES[source.role]:
        raise ModelWeightsError(f"perception 'learned': {source.name!r} holds a {config.model_type!r} model, not the "
                                f"{MODEL_KINDS[source.role]} model ({MODEL_TYPES[source.role][0]}) that the "
                                f"{source.role} needs")


@contextmanager
def no_progress_bars():
    """transformers' loading / saving progress bars off (they belong to the command line, not a library call)."""
    from transformers.utils import logging as hf_logging

    bars = hf_logging.is_progress_bar_enabled()
    hf_logging.disable_progress_bar()
    try:
        yield
    finally:
        if bars:
            hf_logging.enable_progress_bar()


def _load(source: ModelSource, loader, what: str):
    name, kw = source.pretrained_args()
    try:
        with no_progress_bars():
            return loader(name, **kw)
    except (OSError, ValueError, KeyError) as exc:
        raise ModelWeightsError(f"perception 'learned': cannot load the {MODEL_KINDS[source.role]} {what} from "
                                f"{source.name!r}: {_first_line(exc)}") from None


class OwlDetector:
    """OWLv2 open-vocabulary detection of a fixed list of text queries.

    Parameters
    ----------
    model : Owlv2ForObjectDetection
    processor : Owlv2Processor
    queries : sequence of str
        The text queries (one per class), embedded once.
    device : str
    """

    def __init__(self, model, processor, queries: Sequence[str], device: str) -> None:
        torch = require_torch()
        queries = [str(q) for q in queries]
        if not queries:
            raise ValidationError("queries must not be empty")
        self.model = model.to(device).eval()
        self.processor = processor
        self.device = device
        self.queries = tuple(queries)
        max_len = int(model.config.text_config.max_position_embeddings)
        tokens = processor.tokenizer(queries, padding="max_length", truncation=True, max_length=max_len,
                                     return_tensors="pt")
        ids = tokens["input_ids"].to(device)
        mask = tokens["attention_mask"].to(device)
        with torch.inference_mode():
            out = self.model.owlv2.get_text_features(input_ids=ids, attention_mask=mask)
            emb = out.pooler_output if hasattr(out, "pooler_output") else out
            self._query_embeds = emb / torch.linalg.norm(emb, ord=2, dim=-1, keepdim=True)
        self._query_mask = ids[:, 0] > 0  # the model's rule: a query whose first token is padding is empty

    @classmethod
    def load(cls, source: ModelSource, queries: Sequence[str], device: str) -> OwlDetector:
        """Load the model and processor from ``source`` (local files only unless the source allows downloads)."""
        require_torch()
        from transformers import Owlv2ForObjectDetection, Owlv2Processor

        _check_model_type(source)
        model = _load(source, Owlv2ForObjectDetection.from_pretrained, "weights")
        processor = _load(source, Owlv2Processor.from_pretrained, "processor")
        return cls(model, processor, queries, device)

    def detect(self, images: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Scores of every query for every predicted box, in one batch.

        Parameters
        ----------
        images : sequence of ndarray, shape (H, W, 3), uint8
            RGB images of one size.

        Returns
        -------
        scores : ndarray, shape (B, N, Q)
            ``sigmoid`` of the class logits, as ``Owlv2Processor.post_process_grounded_object_detection``.
        boxes : ndarray, shape (B, N, 4)
            ``(x0, y0, x1, y1)`` in pixels of each image (OWLv2 pads to a square, so the normalised boxes
            scale by the longer side).
        """
        torch = require_torch()
        imgs = _images(images)
        if not imgs:
            return np.zeros((0, 0, len(self.queries))), np.zeros((0, 0, 4))
        inputs = self.processor.image_processor(images=imgs, return_tensors="pt")
        pixel = inputs["pixel_values"].to(self.device, dtype=self._query_embeds.dtype)
        with torch.inference_mode():
            feature_map = self.model.image_embedder(pixel_values=pixel)[0]
            b, h, w, d = feature_map.shape
            feats = feature_map.reshape(b, h * w, d)
            queries = self._query_embeds.unsqueeze(0).expand(b, -1, -1)
            mask = self._query_mask.unsqueeze(0).expand(b, -1)
            logits = self.model.class_predictor(feats, queries, mask)[0]
            pred = self.model.box_predictor(feats, feature_map)
            scores = torch.sigmoid(logits).float().cpu().numpy()
            cxcywh = pred.float().cpu().numpy()
        centre, half = cxcywh[..., :2], 0.5 * cxcywh[..., 2:]
        boxes = np.concatenate([centre - half, centre + half], axis=-1)
        side = np.array([max(im.shape[0], im.shape[1]) for im in imgs], dtype=float)
        return scores, boxes * side[:, None, None]


class Sam2Segmenter:
    """SAM2 masks prompted by boxes.

    Parameters
    ----------
    model : Sam2Model
    processor : Sam2Processor or None
        None: the preprocessing of ``image_config`` is done here (no torchvision).
    device : str
    image_config : dict, optional
        The image processor's settings (``size``, ``image_mean``, ``image_std``, ``rescale_factor``,
        ``do_rescale``, ``do_normalize``); transformers' defaults where missing.
    """

    def __init__(self, model, processor, device: str, image_config: dict | None = None) -> None:
        require_torch()
        self.model = model.to(device).eval()
        self.processor = processor
        self.device = device
        cfg = {**_SAM2_DEFAULTS, **{k: v for k, v in (image_config or {}).items() if k in _SAM2_DEFAULTS}}
        size = cfg["size"]
        self.input_size = (int(size["height"]), int(size["width"])) if isinstance(size, dict) else (int(size),) * 2
        self._config = cfg

    @classmethod
    def load(cls, source: ModelSource, device: str) -> Sam2Segmenter:
        """Load the model, and ``Sam2Processor`` where torchvision is installed (else its saved settings)."""
        require_torch()
        from transformers import Sam2Model
        from transformers.utils import is_torchvision_available

        _check_model_type(source)
        model = _load(source, Sam2Model.from_pretrained, "weights")
        processor, image_config = None, None
        if is_torchvision_available():
            from transformers import Sam2Processor

            processor = _load(source, Sam2Processor.from_pretrained, "processor")
        else:
            image_config = _read_image_config(source)
        return cls(model, processor, device, image_config)

    def _inputs(self, image: np.ndarray, boxes: np.ndarray):
        torch = require_torch()
        import torch.nn.functional as F

        if self.processor is not None:
            enc = self.processor(images=image, input_boxes=[boxes.tolist()], return_tensors="pt")
            return enc["pixel_values"], enc["input_boxes"]
        cfg = self._config
        hh, ww = self.input_size
        x = torch.from_numpy(image).permute(2, 0, 1)[None].float()
        if cfg["do_resize"]:
            x = F.interpolate(x, size=(hh, ww), mode="bilinear", align_corners=False, antialias=True)
            x = x.round().clamp(0, 255)  # torchvision resizes the uint8 image to uint8
        if cfg["do_rescale"]:
            x = x * float(cfg["rescale_factor"])
        if cfg["do_normalize"]:
            mean = torch.tensor(cfg["image_mean"], dtype=x.dtype).view(1, 3, 1, 1)
            std = torch.tensor(cfg["image_std"], dtype=x.dtype).view(1, 3, 1, 1)
            x = (x - mean) / std
        H, W = image.shape[:2]
        target = float(hh)  # Sam2Processor scales both axes to its target_size, the processor's height
        scale = np.array([target / W, target / H, target / W, target / H])
        return x, torch.as_tensor(boxes * scale, dtype=torch.float32)[None]

    def segment(self, image: np.ndarray, boxes: np.ndarray,
                mask_threshold: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """One mask per box, every box of the image in one call.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3), uint8
        boxes : ndarray, shape (N, 4)
            ``(x0, y0, x1, y1)`` in pixels.
        mask_threshold : float
            Logit threshold of the up-sampled mask.

        Returns
        -------
        masks : ndarray of bool, shape (N, H, W)
        scores : ndarray, shape (N,)
            SAM2's predicted IoU of each mask.
        """
        torch = require_torch()
        import torch.nn.functional as F

        (image,) = _images([image])
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        H, W = image.shape[:2]
        if boxes.shape[0] == 0:
            return np.zeros((0, H, W), dtype=bool), np.zeros(0)
        pixel, input_boxes = self._inputs(image, boxes)
        with torch.inference_mode():
            out = self.model(pixel_values=pixel.to(self.device), input_boxes=input_boxes.to(self.device),
                             multimask_output=False)
            low = out.pred_masks[0, :, :1].float()  # (N, 1, h, w) logits
            if self.processor is not None:
                up = self.processor.post_process_masks([low.cpu()], [[H, W]], mask_threshold=mask_threshold,
                                                       binarize=False)[0]
            else:
                up = F.interpolate(low, (H, W), mode="bilinear", align_corners=False)
            masks = (up[:, 0] > mask_threshold).cpu().numpy()
            scores = out.iou_scores[0, :, 0].float().cpu().numpy()
        return masks, scores


def _read_image_config(source: ModelSource) -> dict:
    """The saved image-processor settings of a SAM2 model (``preprocessor_config.json``), or {} without one."""
    name, kw = source.pretrained_args()
    if source.path is not None:
        path = Path(source.path) / "preprocessor_config.json"
        found = str(path) if path.is_file() else None
    else:
        from huggingface_hub import try_to_load_from_cache

        found = try_to_load_from_cache(name, "preprocessor_config.json", cache_dir=kw.get("cache_dir"))
        found = found if isinstance(found, str) else None
    if found is None:
        logger.info("%s has no preprocessor_config.json: SAM2's default preprocessing", source.name)
        return {}
    try:
        data = json.loads(Path(found).read_text())
    except (OSError, ValueError) as exc:
        raise ModelWeightsError(f"perception 'learned': cannot read {found}: {_first_line(exc)}") from None
    return data.get("image_processor", data) if isinstance(data, dict) else {}


class VitPoseEstimator:
    """ViTPose COCO-17 keypoints in person boxes.

    Parameters
    ----------
    model : VitPoseForPoseEstimation
    processor : VitPose image processor
    device : str
    """

    def __init__(self, model, processor, device: str) -> None:
        require_torch()
        n = int(model.config.num_labels)
        if n != 17:
            raise ModelWeightsError(f"perception 'learned': the pose model predicts {n} keypoints; the person "
                                    "pipeline needs the 17 COCO keypoints")
        self.model = model.to(device).eval()
        self.processor = processor
        self.device = device
        self._experts = int(getattr(model.config.backbone_config, "num_experts", 1) or 1)

    @classmethod
    def load(cls, source: ModelSource, device: str) -> VitPoseEstimator:
        """Load the model and its image processor from ``source``."""
        require_torch()
        from transformers import AutoImageProcessor, VitPoseForPoseEstimation

        _check_model_type(source)
        model = _load(source, VitPoseForPoseEstimation.from_pretrained, "weights")
        processor = _load(source, AutoImageProcessor.from_pretrained, "image processor")
        return cls(model, processor, device)

    def estimate(self, image: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints of the person in each box, every box in one batch.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3), uint8
        boxes : ndarray, shape (P, 4)
            ``(x0, y0, x1, y1)`` in pixels.

        Returns
        -------
        keypoints : ndarray, shape (P, 17, 2)
            ``(u, v)`` in the project's continuous pixel coordinates (the pixel ``(row, col)`` spans
            ``[col, col + 1)``; ViTPose's pixel-index coordinates plus one half).
        scores : ndarray, shape (P, 17)
            Heatmap maxima.
        """
        torch = require_torch()
        (image,) = _images([image])
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        if boxes.shape[0] == 0:
            return np.zeros((0, 17, 2)), np.zeros((0, 17))
        coco = np.column_stack([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]]).astype(np.float32)
        inputs = self.processor(images=image, boxes=[coco.tolist()], return_tensors="pt")
        kwargs: dict[str, Any] = {}
        if self._experts > 1:  # ViTPose+: expert 0 is the COCO head
            kwargs["dataset_index"] = torch.zeros(coco.shape[0], dtype=torch.long, device=self.device)
        with torch.inference_mode():
            out = self.model(pixel_values=inputs["pixel_values"].to(self.device), **kwargs)
            out.heatmaps = out.heatmaps.float().cpu()
            results = self.processor.post_process_pose_estimation(out, boxes=[coco])[0]
        kp = np.stack([np.asarray(r["keypoints"], dtype=float) for r in results]) + 0.5
        sc = np.stack([np.asarray(r["scores"], dtype=float).reshape(17) for r in results])
        return kp, sc


def load_network(source: ModelSource | None, device: str, queries: Sequence[str] | None = None):
    """The wrapper of ``source.role`` loaded from ``source`` (None for no source)."""
    if source is None:
        return None
    if source.role == "detector":
        if queries is None:
            raise ValidationError("the detector needs its text queries")
        return OwlDetector.load(source, queries, device)
    if source.role == "segmenter":
        return Sam2Segmenter.load(source, device)
    if source.role == "pose":
        return VitPoseEstimator.load(source, device)
    raise ValidationError(f"unknown role {source.role!r}")

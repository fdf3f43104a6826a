"""Box geometry of the learned back end: overlaps, per-class non-maximum suppression, depth-confirmed
people, the depth image as a detector input, and boxes as image windows.

Boxes are ``(x0, y0, x1, y1)`` in continuous pixel coordinates (column, row; ``0`` is the image's left
/ top edge, so the pixel ``(row, col)`` covers ``[col, col + 1) x [row, row + 1)``).  numpy only.
"""

from __future__ import annotations

import numpy as np

from ...errors import ValidationError
from ..base import valid_depth_mask

__all__ = [
    "box_iou",
    "nms",
    "nms_per_class",
    "select_class_detections",
    "confirm_people",
    "depth_to_rgb",
    "clip_boxes",
    "box_window",
    "box_mask",
]


def _boxes(b, name: str) -> np.ndarray:
    a = np.asarray(b, dtype=float).reshape(-1, 4) if np.size(b) else np.zeros((0, 4))
    if not np.all(np.isfinite(a)):
        raise ValidationError(f"{name} must be finite (x0, y0, x1, y1) boxes, got non-finite values")
    return a


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union of every box of ``a`` (N, 4) with every box of ``b`` (M, 4): (N, M).

    Degenerate boxes (no area) overlap nothing (IoU 0).
    """
    a, b = _boxes(a, "a"), _boxes(b, "b")
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    wh = np.clip(rb - lt, 0.0, None)
    inter = wh[..., 0] * wh[..., 1]
    area_a = np.clip(a[:, 2] - a[:, 0], 0, None) * np.clip(a[:, 3] - a[:, 1], 0, None)
    area_b = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    union = area_a[:, None] + area_b[None, :] - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    return iou


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression: indices of the kept boxes, best score first.

    A box is dropped when it overlaps an already kept one by more than ``iou_threshold`` (IoU).  Ties
    in score keep the lower index (stable), so the result does not depend on the input order beyond ties.
    """
    boxes = _boxes(boxes, "boxes")
    scores = np.asarray(scores, dtype=float).reshape(-1)
    if scores.shape[0] != boxes.shape[0]:
        raise ValidationError(f"scores must have one entry per box ({boxes.shape[0]}), got {scores.shape[0]}")
    order = np.argsort(-scores, kind="stable")
    iou = box_iou(boxes, boxes)
    keep: list[int] = []
    suppressed = np.zeros(boxes.shape[0], dtype=bool)
    for i in order:
        if suppressed[i]:
            continue
        keep.append(int(i))
        suppressed |= iou[i] > iou_threshold
    return np.asarray(keep, dtype=int)


def nms_per_class(boxes: np.ndarray, scores: np.ndarray, labels: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Non-maximum suppression within each label: indices of the kept boxes, best score first.

    Boxes of different labels never suppress each other (a mug on a plate keeps both).
    """
    boxes = _boxes(boxes, "boxes")
    scores = np.asarray(scores, dtype=float).reshape(-1)
    labels = np.asarray(labels).reshape(-1)
    if not (scores.shape[0] == labels.shape[0] == boxes.shape[0]):
        raise ValidationError(f"boxes, scores and labels must have the same length, got {boxes.shape[0]}, "
                              f"{scores.shape[0]} and {labels.shape[0]}")
    keep = [idx[nms(boxes[idx], scores[idx], iou_threshold)] for idx in
            (np.flatnonzero(labels == lab) for lab in np.unique(labels))]
    if not keep:
        return np.zeros(0, dtype=int)
    kept = np.concatenate(keep)
    return kept[np.argsort(-scores[kept], kind="stable")]


def select_class_detections(
    scores: np.ndarray, boxes: np.ndarray, queries: np.ndarray, threshold: float, iou_threshold: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The detections of a set of text queries: each box's best query among ``queries``, thresholded, NMS'd.

    Parameters
    ----------
    scores : ndarray, shape (N, Q)
        Per box and query, the detector's score in [0, 1].
    boxes : ndarray, shape (N, 4)
    queries : ndarray of int, shape (K,)
        Which columns of ``scores`` compete (e.g. the object classes, or the person alone).
    threshold : float
        A detection needs a score ``>= threshold``.
    iou_threshold : float
        Per-query non-maximum suppression.

    Returns
    -------
    labels : ndarray of int, shape (D,)
        Column of ``scores`` (query index) of each detection.
    det_scores : ndarray, shape (D,)
    det_boxes : ndarray, shape (D, 4)
        Best score first.
    """
    scores = np.asarray(scores, dtype=float)
    boxes = _boxes(boxes, "boxes")
    queries = np.asarray(queries, dtype=int).reshape(-1)
    if scores.ndim != 2 or scores.shape[0] != boxes.shape[0]:
        raise ValidationError(f"scores must have shape (boxes, queries) = ({boxes.shape[0]}, Q), got {scores.shape}")
    if queries.size == 0 or boxes.shape[0] == 0:
        return np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 4))
    sub = scores[:, queries]
    best = np.argmax(sub, axis=1)
    best_score = sub[np.arange(sub.shape[0]), best]
    ok = np.flatnonzero(best_score >= threshold)
    labels, s, b = queries[best[ok]], best_score[ok], boxes[ok]
    keep = nms_per_class(b, s, labels, iou_threshold)
    return labels[keep], s[keep], b[keep]


def confirm_people(rgb_boxes: np.ndarray, depth_boxes: np.ndarray, min_iou: float) -> np.ndarray:
    """Which RGB person boxes (N, 4) a depth-image person box (M, 4) overlaps by at least ``min_iou`` (IoU).

    A picture of a person, a mirror image or a person-shaped pattern is detected in RGB but is flat in
    depth; requiring a second detection on the depth image removes such false positives.

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    rgb_boxes = _boxes(rgb_boxes, "rgb_boxes")
    depth_boxes = _boxes(depth_boxes, "depth_boxes")
    if rgb_boxes.shape[0] == 0 or depth_boxes.shape[0] == 0:
        return np.zeros(rgb_boxes.shape[0], dtype=bool)
    return box_iou(rgb_boxes, depth_boxes).max(axis=1) >= min_iou


def depth_to_rgb(depth: np.ndarray, percentiles: tuple[float, float] = (1.0, 99.0)) -> np.ndarray:
    """A metric depth image as an 8-bit 3-channel picture for an RGB detector.

    Valid returns are contrast-scaled between the given percentiles of their depths, near = bright
    (255) and far = dark (1); pixels without a return are black (0).

    Parameters
    ----------
    depth : ndarray, shape (H, W)
        Metres; 0 or non-finite = no return.
    percentiles : (float, float)

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)
    """
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValidationError(f"depth must be a 2-D image, got shape {d.shape}")
    valid = valid_depth_mask(d)
    out = np.zeros(d.shape, dtype=np.uint8)
    if np.any(valid):
        z = d[valid]
        lo, hi = np.percentile(z, percentiles)
        span = max(float(hi - lo), 1e-6)
        scaled = 1.0 - np.clip((z - lo) / span, 0.0, 1.0)  # near = 1
        out[valid] = (1.0 + 254.0 * scaled).round().astype(np.uint8)
    return np.repeat(out[:, :, None], 3, axis=2)


def clip_boxes(boxes: np.ndarray, height: int, width: int) -> np.ndarray:
    """Boxes (N, 4) clipped to the image ``[0, width] x [0, height]``."""
    b = _boxes(boxes, "boxes").copy()
    b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0.0, float(width))
    b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0.0, float(height))
    return b


def box_window(box: np.ndarray, height: int, width: int) -> tuple[slice, slice] | None:
    """The pixel rows and columns a box covers (every pixel it touches), or None when it covers none."""
    x0, y0, x1, y1 = (float(v) for v in np.asarray(box, dtype=float).reshape(4))
    c0, r0 = max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0)
    c1, r1 = min(int(np.ceil(x1)), width), min(int(np.ceil(y1)), height)
    if c1 <= c0 or r1 <= r0:
        return None
    return slice(r0, r1), slice(c0, c1)


def box_mask(box: np.ndarray, height: int, width: int) -> tuple[tuple[slice, slice], np.ndarray] | None:
    """The box as a mask: its window and an all-True mask of the window's shape (None if it covers no pixel)."""
    window = box_window(box, height, width)
    if window is None:
        return None
    rows, cols = window
    return window, np.ones((rows.stop - rows.start, cols.stop - cols.start), dtype=bool)

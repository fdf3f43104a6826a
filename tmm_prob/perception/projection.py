"""Mask + depth -> 3-D: back-projection, outlier rejection, robust centroid and an honest covariance.

The pipeline of :func:`project_mask` for one instance mask:

1. **Erode** the mask by ``erode_px`` pixels (mask edges are where a real
   segmenter bleeds onto the background and where mixed depth pixels live);
   a mask too small or thin to survive it (fewer than ``min_points`` or
   ``erode_min_keep`` of its pixels left) is eroded less, down to not at all.  Image borders do
   not erode (the object continues outside the image).
2. **Invalid depth** is dropped: 0 (no return), non-finite, or outside
   ``[min_depth_m, max_depth_m]``.
3. **Depth outliers** are dropped (:func:`depth_inliers`): the mask's depths
   are split at discontinuities (a jump of more than ``outlier_gap_m`` between
   consecutive sorted depths) and only the largest surface is kept —
   background or an occluder seen through a sloppy mask edge, and flying
   pixels.
4. The **centroid** is the mean of the inlier points: after the robust
   rejection the mean is an unbiased estimate of the visible surface's mean.
5. The **covariance** (camera frame) has four parts:

   * depth noise of the sensor, ``sigma_z = a + b z²`` along the viewing ray,
     averaged over at most ``independent_depth_samples`` pixels (depth errors
     of neighbouring pixels are correlated in real sensors, so averaging
     ``N`` pixels does not shrink the error by ``sqrt(N)``);
   * the standard error of the mean, ``S / N`` (``S`` the point scatter);
   * the partial-view term ``extent_scale² S``: the visible surface's centroid
     is not the object's centre, by up to a fraction of the visible extent
     (occlusion and truncation cut the visible part unevenly);
   * the depth-of-object term along the viewing ray,
     ``(ray_extent_scale * s_lat)²``, ``s_lat`` the lateral RMS spread of the
     points: the camera sees only the front of the object, whose centre lies
     about half the object's depth behind the surface, and objects are about
     as deep as they are wide;
   * an isotropic partial-view term ``(partial_view_scale * r)²``, ``r`` the
     object's radius (a class prior where known, else twice the visible
     spread): seen from above or half hidden, the centre may lie below or
     beside the visible part.

   plus a floor ``min_sigma_m²`` so the matrix is always positive definite.

The world-frame mean and covariance follow by first-order propagation with
the camera pose covariance (:func:`~tmm_prob.perception.camera.propagate_to_world`).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..observation import Frame, Observation
from ..world.geometry import CameraIntrinsics
from .base import frame_pose_cov, valid_depth_mask
from .camera import propagate_to_world, range_sigma_m

__all__ = [
    "ProjectionParams",
    "MaskProjection",
    "project_mask",
    "depth_inliers",
    "measurement_covariance",
    "observation_from_projection",
    "erode_mask",
    "MaskDetection",
    "locate_detections",
]


@dataclass(frozen=True)
class ProjectionParams:
    """How masks and depth become 3-D points with covariances (see the module docstring).

    Attributes
    ----------
    erode_px : int
        Mask erosion before back-projection, pixels (default 1).
    erode_min_keep : float
        Erosion is reduced (down to none) until it keeps at least this fraction of the
        mask's valid pixels (default 0.4): eroding a thin band — a plate seen at a grazing
        angle — would leave an unrepresentative sliver.
    min_points : int
        Fewest inlier depth pixels for an observation (default 10).
    outlier_gap_m : float
        A jump of more than ``outlier_gap_m + outlier_gap_rel * z + 3 sigma_z`` between
        consecutive sorted depths splits the mask into surfaces; the largest is kept,
        metres (default 0.08).
    outlier_gap_rel : float
        The range-proportional part of that jump (default 0.05): neighbouring pixel rows of
        a surface seen at a grazing angle ``a`` differ by ``z * pixel_angle / tan(a)``, so
        surfaces seen more obliquely than ``atan(pixel_angle / outlier_gap_rel)`` (about 4
        degrees at 320 pixels over 60 degrees) may be split.
    min_depth_m, max_depth_m : float
        Usable depth range of the sensor, metres (defaults 0.1 and 8.0).
    depth_sigma_base_m : float
        ``a`` of the sensor depth noise ``sigma_z = a + b z²``, metres (default 0.0015).
    depth_sigma_quad_per_m : float
        ``b`` of that model, 1/metre (default 0.0019, the Kinect fit of Nguyen et al. 2012).
    independent_depth_samples : int
        Cap on the number of pixels whose depth errors average out (default 16).
    extent_scale : float
        Partial-view term: fraction of the point scatter added to the covariance (default 0.5).
    ray_extent_scale : float
        Object-depth term along the viewing ray, in units of the lateral RMS spread (default 1.5).
    partial_view_scale : float
        Isotropic partial-view term: ``(partial_view_scale * r)²`` with ``r`` the larger of
        the object's radius (a class prior, where known) and twice the visible points'
        largest RMS spread (default 0.5).  Seen from above or half hidden behind another
        object, the centre can lie off the visible part in any direction.
    min_sigma_m : float
        Isotropic floor of the measurement 1-sigma, metres (default 0.005).
    """

    erode_px: int = 1
    erode_min_keep: float = 0.4
    min_points: int = 10
    outlier_gap_m: float = 0.08
    outlier_gap_rel: float = 0.05
    min_depth_m: float = 0.1
    max_depth_m: float = 8.0
    depth_sigma_base_m: float = 0.0015
    depth_sigma_quad_per_m: float = 0.0019
    independent_depth_samples: int = 16
    extent_scale: float = 0.5
    ray_extent_scale: float = 1.5
    partial_view_scale: float = 0.5
    min_sigma_m: float = 0.005

    def __post_init__(self) -> None:
        for name in ("erode_px",):
            if getattr(self, name) < 0:
                raise ValidationError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("min_points", "independent_depth_samples"):
            if getattr(self, name) < 1:
                raise ValidationError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("max_depth_m", "min_sigma_m"):
            if not getattr(self, name) > 0:
                raise ValidationError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("outlier_gap_m", "outlier_gap_rel", "min_depth_m", "depth_sigma_base_m", "depth_sigma_quad_per_m",
                     "extent_scale", "ray_extent_scale", "partial_view_scale"):
            if not getattr(self, name) >= 0:
                raise ValidationError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.erode_min_keep <= 1.0:
            raise ValidationError(f"erode_min_keep must be in [0, 1], got {self.erode_min_keep!r}")
        if self.min_depth_m >= self.max_depth_m:
            raise ValidationError(
                f"min_depth_m must be < max_depth_m, got {self.min_depth_m!r} and {self.max_depth_m!r}"
            )

    def depth_sigma(self, z_m: np.ndarray | float) -> np.ndarray:
        """The assumed depth noise 1-sigma at depth ``z_m``, metres."""
        return range_sigma_m(z_m, self.depth_sigma_base_m, self.depth_sigma_quad_per_m)


@dataclass
class MaskProjection:
    """The camera-frame 3-D measurement of one mask.

    Attributes
    ----------
    point_cam : ndarray, shape (3,)
        Robust centroid of the visible surface, metres, camera frame.
    cov_cam : ndarray, shape (3, 3)
        Its measurement covariance, m², camera frame.
    n_points : int
        Inlier depth pixels.
    n_rejected : int
        Mask pixels dropped (eroded, invalid depth, depth outliers).
    area_px : int
        Mask pixels before any rejection.
    points_cam : ndarray, shape (n_points, 3)
        The inlier points (camera frame).
    """

    point_cam: np.ndarray
    cov_cam: np.ndarray
    n_points: int
    n_rejected: int
    area_px: int
    points_cam: np.ndarray


def erode_mask(mask: np.ndarray, iterations: int, image_border: tuple[bool, bool, bool, bool] = (True,) * 4) -> np.ndarray:
    """Binary erosion (4-connected) that does not erode at the image border.

    Parameters
    ----------
    mask : ndarray of bool, shape (h, w)
    iterations : int
        Pixels to erode.
    image_border : (top, bottom, left, right) of bool
        Which sides of ``mask`` are the image border (there the object is assumed to continue).
    """
    if iterations <= 0 or mask.size == 0:
        return mask.copy()
    from scipy import ndimage

    n = int(iterations)
    padded = np.pad(mask, n, mode="constant", constant_values=False)
    top, bottom, left, right = image_border
    h, w = mask.shape
    if top:
        padded[:n, n:n + w] = mask[0]
    if bottom:
        padded[n + h:, n:n + w] = mask[-1]
    if left:
        padded[:, :n] = padded[:, n:n + 1]
    if right:
        padded[:, n + w:] = padded[:, n + w - 1:n + w]
    eroded = ndimage.binary_erosion(padded, iterations=n, border_value=0)
    return eroded[n:n + h, n:n + w]


def project_mask(
    depth: np.ndarray,
    mask: np.ndarray,
    camera: CameraIntrinsics,
    params: ProjectionParams = ProjectionParams(),
    window: tuple[slice, slice] | None = None,
    stats: Counter | None = None,
    object_radius_m: float | None = None,
) -> MaskProjection | None:
    """Back-project the depth pixels of a mask to a robust 3-D centroid with a covariance (camera frame).

    Parameters
    ----------
    depth : ndarray, shape (H, W)
        Metric z-depth, metres; 0 or non-finite = no return.
    mask : ndarray of bool, shape (H, W), or the shape of ``window``
        The instance's pixels.
    camera : CameraIntrinsics
    params : ProjectionParams
    window : (slice, slice), optional
        Row and column slices of ``depth`` that ``mask`` covers (a bounding box); the
        whole image when None.
    stats : Counter, optional
        Incremented by ``object_empty_mask`` / ``object_too_few_depth_points`` when no
        projection is possible, and ``projection_erosion_fallback``.
    object_radius_m : float, optional
        Typical radius of the detected class (a prior), metres; sizes the partial-view term.

    Returns
    -------
    MaskProjection or None
        None when fewer than ``params.min_points`` inliers remain.
    """
    stats = stats if stats is not None else Counter()
    H, W = camera.height, camera.width
    if window is None:
        window = (slice(0, H), slice(0, W))
    rows, cols = window
    r0, r1, _ = rows.indices(H)
    c0, c1, _ = cols.indices(W)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (r1 - r0, c1 - c0):
        raise ValidationError(f"mask must have shape {(r1 - r0, c1 - c0)} (the window), got {mask.shape}")
    area = int(np.count_nonzero(mask))
    if area == 0:
        stats["object_empty_mask"] += 1
        return None
    d = np.asarray(depth)[r0:r1, c0:c1]
    valid = valid_depth_mask(d, params.min_depth_m, params.max_depth_m)
    use = mask
    border = (r0 == 0, r1 == H, c0 == 0, c1 == W)
    need = max(params.min_points, params.erode_min_keep * np.count_nonzero(mask & valid))
    for n_erode in range(params.erode_px, 0, -1):  # erode as much as the mask allows
        eroded = erode_mask(mask, n_erode, border)
        if np.count_nonzero(eroded & valid) >= need:
            use = eroded
            break
    if params.erode_px > 0 and use is mask:
        stats["projection_erosion_fallback"] += 1
    sel = use & valid
    if np.count_nonzero(sel) < params.min_points:
        stats["object_too_few_depth_points"] += 1
        return None
    vv, uu = np.nonzero(sel)
    z = d[vv, uu].astype(float)
    keep = depth_inliers(z, params)
    if np.count_nonzero(keep) < params.min_points:
        stats["object_too_few_depth_points"] += 1
        return None
    pts = camera.backproject(uu[keep] + c0 + 0.5, vv[keep] + r0 + 0.5, z[keep])
    n = pts.shape[0]
    centroid = pts.mean(axis=0)
    cov = measurement_covariance(pts, centroid, params, object_radius_m)
    return MaskProjection(centroid, cov, n, area - n, area, pts)


def depth_inliers(z: np.ndarray, params: ProjectionParams = ProjectionParams()) -> np.ndarray:
    """Boolean mask of the depths (N,) that belong to the object's surface.

    Depth discontinuities: the sorted depths are split wherever two consecutive values differ by more than
    ``outlier_gap_m + outlier_gap_rel z + 3 sigma_z``; the largest cluster (the nearer one on a
    tie) is the object — a continuous surface, however oblique, has no such
    gap, while background or an occluder seen through the mask edge does.
    Flying pixels (mixed depths between an object and its background) are
    sparse in depth, so they fall into small clusters of their own and are
    dropped too.  No bound around the median is applied: an oblique surface
    has a wide, legitimate depth spread.
    """
    z = np.asarray(z, dtype=float)
    order = np.argsort(z, kind="stable")
    zs = z[order]
    keep = np.zeros(z.shape, dtype=bool)
    if zs.size == 0:
        return keep
    gap = params.outlier_gap_m + params.outlier_gap_rel * zs[:-1] + 3.0 * params.depth_sigma(zs[:-1])
    cuts = np.flatnonzero(np.diff(zs) > gap) + 1
    bounds = np.concatenate([[0], cuts, [zs.size]])
    sizes = np.diff(bounds)
    best = int(np.argmax(sizes))  # argmax takes the first (nearest) on ties
    cluster = order[bounds[best]:bounds[best + 1]]
    keep[cluster] = True
    return keep


def measurement_covariance(
    points: np.ndarray, centroid: np.ndarray, params: ProjectionParams, object_radius_m: float | None = None
) -> np.ndarray:
    """Camera-frame covariance (3, 3) of a surface centroid (the terms of the module docstring)."""
    n = points.shape[0]
    diff = points - centroid
    S = diff.T @ diff / max(n - 1, 1)
    rng = float(np.linalg.norm(centroid))
    ray = centroid / rng
    rr = np.outer(ray, ray)
    # depth noise acts along the pixel rays; a z-error dz moves a point by dz * |p| / z along its ray
    s_ray = float(params.depth_sigma(centroid[2])) * rng / max(centroid[2], 1e-6)
    cov = rr * s_ray**2 / min(n, params.independent_depth_samples)
    cov = cov + S / n + params.extent_scale**2 * S
    P = np.eye(3) - rr
    lateral_var = float(np.trace(P @ S @ P)) / 2.0
    cov = cov + rr * params.ray_extent_scale**2 * lateral_var
    radius = max(float(object_radius_m or 0.0), 2.0 * float(np.sqrt(max(np.linalg.eigvalsh(S)[-1], 0.0))))
    cov = cov + np.eye(3) * (params.partial_view_scale * radius) ** 2
    cov = cov + np.eye(3) * params.min_sigma_m**2
    return 0.5 * (cov + cov.T)


def observation_from_projection(
    projection: MaskProjection,
    cls: str,
    T_world_cam: np.ndarray,
    pose_cov: np.ndarray | None,
    t: float,
    score: float = 1.0,
    source_id: str | None = None,
) -> Observation:
    """The :class:`~tmm_prob.observation.Observation` of a projected mask: camera-frame and world-frame parts.

    ``mean``/``cov`` are the first-order world-frame propagation including
    the pose covariance; ``point_cam``/``cov_cam``/``T_world_cam``/``pose_cov``
    keep the raw measurement for estimators that model the pose themselves
    (a bearing-range factor).
    """
    T = np.asarray(T_world_cam, dtype=float)
    C = None if pose_cov is None else np.asarray(pose_cov, dtype=float)
    mean, cov = propagate_to_world(projection.point_cam, projection.cov_cam, T, C)
    return Observation(
        cls=cls,
        mean=mean,
        cov=cov,
        score=float(score),
        t=float(t),
        point_cam=projection.point_cam.copy(),
        cov_cam=projection.cov_cam.copy(),
        T_world_cam=T.copy(),
        pose_cov=None if C is None else C.copy(),
        n_points=int(projection.n_points),
        source_id=source_id,
    )


@dataclass
class MaskDetection:
    """A 2-D detection with its mask — what any detector + segmenter back end produces.

    Attributes
    ----------
    cls : str
        Detected class.
    mask : ndarray of bool, shape (H, W) or the shape of ``window``
    score : float
        Detector confidence in [0, 1].
    window : (slice, slice), optional
        Bounding box of ``mask`` in the image (None: ``mask`` is full-size).
    source_id : str, optional
        Ground-truth instance behind it (simulator diagnostics only).
    object_radius_m : float, optional
        Typical radius of the class (prior), for the partial-view covariance term.
    """

    cls: str
    mask: np.ndarray
    score: float = 1.0
    window: tuple[slice, slice] | None = None
    source_id: str | None = None
    object_radius_m: float | None = None


def locate_detections(
    frame: Frame,
    detections: list[MaskDetection],
    params: ProjectionParams = ProjectionParams(),
    depth: np.ndarray | None = None,
    stats: Counter | None = None,
) -> list[Observation]:
    """Locate 2-D mask detections in 3-D: one :class:`~tmm_prob.observation.Observation` per locatable detection.

    The shared step of every back end (ground truth, noise model, learned):
    each mask goes through :func:`project_mask` on the frame's depth (or
    ``depth``, e.g. a corrupted copy) and :func:`observation_from_projection`
    with the frame's pose and pose covariance.  Detections without enough
    valid depth are left out and counted in ``stats``.  The frame is assumed
    screened (:func:`~tmm_prob.perception.base.screen_frame`).
    """
    depth = np.asarray(frame.depth if depth is None else depth)
    T = np.asarray(frame.T_world_cam, dtype=float)
    C = frame_pose_cov(frame)
    out = []
    for det in detections:
        proj = project_mask(depth, det.mask, frame.camera, params, det.window, stats, det.object_radius_m)
        if proj is not None:
            out.append(observation_from_projection(proj, det.cls, T, C, frame.t, det.score, det.source_id))
    return out

"""Person sightings from 2-D keypoints and the depth image: position, gaze, covariances.

The pipeline a real robot runs (and the ground-truth back end runs on the
simulator's true keypoints projected into the image):

1. 2-D COCO-17 keypoints with a visibility flag — from a pose network, or
   the true 3-D keypoints projected with :func:`project_keypoints`, which
   keeps only those in the image and not occluded (the depth image at the
   keypoint's pixel is not nearer than the keypoint by more than
   ``occlusion_tol_m``).
2. **Lifting** (:func:`lift_keypoints`): the median depth of the person's
   pixels (the person mask where one exists, else the nearest surface) in a
   small window around each keypoint, back-projected through the pixel.
   Body joints (shoulders, hips, ...) lie inside the body, so a joint is
   moved ``joint_depth_offset_m`` further along its ray; face keypoints lie
   on the surface.
3. **Gaze** = normal of the plane through the shoulders and hips (at least
   three of the four), its sign fixed by handedness (the person's left is
   ``up x forward``) or, when that is degenerate, by the face (the nose is in
   front of the torso).  With no torso plane the head direction (nose minus
   the ears, in the floor plane) is a fallback with a larger sigma; with
   neither, the sighting carries the position only (gaze NaN, sigma inf).
4. **Position** = centre of the torso joints (shoulders, hips); a joint whose
   partner is hidden is moved across the body by a typical half spacing.
   Covariances: per keypoint, lateral ``z * keypoint_sigma_px / f`` and
   along the ray the sensor depth noise plus the body-depth uncertainty;
   then the camera pose covariance, propagated to first order.  The gaze
   sigma is the first-order propagation of the torso keypoint covariances
   through the plane normal (numerical Jacobian), the camera's yaw
   uncertainty and a model term (``gaze_model_sigma_rad``: torso vs gaze).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..observation import PersonSighting
from ..world.geometry import CameraIntrinsics, invert_pose, transform_points
from .base import valid_depth_mask
from .camera import propagate_to_world, range_sigma_m

__all__ = [
    "PersonParams",
    "COCO_KEYPOINTS",
    "LEFT_SHOULDER",
    "RIGHT_SHOULDER",
    "LEFT_HIP",
    "RIGHT_HIP",
    "project_keypoints",
    "lift_keypoints",
    "torso_gaze",
    "refine_torso_joints",
    "sighting_from_keypoints",
]

#: COCO-17 keypoint names in order.
COCO_KEYPOINTS = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)
NOSE, LEFT_EYE, RIGHT_EYE, LEFT_EAR, RIGHT_EAR = 0, 1, 2, 3, 4
LEFT_SHOULDER, RIGHT_SHOULDER, LEFT_HIP, RIGHT_HIP = 5, 6, 11, 12
TORSO = (LEFT_SHOULDER, RIGHT_SHOULDER, LEFT_HIP, RIGHT_HIP)
FACE = (NOSE, LEFT_EYE, RIGHT_EYE, LEFT_EAR, RIGHT_EAR)
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class PersonParams:
    """How person keypoints become a sighting (see the module docstring).

    Attributes
    ----------
    min_keypoints : int
        Fewest lifted keypoints for a sighting (default 5).
    min_torso_keypoints : int
        Fewest lifted shoulder/hip keypoints for the torso-plane gaze (3 or 4; default 3).
    occlusion_tol_m : float
        A keypoint is occluded when the depth image at its pixel is nearer than the
        keypoint by more than this, metres (default 0.2: joints lie ~0.1 m inside the body).
    face_occlusion_tol_m : float
        The same for the face keypoints (nose, eyes, ears), which lie on the surface, metres
        (default 0.05).
    depth_window_px : int
        Half-size of the window around a keypoint whose depth is sampled, pixels (default 2).
    nearest_surface_tol_m : float
        Without a person mask, the window's pixels within this of its nearest depth are
        taken as the person, metres (default 0.15).
    keypoint_sigma_px : float
        Assumed 1-sigma error of the 2-D keypoints, pixels (default 2.0).
    joint_depth_offset_m : float
        How far a body joint lies behind the visible surface along the ray, metres (default 0.08).
    body_depth_sigma_m : float
        1-sigma uncertainty of that offset, metres (default 0.05).
    depth_sigma_base_m, depth_sigma_quad_per_m : float
        Sensor depth noise ``a + b z²`` assumed for the covariances (defaults as
        :class:`~tmm_prob.perception.projection.ProjectionParams`).
    gaze_model_sigma_rad : float
        How far the gaze may differ from the torso normal, radians (default 0.15).
    head_gaze_sigma_rad : float
        1-sigma of the head-direction fallback gaze, radians (default 0.5).
    allow_head_gaze : bool
        Use the head-direction fallback when the torso plane is not available (default True).
    torso_height_m : float
        Shoulder-to-hip height; a quarter of it is the vertical 1-sigma added to the position
        when not all four torso joints are seen (default 0.5).
    torso_half_width_m, torso_half_depth_m : float
        Semi-axes of the elliptic torso cross-section used to place the shoulder and hip
        joints behind the visible surface, metres (defaults 0.2 and 0.11, an adult's chest).
    torso_refine_iterations : int
        Iterations of that model-based refinement (0 = constant ``joint_depth_offset_m``; default 3).
    ear_nose_angle_deg : float
        Angle the ear-to-nose vector is turned towards the ear's side to give the facing
        direction, for the head fallback with one ear visible, degrees.  Anatomically about
        40, but in the side views where this fallback is used the nose lies on the silhouette
        and its depth is the cheek's, so the measured vector already points nearly forward
        (default 0).
    position_only : bool
        With enough keypoints but no gaze (no torso plane, no head), still report the
        position, with ``gaze`` all NaN and ``gaze_sigma_rad`` infinite (default True;
        counted as ``person_no_gaze``).
    """

    min_keypoints: int = 5
    min_torso_keypoints: int = 3
    occlusion_tol_m: float = 0.16
    face_occlusion_tol_m: float = 0.05
    depth_window_px: int = 2
    nearest_surface_tol_m: float = 0.15
    keypoint_sigma_px: float = 2.0
    joint_depth_offset_m: float = 0.08
    body_depth_sigma_m: float = 0.05
    depth_sigma_base_m: float = 0.0015
    depth_sigma_quad_per_m: float = 0.0019
    gaze_model_sigma_rad: float = 0.15
    head_gaze_sigma_rad: float = 0.5
    allow_head_gaze: bool = True
    torso_height_m: float = 0.5
    torso_half_width_m: float = 0.2
    torso_half_depth_m: float = 0.11
    torso_refine_iterations: int = 3
    ear_nose_angle_deg: float = 0.0
    position_only: bool = True

    def occlusion_tolerances(self) -> np.ndarray:
        """Per-keypoint occlusion tolerance (17,), metres: face keypoints on the surface, joints inside."""
        tol = np.full(17, self.occlusion_tol_m)
        tol[list(FACE)] = self.face_occlusion_tol_m
        return tol

    def __post_init__(self) -> None:
        if not 3 <= self.min_torso_keypoints <= 4:
            raise ValidationError(f"min_torso_keypoints must be 3 or 4, got {self.min_torso_keypoints!r}")
        if self.min_keypoints < 1:
            raise ValidationError(f"min_keypoints must be >= 1, got {self.min_keypoints!r}")
        if self.torso_refine_iterations < 0:
            raise ValidationError(f"torso_refine_iterations must be >= 0, got {self.torso_refine_iterations!r}")
        if self.depth_window_px < 0:
            raise ValidationError(f"depth_window_px must be >= 0, got {self.depth_window_px!r}")
        for name in ("occlusion_tol_m", "face_occlusion_tol_m", "nearest_surface_tol_m", "keypoint_sigma_px", "joint_depth_offset_m",
                     "body_depth_sigma_m", "depth_sigma_base_m", "depth_sigma_quad_per_m",
                     "gaze_model_sigma_rad", "head_gaze_sigma_rad", "torso_height_m", "torso_half_width_m",
                     "torso_half_depth_m", "ear_nose_angle_deg"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValidationError(f"{name} must be finite and >= 0, got {value!r}")


def project_keypoints(
    keypoints_world: np.ndarray,
    camera: CameraIntrinsics,
    T_world_cam: np.ndarray,
    depth: np.ndarray,
    occlusion_tol_m: float | np.ndarray = 0.16,
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates of true 3-D keypoints and which of them the camera sees.

    Parameters
    ----------
    keypoints_world : ndarray, shape (K, 3)
        World frame, metres; NaN rows are never visible.
    camera, T_world_cam
        The camera.
    depth : ndarray, shape (H, W)
        Metric z-depth; a keypoint is occluded when the depth at its pixel is nearer
        than the keypoint by more than ``occlusion_tol_m`` (metres; a scalar or one per
        keypoint, see :meth:`PersonParams.occlusion_tolerances`), and unverifiable (not
        visible) when that pixel has no return.

    Returns
    -------
    uv : ndarray, shape (K, 2)
        Continuous pixel coordinates (NaN behind the camera).
    visible : ndarray of bool, shape (K,)
    """
    kp = np.asarray(keypoints_world, dtype=float).reshape(-1, 3)
    finite = np.all(np.isfinite(kp), axis=1)
    pc = transform_points(invert_pose(T_world_cam), np.where(finite[:, None], kp, 0.0))
    uv, z = camera.project(pc)
    visible = finite & (z > 0) & camera.in_image(uv)
    idx = np.flatnonzero(visible)
    if idx.size:
        col = np.floor(uv[idx, 0]).astype(int)
        row = np.floor(uv[idx, 1]).astype(int)
        d = np.asarray(depth, dtype=float)[row, col]
        tol = np.broadcast_to(np.asarray(occlusion_tol_m, dtype=float), (kp.shape[0],))[idx]
        ok = valid_depth_mask(d) & (d >= z[idx] - tol)
        visible[idx] = ok
    uv[~finite] = np.nan
    return uv, visible


def lift_keypoints(
    uv: np.ndarray,
    visible: np.ndarray,
    depth: np.ndarray,
    camera: CameraIntrinsics,
    params: PersonParams = PersonParams(),
    person_mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame 3-D keypoints and covariances from 2-D keypoints and the depth image.

    Parameters
    ----------
    uv : ndarray, shape (K, 2)
        Pixel coordinates (column, row), continuous.
    visible : ndarray of bool, shape (K,)
    depth : ndarray, shape (H, W)
    camera : CameraIntrinsics
    params : PersonParams
    person_mask : ndarray of bool, shape (H, W), optional
        The person's pixels; depth is sampled only there when given.

    Returns
    -------
    points_cam : ndarray, shape (K, 3)
        Metres, camera frame; NaN rows where a keypoint could not be lifted.
    covs_cam : ndarray, shape (K, 3, 3)
        Per-keypoint covariance, m² (NaN where not lifted).
    """
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    K = uv.shape[0]
    pts = np.full((K, 3), np.nan)
    covs = np.full((K, 3, 3), np.nan)
    D = np.asarray(depth, dtype=float)
    H, W = D.shape
    r = params.depth_window_px
    f = 0.5 * (camera.fx + camera.fy)
    for k in np.flatnonzero(np.asarray(visible, dtype=bool)):
        u, v = uv[k]
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        col, row = int(np.floor(u)), int(np.floor(v))
        if not (0 <= col < W and 0 <= row < H):
            continue
        rs, cs = slice(max(row - r, 0), min(row + r + 1, H)), slice(max(col - r, 0), min(col + r + 1, W))
        win = D[rs, cs]
        ok = valid_depth_mask(win)
        if person_mask is not None:
            ok &= person_mask[rs, cs]
        if not np.any(ok):
            continue
        z = win[ok]
        if person_mask is None:
            z = z[z <= z.min() + params.nearest_surface_tol_m]
        zm = float(np.median(z))
        p = camera.backproject(u, v, zm)
        rng = float(np.linalg.norm(p))
        ray = p / rng
        joint = k not in FACE
        if joint:
            p = p + params.joint_depth_offset_m * ray
        s_lat = zm * params.keypoint_sigma_px / f
        s_depth = float(range_sigma_m(zm, params.depth_sigma_base_m, params.depth_sigma_quad_per_m)) * rng / zm
        s_ray2 = s_depth**2 + (params.body_depth_sigma_m**2 if joint else 0.0) + s_lat**2
        rr = np.outer(ray, ray)
        pts[k] = p
        covs[k] = s_lat**2 * (np.eye(3) - rr) + s_ray2 * rr
    return pts, covs


def _heading_of(normal: np.ndarray) -> float:
    return float(np.arctan2(normal[1], normal[0]))


def torso_gaze(points_world: np.ndarray) -> np.ndarray | None:
    """Unit normal (3,) of the plane through the visible shoulders and hips, pointing forward.

    Parameters
    ----------
    points_world : ndarray, shape (17, 3)
        COCO-17 keypoints, world frame, NaN rows where not seen.

    Returns
    -------
    ndarray, shape (3,), or None
        None with fewer than three torso keypoints or a degenerate (collinear) set.
    """
    P = np.asarray(points_world, dtype=float)
    idx = [k for k in TORSO if np.all(np.isfinite(P[k]))]
    if len(idx) < 3:
        return None
    Q = P[idx]
    c = Q.mean(axis=0)
    _, s, Vt = np.linalg.svd(Q - c)
    if s[1] < 1e-3:  # collinear: no plane
        return None
    n = Vt[2]
    # handedness: the person's left minus right, from whichever pairs are visible
    lr = []
    for left, right in ((LEFT_SHOULDER, RIGHT_SHOULDER), (LEFT_HIP, RIGHT_HIP)):
        if left in idx and right in idx:
            lr.append(P[left] - P[right])
    forward_hint = np.zeros(3)
    if lr:
        L = np.mean(lr, axis=0)
        forward_hint = np.array([L[1], -L[0], 0.0])  # L x up
    if abs(float(forward_hint @ n)) < 0.3 * float(np.linalg.norm(forward_hint)) or not lr:
        face = [k for k in FACE if np.all(np.isfinite(P[k]))]
        if face:
            forward_hint = P[face].mean(axis=0) - c
    if float(forward_hint @ n) < 0.0:
        n = -n
    return n / np.linalg.norm(n)


def _head_gaze(points_world: np.ndarray, ear_nose_angle_deg: float = 45.0) -> np.ndarray | None:
    """Floor-plane head direction (fallback gaze): nose minus mid-ears, or the ear-to-nose vector turned
    by ``ear_nose_angle_deg`` towards the ear's side when one ear is seen."""
    P = points_world
    if not np.all(np.isfinite(P[NOSE])):
        return None
    ok = [np.all(np.isfinite(P[k])) for k in (LEFT_EAR, RIGHT_EAR)]
    if all(ok):
        g = P[NOSE] - 0.5 * (P[LEFT_EAR] + P[RIGHT_EAR])
    elif any(ok):
        ear, sign = (LEFT_EAR, 1.0) if ok[0] else (RIGHT_EAR, -1.0)
        v = P[NOSE] - P[ear]
        a = sign * np.radians(ear_nose_angle_deg)  # the left ear's vector points forward-right: turn left
        g = np.array([np.cos(a) * v[0] - np.sin(a) * v[1], np.sin(a) * v[0] + np.cos(a) * v[1], 0.0])
    else:
        return None
    g[2] = 0.0
    norm = float(np.linalg.norm(g))
    return None if norm < 1e-3 else g / norm


def refine_torso_joints(
    points_world: np.ndarray, rays_world: np.ndarray, surface_world: np.ndarray, params: PersonParams
) -> np.ndarray:
    """Place the shoulder and hip joints behind the visible surface with an elliptic torso model.

    A joint lies inside the body; how far behind the surface seen at its
    pixel depends on the torso's orientation (a far shoulder seen past the
    chest lies deeper behind it than a near one seen on the flank).  Starting
    from the current joints, each iteration estimates the torso plane, models
    the torso cross-section as an ellipse (semi-axes ``torso_half_width_m``,
    ``torso_half_depth_m``) centred on it, intersects each joint's ray with
    that ellipse, and moves the joint to ``surface + distance * ray``.

    Parameters
    ----------
    points_world : ndarray, shape (17, 3)
        Current keypoints (NaN rows where not lifted).
    rays_world : ndarray, shape (17, 3)
        Unit viewing rays of the keypoints, world frame.
    surface_world : ndarray, shape (17, 3)
        Surface points seen at the keypoints' pixels.

    Returns
    -------
    ndarray, shape (17, 3)
        The keypoints with refined torso joints.
    """
    P = np.asarray(points_world, dtype=float).copy()
    torso = [k for k in TORSO if np.all(np.isfinite(P[k]))]
    for _ in range(params.torso_refine_iterations):
        f = torso_gaze(P)
        if f is None:
            break
        fh = np.array([f[0], f[1], 0.0])
        if np.linalg.norm(fh) < 1e-6:
            break
        fh /= np.linalg.norm(fh)
        left = np.array([-fh[1], fh[0], 0.0])  # up x forward
        mids = [0.5 * (P[a] + P[b]) @ left for a, b in ((LEFT_SHOULDER, RIGHT_SHOULDER), (LEFT_HIP, RIGHT_HIP))
                if a in torso and b in torso]
        if not mids:
            break
        c_lat = float(np.mean(mids))
        new = P.copy()
        for k in torso:
            x = float(P[k] @ left) - c_lat
            a = max(params.torso_half_width_m, abs(x) + 0.01)
            b = max(params.torso_half_depth_m, 1e-3)
            d = rays_world[k]
            dx, dy = float(d @ left), float(d @ fh)
            nh = float(np.hypot(dx, dy))
            if nh < 1e-6:
                continue
            dx, dy = dx / nh, dy / nh
            A = dx * dx / a**2 + dy * dy / b**2
            B = -2.0 * x * dx / a**2
            C = x * x / a**2 - 1.0
            t = (-B + np.sqrt(max(B * B - 4.0 * A * C, 0.0))) / (2.0 * A)
            new[k] = surface_world[k] + (t / nh) * d
        P = new
    return P


def _gaze_sigma(points_world: np.ndarray, covs_world: np.ndarray, gaze: np.ndarray) -> float:
    """First-order 1-sigma of the torso-normal heading from the torso keypoint covariances (radians)."""
    idx = [k for k in TORSO if np.all(np.isfinite(points_world[k]))]
    h0 = _heading_of(gaze)
    var = 0.0
    eps = 1e-4
    for k in idx:
        J = np.zeros(3)
        for a in range(3):
            P = points_world.copy()
            P[k, a] += eps
            n = torso_gaze(P)
            if n is None:
                continue
            if float(n @ gaze) < 0:
                n = -n
            J[a] = np.angle(np.exp(1j * (_heading_of(n) - h0))) / eps
        var += float(J @ covs_world[k] @ J)
    return float(np.sqrt(var))


def _torso_centre(
    points_world: np.ndarray, torso: list[int], gaze: np.ndarray, camera_position: np.ndarray, params: PersonParams
) -> np.ndarray:
    """World (3,) centre of the torso from its visible joints, completing a missing side.

    With all four joints it is their mean.  A joint whose partner (the other
    shoulder or hip) is hidden is moved across the body by the typical half
    spacing (``0.9`` and ``0.5`` of ``torso_half_width_m`` for shoulders and
    hips): along the left axis when the gaze is known, else along the
    horizontal viewing ray (the hidden side is the far one).
    """
    P = points_world
    sides = {LEFT_SHOULDER: 1.0, RIGHT_SHOULDER: -1.0, LEFT_HIP: 1.0, RIGHT_HIP: -1.0}
    partner = {LEFT_SHOULDER: RIGHT_SHOULDER, RIGHT_SHOULDER: LEFT_SHOULDER, LEFT_HIP: RIGHT_HIP, RIGHT_HIP: LEFT_HIP}
    half = {LEFT_SHOULDER: 0.9, RIGHT_SHOULDER: 0.9, LEFT_HIP: 0.5, RIGHT_HIP: 0.5}
    left = None
    if np.all(np.isfinite(gaze)) and np.hypot(gaze[0], gaze[1]) > 1e-6:
        fh = np.array([gaze[0], gaze[1], 0.0]) / np.hypot(gaze[0], gaze[1])
        left = np.array([-fh[1], fh[0], 0.0])
    centres = []
    for k in torso:
        if partner[k] in torso:
            centres.append(P[k])  # pairs average out
            continue
        w = half[k] * params.torso_half_width_m
        if left is not None:
            centres.append(P[k] - sides[k] * w * left)
        else:
            d = P[k] - np.asarray(camera_position, dtype=float)
            d[2] = 0.0
            norm = float(np.linalg.norm(d))
            centres.append(P[k] + (w * d / norm if norm > 1e-6 else 0.0))
    return np.mean(centres, axis=0)


def sighting_from_keypoints(
    uv: np.ndarray,
    visible: np.ndarray,
    depth: np.ndarray,
    camera: CameraIntrinsics,
    T_world_cam: np.ndarray,
    pose_cov: np.ndarray | None,
    t: float,
    params: PersonParams = PersonParams(),
    person_mask: np.ndarray | None = None,
    score: float = 1.0,
    stats: Counter | None = None,
) -> PersonSighting | None:
    """A :class:`~tmm_prob.observation.PersonSighting` from 2-D keypoints lifted with the depth image.

    Parameters
    ----------
    uv : ndarray, shape (17, 2)
        COCO-17 keypoints, pixel coordinates (column, row).
    visible : ndarray of bool, shape (17,)
        Which keypoints were detected / are unoccluded.
    depth : ndarray, shape (H, W)
    camera, T_world_cam, pose_cov
        The camera, its pose (4, 4) and pose covariance (6, 6, GTSAM order) or None.
    t : float
        Timestamp, seconds.
    params : PersonParams
    person_mask : ndarray of bool, shape (H, W), optional
    score : float
    stats : Counter, optional
        Counts ``person_too_few_keypoints`` when no sighting results, ``person_head_gaze``
        when the head-direction fallback gave the gaze, ``person_no_gaze`` when neither did
        (then the sighting has a NaN gaze and infinite ``gaze_sigma_rad``, or is dropped
        without ``params.position_only``).

    Returns
    -------
    PersonSighting or None
    """
    stats = stats if stats is not None else Counter()
    uv = np.asarray(uv, dtype=float)
    if uv.shape != (17, 2):
        raise ValidationError(f"uv must have shape (17, 2), got {uv.shape}")
    pts_c, covs_c = lift_keypoints(uv, visible, depth, camera, params, person_mask)
    lifted = np.all(np.isfinite(pts_c), axis=1)
    torso = [k for k in TORSO if lifted[k]]
    if lifted.sum() < params.min_keypoints or not torso:
        stats["person_too_few_keypoints"] += 1
        return None
    T = np.asarray(T_world_cam, dtype=float)
    R = T[:3, :3]
    pts_w = np.full((17, 3), np.nan)
    pts_w[lifted] = transform_points(T, pts_c[lifted])
    covs_w = np.einsum("ij,kjl,ml->kim", R, np.nan_to_num(covs_c), R)
    if len(torso) >= 3 and params.torso_refine_iterations > 0:
        rays_c = pts_c / np.linalg.norm(pts_c, axis=1, keepdims=True)
        rays_w = rays_c @ R.T
        surface_w = pts_w - params.joint_depth_offset_m * rays_w
        pts_w = refine_torso_joints(pts_w, rays_w, surface_w, params)
        pts_c[lifted] = transform_points(invert_pose(T), pts_w[lifted])
    gaze = torso_gaze(pts_w) if len(torso) >= params.min_torso_keypoints else None
    if gaze is not None:
        sigma = _gaze_sigma(pts_w, covs_w, gaze)
        sigma = float(np.hypot(sigma, params.gaze_model_sigma_rad))
    elif params.allow_head_gaze and (gaze := _head_gaze(pts_w, params.ear_nose_angle_deg)) is not None:
        stats["person_head_gaze"] += 1
        sigma = params.head_gaze_sigma_rad
    else:
        stats["person_no_gaze"] += 1
        if not params.position_only:
            return None
        gaze, sigma = np.full(3, np.nan), float("inf")
    if pose_cov is not None and np.isfinite(sigma):
        # the camera's rotation uncertainty (body frame) seen as a world yaw error
        C_rot_w = R @ np.asarray(pose_cov, dtype=float)[:3, :3] @ R.T
        sigma = float(np.hypot(sigma, np.sqrt(max(C_rot_w[2, 2], 0.0))))
    # position: the torso centre, propagated with the pose covariance
    centre_c = transform_points(invert_pose(T), _torso_centre(pts_w, torso, gaze, T[:3, 3], params))
    n = len(torso)
    cov_c = covs_c[torso].sum(axis=0) / n**2
    ray = centre_c / np.linalg.norm(centre_c)
    cov_c = cov_c + params.body_depth_sigma_m**2 * np.outer(ray, ray) * (1.0 - 1.0 / n)  # shared, not averaged
    if n < 4:
        # an incomplete torso shifts the centroid vertically by up to half the torso height and,
        # with one side hidden, sideways by up to the torso's half width
        up_c = R.T @ _UP
        cov_c = cov_c + (params.torso_height_m / 4.0) ** 2 * np.outer(up_c, up_c)
        cov_c = cov_c + (params.torso_half_width_m / 2.0) ** 2 * (np.eye(3) - np.outer(up_c, up_c))
    position, position_cov = propagate_to_world(centre_c, cov_c, T, pose_cov)
    eyes = [k for k in (LEFT_EYE, RIGHT_EYE) if lifted[k]]
    head_idx = eyes or ([NOSE] if lifted[NOSE] else [k for k in (LEFT_EAR, RIGHT_EAR) if lifted[k]])
    head = pts_w[head_idx].mean(axis=0) if head_idx else None
    return PersonSighting(
        t=float(t),
        position=position,
        position_cov=position_cov,
        gaze=gaze,
        gaze_sigma_rad=sigma,
        keypoints=pts_w,
        head_position=head,
        score=float(score),
    )

"""Camera model for perception: the project's pinhole intrinsics and poses, and first-order pose propagation.

The intrinsics (:class:`~tmm_prob.world.geometry.CameraIntrinsics`, from a
K matrix or from a field of view and a resolution) and the pose helpers
(OpenCV camera frame, ``T_world_cam`` maps camera points to the world) live
in :mod:`tmm_prob.world.geometry`; they are re-exported here, not duplicated.

This module adds what perception needs on top: the Jacobian of a world point
with respect to the camera pose and the camera-frame point, and the
first-order propagation of a camera-frame Gaussian to the world frame with
the localiser's pose covariance.
"""

from __future__ import annotations

import numpy as np

from ..world.geometry import CameraIntrinsics, camera_pose, camera_rotation, invert_pose, make_pose, transform_points

__all__ = [
    "CameraIntrinsics",
    "camera_pose",
    "camera_rotation",
    "invert_pose",
    "make_pose",
    "transform_points",
    "skew",
    "point_pose_jacobian",
    "propagate_to_world",
    "range_sigma_m",
]


def skew(p: np.ndarray) -> np.ndarray:
    """The cross-product matrix ``[p]x`` (3, 3) with ``[p]x @ q == np.cross(p, q)``."""
    x, y, z = np.asarray(p, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def point_pose_jacobian(T_world_cam: np.ndarray, point_cam: np.ndarray) -> np.ndarray:
    """Jacobian (3, 6) of the world point with respect to the pose tangent ``xi = (omega, v)``.

    The pose is perturbed on the right, as GTSAM's ``Pose3.retract``:
    ``T Exp(xi)``, with ``xi`` in the body (camera) frame in the order
    ``(rx, ry, rz, tx, ty, tz)``.  To first order
    ``p_w = R (p_c + omega x p_c + v) + t``, hence ``J = R [-[p_c]x, I]``.
    """
    R = np.asarray(T_world_cam, dtype=float)[:3, :3]
    return np.hstack([-R @ skew(point_cam), R])


def propagate_to_world(
    point_cam: np.ndarray, cov_cam: np.ndarray, T_world_cam: np.ndarray, pose_cov: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame mean and covariance of a camera-frame Gaussian point, pose uncertainty included.

    Parameters
    ----------
    point_cam : ndarray, shape (3,)
        Metres, OpenCV camera frame.
    cov_cam : ndarray, shape (3, 3)
        Measurement covariance in the camera frame, m².
    T_world_cam : ndarray, shape (4, 4)
    pose_cov : ndarray, shape (6, 6), or None
        Pose covariance, GTSAM ``Pose3`` tangent order, body frame; None = exact pose.

    Returns
    -------
    mean : ndarray, shape (3,)
        Metres, world frame.
    cov : ndarray, shape (3, 3)
        ``R Σ_c Rᵀ + J Σ_pose Jᵀ`` (first order), symmetrised, m².
    """
    T = np.asarray(T_world_cam, dtype=float)
    p = np.asarray(point_cam, dtype=float)
    R = T[:3, :3]
    mean = R @ p + T[:3, 3]
    cov = R @ np.asarray(cov_cam, dtype=float) @ R.T
    if pose_cov is not None:
        J = point_pose_jacobian(T, p)
        cov = cov + J @ np.asarray(pose_cov, dtype=float) @ J.T
    return mean, 0.5 * (cov + cov.T)


def range_sigma_m(z_m: np.ndarray | float, base_m: float, quad_per_m: float) -> np.ndarray:
    """Depth noise 1-sigma of a structured-light / stereo sensor, ``base_m + quad_per_m * z²`` (metres).

    The quadratic growth follows the disparity model of RGB-D sensors
    (Khoshelham & Elberink 2012; Nguyen et al. 2012 fit
    ``0.0012 + 0.0019 (z - 0.4)²`` for the Kinect).
    """
    z = np.asarray(z_m, dtype=float)
    return base_m + quad_per_m * z * z

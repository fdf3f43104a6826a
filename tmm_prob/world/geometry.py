"""Poses, pinhole intrinsics and frame conventions.

Conventions (DESIGN section 9)
------------------------------
* World frame: x east, y north, z up, metres.  Yaw is about +z from +x.
* Camera frame: OpenCV — x right, y down, z forward.
* A pose ``T_world_cam`` (4x4) maps camera-frame points to the world frame:
  ``p_world = T_world_cam @ [p_cam, 1]``.
* A pose covariance is 6x6 in GTSAM's ``Pose3`` tangent order
  ``(rx, ry, rz, tx, ty, tz)``, expressed in the body (camera) frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..validation import check_array, check_int, check_positive, check_vector

__all__ = [
    "CameraIntrinsics",
    "make_pose",
    "invert_pose",
    "transform_points",
    "rotation_z",
    "camera_rotation",
    "camera_pose",
    "yaw_of",
    "R_BODY_CAM",
]

#: Rotation from the OpenCV camera frame to a body frame with x forward, y left, z up.
R_BODY_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class CameraIntrinsics:
    """A pinhole camera without distortion.

    Attributes
    ----------
    fx, fy : float
        Focal lengths, pixels.
    cx, cy : float
        Principal point, pixels (pixel centres at integer + 0.5 are not assumed:
        pixel ``(u, v)`` has its centre at ``(u + 0.5, v + 0.5)`` in the image
        plane, the convention of ray casters).
    width, height : int
        Image size, pixels.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            check_positive(getattr(self, name), name)
        for name in ("width", "height"):
            check_int(getattr(self, name), name, 1)
        for name in ("cx", "cy"):
            if not np.isfinite(float(getattr(self, name))):
                raise ValidationError(f"{name} must be finite, got {getattr(self, name)!r}")

    @classmethod
    def from_fov(cls, width: int = 320, height: int = 240, hfov_deg: float = 60.0) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre, horizontal field of view in degrees."""
        hfov = check_positive(hfov_deg, "hfov_deg")
        if hfov >= 180.0:
            raise ValidationError(f"hfov_deg must be < 180, got {hfov_deg!r}")
        f = 0.5 * width / np.tan(np.radians(hfov) / 2.0)
        return cls(f, f, width / 2.0, height / 2.0, int(width), int(height))

    @classmethod
    def from_K(cls, K: np.ndarray, width: int, height: int) -> CameraIntrinsics:
        """From a 3x3 intrinsic matrix."""
        K = check_array(K, "K", shape=(3, 3))
        if abs(K[0, 1]) > 1e-9 or abs(K[1, 0]) > 1e-9 or not np.allclose(K[2], [0, 0, 1]):
            raise ValidationError(f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view, degrees."""
        return float(np.degrees(2.0 * np.arctan(self.width / (2.0 * self.fx))))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view, degrees."""
        return float(np.degrees(2.0 * np.arctan(self.height / (2.0 * self.fy))))

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points to pixel coordinates.

        Parameters
        ----------
        points_cam : ndarray, shape (N, 3)

        Returns
        -------
        uv : ndarray, shape (N, 2)
            Continuous pixel coordinates (column, row); NaN for points behind the camera.
        z : ndarray, shape (N,)
            Depth along the optical axis, metres.
        """
        p = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[:, 0] / z + self.cx
            v = self.fy * p[:, 1] / z + self.cy
        uv = np.stack([u, v], axis=1)
        uv[z <= 0.0] = np.nan
        return uv, z

    def in_image(self, uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Boolean mask of pixel coordinates inside the image (shrunk by ``margin_px``)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            return (
                (uv[:, 0] >= margin_px)
                & (uv[:, 0] < self.width - margin_px)
                & (uv[:, 1] >= margin_px)
                & (uv[:, 1] < self.height - margin_px)
            )

    def backproject(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Camera-frame points, shape (N, 3), from pixel coordinates and z-depth."""
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        z = np.asarray(z, dtype=float)
        x = (u - self.cx) / self.fx * z
        y = (v - self.cy) / self.fy * z
        return np.stack([x, y, z], axis=-1)

    def pixel_rays(self) -> np.ndarray:
        """Camera-frame ray directions through every pixel centre, shape (H, W, 3), z component 1."""
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)

    def to_dict(self) -> dict:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width, "height": self.height}

    @classmethod
    def from_dict(cls, d: dict) -> CameraIntrinsics:
        return cls(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), int(d["width"]), int(d["height"]))


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """A 4x4 transform from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    T[:3, :3] = check_array(R, "R", shape=(3, 3))
    T[:3, 3] = check_vector(t, "t")
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """The inverse of a rigid 4x4 transform."""
    T = np.asarray(T, dtype=float)
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to points of shape (N, 3) (or (3,))."""
    T = np.asarray(T, dtype=float)
    p = np.asarray(points, dtype=float)
    return p @ T[:3, :3].T + T[:3, 3]


def rotation_z(yaw: float) -> np.ndarray:
    """Rotation about +z by ``yaw`` radians."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_rotation(yaw: float, pitch: float = 0.0) -> np.ndarray:
    """World-from-camera rotation of an OpenCV camera looking along ``yaw`` (rad), tilted up by ``pitch`` (rad).

    ``pitch > 0`` looks up.  With yaw = pitch = 0 the camera looks along +x
    (its z axis), its x axis points along -y (right) and its y axis along -z (down).
    """
    cp, sp = np.cos(pitch), np.sin(pitch)
    # body frame: x forward, y left, z up; pitch about body y (negative = nose up in a right-handed frame)
    R_pitch = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
    return rotation_z(yaw) @ R_pitch @ R_BODY_CAM


def camera_pose(position: np.ndarray, yaw: float, pitch: float = 0.0) -> np.ndarray:
    """``T_world_cam`` of a camera at ``position`` (3,) looking along ``yaw`` with ``pitch``."""
    return make_pose(camera_rotation(yaw, pitch), position)


def yaw_of(T_world_cam: np.ndarray) -> float:
    """Yaw (rad) of a camera's optical axis projected onto the floor plane."""
    z_axis = np.asarray(T_world_cam, dtype=float)[:3, 2]
    return float(np.arctan2(z_axis[1], z_axis[0]))

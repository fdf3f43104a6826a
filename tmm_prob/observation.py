"""The data that flows between layers: sensor frames in, observations out.

Data flows one way: a source (simulator, rosbag, live robot) produces
:class:`Frame` objects; perception turns a frame into
:class:`Observation` s (objects) and :class:`PersonSighting` s; estimators
consume observations together with a :class:`SensorView` (what the camera
could have seen, for negative information).

These types live in their own module so that every layer can import them
without importing the layer that produces them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .world.geometry import CameraIntrinsics, invert_pose, transform_points

__all__ = ["Frame", "Observation", "PersonSighting", "SensorView", "PERSON_CLASS"]

#: The class name used for people in instance labels and detections.
PERSON_CLASS = "person"


@dataclass
class Frame:
    """One RGB-D frame of one camera.

    Attributes
    ----------
    t : float
        Timestamp, seconds.
    camera : CameraIntrinsics
    T_world_cam : ndarray, shape (4, 4)
        Camera-to-world pose from the localiser (OpenCV camera frame).
    rgb : ndarray, shape (H, W, 3), uint8, or None
    depth : ndarray, shape (H, W), float32
        Metric z-depth, metres; ``0`` where there is no return (the RGB-D
        convention of real sensors); non-finite values are also treated as invalid.
    pose_cov : ndarray, shape (6, 6), or None
        Localiser covariance in GTSAM ``Pose3`` tangent order (rx, ry, rz, tx, ty, tz).
    instance : ndarray, shape (H, W), int32, or None
        Instance-id image where available (simulator): 0 is background.
    instance_labels : mapping int -> (object_id, cls), or None
        What each instance value is; the person has class :data:`PERSON_CLASS`.
    person_keypoints : ndarray, shape (17, 3), or None
        Ground-truth COCO-17 keypoints of the person, world frame (simulator only).
    agent : str
        Which agent's camera ("robot" or "person").
    T_world_cam_true : ndarray, shape (4, 4), or None
        The renderer's true camera pose (simulator only).  Perception uses it only to
        project ground-truth annotations (``person_keypoints``) into the image the way a
        detector would see them; everything it locates goes through ``T_world_cam``.
    """

    t: float
    camera: CameraIntrinsics
    T_world_cam: np.ndarray
    depth: np.ndarray
    rgb: np.ndarray | None = None
    pose_cov: np.ndarray | None = None
    instance: np.ndarray | None = None
    instance_labels: Mapping[int, tuple[str, str]] | None = None
    person_keypoints: np.ndarray | None = None
    agent: str = "robot"
    T_world_cam_true: np.ndarray | None = None

    def sensor_view(self, max_range_m: float = 6.0) -> SensorView:
        """The :class:`SensorView` of this frame (for negative information)."""
        return SensorView(self.camera, self.T_world_cam, self.pose_cov, self.depth, max_range_m)


@dataclass
class SensorView:
    """What the camera could see in one frame: used for negative information.

    Attributes
    ----------
    camera : CameraIntrinsics
    T_world_cam : ndarray, shape (4, 4)
    pose_cov : ndarray, shape (6, 6), or None
    depth : ndarray, shape (H, W), or None
        Metric z-depth (0 or non-finite = no return); used to decide occlusion.
    max_range_m : float
        Beyond this range an object is not expected to be detected.
    """

    camera: CameraIntrinsics
    T_world_cam: np.ndarray
    pose_cov: np.ndarray | None = None
    depth: np.ndarray | None = None
    max_range_m: float = 6.0

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """World points (N, 3) in the camera frame."""
        return transform_points(invert_pose(self.T_world_cam), points_world)


@dataclass
class Observation:
    """One object detection, located in 3-D.

    Two kinds exist.  A *camera* observation (from perception) has the point
    in the camera frame, the camera pose and their covariances; the factor
    graph turns it into a bearing-range factor.  A *world* observation has
    only the world-frame Gaussian ``(mean, cov)``; the factor graph turns it
    into a unary factor (the human-belief inference feeds these).

    Attributes
    ----------
    cls : str
        Detected class.
    mean : ndarray, shape (3,)
        World-frame location, metres.
    cov : ndarray, shape (3, 3)
        World-frame covariance, metres squared (measurement and pose uncertainty propagated).
    score : float
        Detector confidence in [0, 1].
    t : float
        Timestamp, seconds.
    point_cam : ndarray, shape (3,), or None
        Location in the camera frame (OpenCV), metres.
    cov_cam : ndarray, shape (3, 3), or None
        Measurement covariance in the camera frame.
    T_world_cam : ndarray, shape (4, 4), or None
        Camera pose used to derive ``mean``.
    pose_cov : ndarray, shape (6, 6), or None
        Covariance of that pose (GTSAM Pose3 tangent order).
    n_points : int
        Depth pixels behind the estimate.
    source_id : str or None
        Ground-truth instance behind the detection, for diagnostics only (simulator);
        estimators must never read it.
    """

    cls: str
    mean: np.ndarray
    cov: np.ndarray
    score: float = 1.0
    t: float = 0.0
    point_cam: np.ndarray | None = None
    cov_cam: np.ndarray | None = None
    T_world_cam: np.ndarray | None = None
    pose_cov: np.ndarray | None = None
    n_points: int = 0
    source_id: str | None = field(default=None, compare=False)

    @property
    def kind(self) -> str:
        """``"camera"`` when the camera-frame measurement is present, else ``"world"``."""
        return "camera" if self.point_cam is not None and self.T_world_cam is not None else "world"


@dataclass
class PersonSighting:
    """One sighting of the person.

    Attributes
    ----------
    t : float
        Timestamp, seconds.
    position : ndarray, shape (3,)
        World frame, metres (the body centre, e.g. the mid-hip point, or the floor point below it).
    position_cov : ndarray, shape (3, 3)
    gaze : ndarray, shape (3,)
        Unit vector of the facing direction, world frame (normal of the hip–shoulder plane);
        all NaN when only the position was measured (then ``gaze_sigma_rad`` is infinite).
    gaze_sigma_rad : float
        1-sigma uncertainty of the gaze heading, radians.
    keypoints : ndarray, shape (17, 3), or None
        COCO-17 keypoints, world frame; NaN rows where a keypoint was not seen.
    head_position : ndarray, shape (3,), or None
        Eye point (mid-eyes / head) in the world frame where known.
    score : float
        Confidence in [0, 1].
    """

    t: float
    position: np.ndarray
    position_cov: np.ndarray
    gaze: np.ndarray
    gaze_sigma_rad: float = 0.2
    keypoints: np.ndarray | None = None
    head_position: np.ndarray | None = None
    score: float = 1.0

    @property
    def heading(self) -> float:
        """Yaw of the gaze in the floor plane, radians."""
        return float(np.arctan2(self.gaze[1], self.gaze[0]))

"""ROS 2 bags (rosbag2, ``sqlite3`` and ``mcap`` storage) in and out, without a ROS installation.

:func:`read_bag` turns a bag recorded on a robot (defaults: a Hello Robot Stretch RE2 and its head
RealSense D435i under ROS 2) into :class:`~tmm_prob.observation.Frame` s; :func:`export_bag` writes
simulated frames (an :class:`~tmm_prob.sim.episode.Episode`) as such a bag, so that the same
pipeline runs on both; :func:`bag_summary` lists what a bag holds.  The ``rosbags`` package
(``pip install tmm_prob[ros]``) is imported only inside these functions, so ``import tmm_prob.io``
stays light.

Conventions
-----------
Time
    A frame's ``t`` is its depth image's header stamp in seconds (``(sec * 10**9 + nanosec) / 1e9``,
    ROS time as recorded, not shifted to the start of the bag).  The exporter writes ``round(t * 1e9)``
    nanoseconds, in every header and as the bag's log time: ``t`` comes back to within 1 ns.
Synchronisation
    The **depth image is the anchor**: every depth message gives at most one frame, paired with the
    colour image of the nearest header stamp within ``sync_tolerance_s`` (a colour image may serve two
    depth images).  A depth image without one is skipped and counted as ``skipped_unsynced``.  The
    simulator's instance image and true pose are taken the same way (nearest within the tolerance,
    left ``None`` when there is none); keypoints (``Float64MultiArray``, no header) by the nearest log
    time within the tolerance; instance labels (``String``, no header) are the latest message logged
    at or before the stamp plus the tolerance (they persist, like a latched topic).
Pose
    From ``pose_topic`` when given (it must be in the bag), else from ``camera_pose_topic`` when the
    bag has it (what :func:`export_bag` writes: the localised pose *with* its covariance), else from
    tf.  A pose message is taken at the nearest header stamp within ``pose_tolerance_s``.  Through tf,
    the chain ``map_frame -> ... -> camera_frame`` is composed at the frame's stamp from ``/tf_static``
    (time-independent) and ``/tf``: each dynamic link is **interpolated** (linear translation, slerp
    rotation) between its nearest samples before and after the stamp when both lie within
    ``pose_tolerance_s``, held from the single one that does otherwise, and missing when none does —
    the frame is then skipped and counted as ``skipped_no_pose``.  Frames of tf that are never linked
    to each other are a :class:`FormatError` up front (listing the tf frames seen).  A pose message of
    another frame than the camera (``pose_frame``, or an ``Odometry``'s ``child_frame_id``; e.g. AMCL's
    ``/amcl_pose`` of ``base_link``), or in another parent than ``map_frame``, is completed through tf
    the same way; those tf links are taken as exact.
Covariance
    ``Frame.pose_cov`` is GTSAM's: ``(rx, ry, rz, tx, ty, tz)``, a right (body-frame) perturbation
    ``T = T̄ · Exp(ξ)``.  A ROS ``PoseWithCovariance`` holds ``(x, y, z, rotX, rotY, rotZ)`` in the axes of
    ``header.frame_id`` (the convention of ``robot_localization`` and AMCL): the position error
    ``δp = p - p̄`` and a rotation about the parent's fixed axes, ``R = Exp(δθ) · R̄``.  To first order
    ``δp = R̄ v`` and ``δθ = R̄ ω``, so ``Σ_ros = J Σ_gtsam Jᵀ`` with ``J = [[0, R̄], [R̄, 0]]`` (orthogonal:
    the way back is ``Jᵀ Σ_ros J``, exact to rounding) — :func:`pose_cov_to_ros`,
    :func:`pose_cov_from_ros`.  An all-zero ROS covariance means "unknown" and reads as ``None``.  A
    pose from tf carries ``diag(pose_sigma_rad² × 3, pose_sigma_m² × 3)`` when both sigmas are set,
    else ``None``.
Intrinsics
    :class:`~tmm_prob.world.geometry.CameraIntrinsics` puts pixel ``u``'s centre at ``u + 0.5``; ROS and
    OpenCV put it at ``u``.  So ``cx = K[0, 2] + 0.5`` and ``cy = K[1, 2] + 0.5`` on reading, the reverse
    on writing.  Distortion is not modelled: non-zero coefficients are logged once and ignored.
Images
    Colour: ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` ``Image`` or a ``CompressedImage`` (decoded with
    OpenCV).  Depth: ``16UC1`` / ``mono16`` millimetres (divided by 1000 in float32; 0 stays 0) or
    ``32FC1`` metres.  Instance: ``32SC1``.  Any other encoding is a :class:`FormatError` naming the
    topic and the encoding, raised up front (a whole-topic problem; nothing is skipped silently).
Errors
    Everything wrong with the bag itself (missing path, no ``metadata.yaml``, truncated or corrupt
    storage, fewer messages than its metadata lists, an undecodable message, a missing required
    topic) is a one-line :class:`FormatError`; wrong arguments are a :class:`ValidationError` naming
    the field.  :func:`read_bag` reads every small message (tf, poses, camera info, extras) and every
    image's header when it is called, so these errors come before the first frame; the images
    themselves are decoded while iterating.

What :func:`export_bag` writes, all stamped with ``frame.t`` (``frame_id`` ``camera_frame`` unless said):
``camera_info_topic`` (``CameraInfo``: K, P, width, height, ``plumb_bob`` with zero distortion),
``rgb_topic`` (``rgb8``), ``depth_topic`` (``32FC1`` metres, bit-exact), ``tf_topic``
(``map_frame -> camera_frame``, the localised ``T_world_cam``), ``pose_topic`` or
``camera_pose_topic`` (``PoseWithCovarianceStamped`` in ``map_frame``), and the simulator's extras when
the frame has them: ``instance_topic`` (``32SC1``), ``labels_topic`` (JSON ``{"<value>": [object_id,
cls]}``, written when it changes), ``keypoints_topic`` (17 × 3, world), ``true_pose_topic``
(``PoseStamped``), ``person_topic`` (``PoseStamped``: ``x, y, 0`` and yaw ``yaw + head_yaw``).
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import tempfile
from collections import Counter
from collections.abc import Iterable, Iterator, MutableMapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FormatError, InputTypeError, TmmProbError, ValidationError
from ..observation import Frame
from ..validation import check_array, check_pose, describe
from ..world.geometry import CameraIntrinsics, invert_pose
from .files import check_output_dir, move_into_place

__all__ = [
    "STORAGES",
    "BagTopics",
    "bag_summary",
    "export_bag",
    "export_episode_bag",
    "pose_cov_from_ros",
    "pose_cov_to_ros",
    "read_bag",
    "read_person_poses",
]

logger = logging.getLogger(__name__)

#: The storage plugins :func:`export_bag` can write (and :func:`read_bag` reads).
STORAGES = ("sqlite3", "mcap")

_IMAGE = "sensor_msgs/msg/Image"
_COMPRESSED = "sensor_msgs/msg/CompressedImage"
_CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
_TF = "tf2_msgs/msg/TFMessage"
_PWCS = "geometry_msgs/msg/PoseWithCovarianceStamped"
_ODOM = "nav_msgs/msg/Odometry"
_POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
_STRING = "std_msgs/msg/String"
_F64_ARRAY = "std_msgs/msg/Float64MultiArray"

#: encoding -> (numpy dtype, channels), per image role.
_ENCODINGS: dict[str, dict[str, tuple[str, int]]] = {
    "rgb": {"rgb8": ("u1", 3), "bgr8": ("u1", 3), "rgba8": ("u1", 4), "bgra8": ("u1", 4)},
    "depth": {"16UC1": ("u2", 1), "mono16": ("u2", 1), "32FC1": ("f4", 1)},
    "instance": {"32SC1": ("i4", 1)},
}
_ROS2_BAG_VERSION = 8


# --------------------------------------------------------------------------------------------------------------
# Parameters


@dataclass(frozen=True)
class BagTopics:
    """Topic names, frames and tolerances of a bag (defaults: Hello Robot Stretch RE2, head RealSense D435i).

    Attributes
    ----------
    rgb_topic : str or None
        Colour image: ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8) or ``sensor_msgs/CompressedImage``
        (e.g. ``/camera/color/image_raw/compressed``).  None: frames without colour.
        Default ``/camera/color/image_raw``.
    depth_topic : str
        Depth image registered to the colour camera (``16UC1`` millimetres or ``32FC1`` metres).
        Default ``/camera/aligned_depth_to_color/image_raw``.
    camera_info_topic : str
        ``CameraInfo`` of the colour camera (the depth is aligned to it). Default ``/camera/color/camera_info``.
    tf_topic, tf_static_topic : str
        Default ``/tf`` and ``/tf_static``.
    map_frame : str
        The world frame of ``Frame.T_world_cam``. Default ``map``.
    camera_frame : str
        The colour camera's optical frame (OpenCV axes). Default ``camera_color_optical_frame``.
    pose_topic : str or None
        A pose source in place of tf: ``nav_msgs/Odometry``, ``geometry_msgs/PoseWithCovarianceStamped``
        (its covariance is used) or ``geometry_msgs/PoseStamped``.  When given it must be in the bag.
    pose_frame : str or None
        The frame whose pose ``pose_topic`` carries when it is not ``camera_frame`` (e.g. ``base_link`` for
        AMCL's ``/amcl_pose``); None: an ``Odometry``'s ``child_frame_id``, else ``camera_frame``.
    camera_pose_topic : str or None
        The camera pose with covariance that :func:`export_bag` writes (``PoseWithCovarianceStamped``);
        read in place of tf when the bag has it and ``pose_topic`` is None. Default ``/tmm_prob/camera_pose``.
    sync_tolerance_s : float
        Largest stamp difference between a depth image and the colour image (and simulator extras) it is
        paired with, seconds. Default 0.02.
    pose_tolerance_s : float
        Largest distance from a frame's stamp to the pose message or the tf samples used, seconds.
        Default 0.1 (a 10 Hz tf; raise it for slower or future-dated transforms such as AMCL's).
    pose_sigma_m, pose_sigma_rad : float or None
        1-sigma of a pose taken from tf (or a ``PoseStamped``), metres and radians, as a diagonal
        ``pose_cov``; both None (default): ``pose_cov`` None.  Set both or neither.
    instance_topic, labels_topic, keypoints_topic, true_pose_topic, person_topic : str or None
        The simulator's extras, read when present (None: never): instance image (``32SC1``), instance
        labels (``std_msgs/String`` of JSON), the person's COCO-17 keypoints (``Float64MultiArray`` 17 × 3,
        world), the true camera pose and the person's true pose (``PoseStamped``).
    """

    rgb_topic: str | None = "/camera/color/image_raw"
    depth_topic: str = "/camera/aligned_depth_to_color/image_raw"
    camera_info_topic: str = "/camera/color/camera_info"
    tf_topic: str = "/tf"
    tf_static_topic: str = "/tf_static"
    map_frame: str = "map"
    camera_frame: str = "camera_color_optical_frame"
    pose_topic: str | None = None
    pose_frame: str | None = None
    camera_pose_topic: str | None = "/tmm_prob/camera_pose"
    sync_tolerance_s: float = 0.02
    pose_tolerance_s: float = 0.1
    pose_sigma_m: float | None = None
    pose_sigma_rad: float | None = None
    instance_topic: str | None = "/tmm_prob/instance"
    labels_topic: str | None = "/tmm_prob/instance_labels"
    keypoints_topic: str | None = "/tmm_prob/person_keypoints"
    true_pose_topic: str | None = "/tmm_prob/camera_pose_true"
    person_topic: str | None = "/tmm_prob/person_pose"

    _TOPICS = ("rgb_topic", "depth_topic", "camera_info_topic", "tf_topic", "tf_static_topic", "pose_topic",
               "camera_pose_topic", "instance_topic", "labels_topic", "keypoints_topic", "true_pose_topic",
               "person_topic")
    _REQUIRED = ("depth_topic", "camera_info_topic", "tf_topic", "tf_static_topic", "map_frame", "camera_frame")

    def __post_init__(self) -> None:
        for name in self._TOPICS:
            value = getattr(self, name)
            if value is None and name not in self._REQUIRED:
                continue
            if not isinstance(value, str) or not value.startswith("/") or len(value) < 2 or value != value.strip():
                raise ValidationError(f"{name} must be a ROS topic name starting with '/', got {describe(value)}")
        for name in ("map_frame", "camera_frame", "pose_frame"):
            value = getattr(self, name)
            if value is None and name == "pose_frame":
                continue
            if not isinstance(value, str) or not value.strip("/") or value != value.strip():
                raise ValidationError(f"{name} must be a non-empty tf frame name, got {describe(value)}")
        seen: dict[str, str] = {}
        for name in self._TOPICS:
            value = getattr(self, name)
            if value is None:
                continue
            if value in seen:
                raise ValidationError(f"{name} and {seen[value]} must be different topics, both are {value!r}")
            seen[value] = name
        for name in ("sync_tolerance_s", "pose_tolerance_s", "pose_sigma_m", "pose_sigma_rad"):
            value = getattr(self, name)
            if value is None and name.startswith("pose_sigma"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise ValidationError(f"{name} must be a finite number > 0, got {describe(value)}")
        if (self.pose_sigma_m is None) != (self.pose_sigma_rad is None):
            missing = "pose_sigma_rad" if self.pose_sigma_rad is None else "pose_sigma_m"
            raise ValidationError(f"{missing} must be set together with "
                                  f"{'pose_sigma_m' if missing == 'pose_sigma_rad' else 'pose_sigma_rad'} "
                                  "(or leave both None for no pose covariance)")

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-ready dict (for a result's config)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> BagTopics:
        """From :meth:`to_dict`'s output (unknown keys are a :class:`ValidationError`)."""
        if not isinstance(d, dict):
            raise InputTypeError(f"BagTopics.from_dict needs a dict, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValidationError(f"unknown BagTopics field(s) {unknown}; known: {sorted(known)}")
        return cls(**d)


# --------------------------------------------------------------------------------------------------------------
# Small math: quaternions (x, y, z, w), covariance conventions


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def _matrix_from_quat(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + a * (q1 - q0)
    else:
        th = math.acos(min(d, 1.0))
        q = (math.sin((1 - a) * th) * q0 + math.sin(a * th) * q1) / math.sin(th)
    return q / np.linalg.norm(q)


def _pose_matrix(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _matrix_from_quat(q)
    T[:3, 3] = t
    return T


def _adjoint(T: np.ndarray) -> np.ndarray:
    """GTSAM's ``Pose3::AdjointMap`` in (ω, v) order: ``[[R, 0], [[t]× R, R]]``."""
    R, t = T[:3, :3], T[:3, 3]
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    A[3:, :3] = tx @ R
    return A


def _ros_jacobian(T_parent_child: np.ndarray) -> np.ndarray:
    R = np.asarray(T_parent_child, dtype=float)[:3, :3]
    J = np.zeros((6, 6))
    J[:3, 3:] = R
    J[3:, :3] = R
    return J


def pose_cov_to_ros(pose_cov: np.ndarray, T_parent_child: np.ndarray) -> np.ndarray:
    """A GTSAM ``Pose3`` covariance as a ROS ``PoseWithCovariance`` covariance.

    Parameters
    ----------
    pose_cov : ndarray, shape (6, 6)
        GTSAM tangent order ``(rx, ry, rz, tx, ty, tz)``, body frame (right perturbation).
    T_parent_child : ndarray, shape (4, 4)
        The pose (child-to-parent) the covariance belongs to.

    Returns
    -------
    ndarray, shape (6, 6)
        ROS order ``(x, y, z, rotX, rotY, rotZ)`` in the parent's axes: ``J Σ Jᵀ`` with
        ``J = [[0, R], [R, 0]]`` (see the module's Conventions).
    """
    C = check_array(pose_cov, "pose_cov", shape=(6, 6))
    J = _ros_jacobian(T_parent_child)
    return J @ C @ J.T


def pose_cov_from_ros(cov_ros: np.ndarray, T_parent_child: np.ndarray) -> np.ndarray:
    """The inverse of :func:`pose_cov_to_ros`: ROS ``(x, y, z, rotX, rotY, rotZ)`` in the parent's axes to
    GTSAM ``(rx, ry, rz, tx, ty, tz)`` in the body frame (``Jᵀ Σ J``)."""
    C = check_array(cov_ros, "cov_ros", shape=(6, 6))
    J = _ros_jacobian(T_parent_child)
    return J.T @ C @ J


def _ns_of(t: float) -> int:
    return round(float(t) * 1e9)


def _t_of(ns: int) -> float:
    return ns / 10**9


# --------------------------------------------------------------------------------------------------------------
# rosbags access (lazy)


def _rosbags():
    try:
        from rosbags.rosbag2 import Reader, StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise TmmProbError("reading and writing ROS bags needs the 'rosbags' package: "
                           "pip install 'tmm_prob[ros]'") from exc
    return Reader, Writer, StoragePlugin, get_typestore(Stores.ROS2_HUMBLE)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def _open_reader(path: Path):
    Reader, _, _, typestore = _rosbags()
    if not path.exists():
        raise FormatError(f"bag {str(path)!r}: no such file or folder")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise FormatError(f"bag {str(path)!r} is not a rosbag2 folder: no metadata.yaml (an interrupted "
                          "recording or export, or not a bag)")
    try:
        reader = Reader(path)
        reader.open()
    except TmmProbError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags, apsw, the mcap parser and YAML raise many kinds
        raise FormatError(f"bag {str(path)!r} cannot be opened (truncated or corrupt?): {_first_line(exc)}") from None
    return reader, typestore


def _iter_messages(reader, connections, path: Path):
    """Yield (connection, log time ns, raw) and turn any storage failure into a one-line FormatError."""
    it = iter(reader.messages(connections=connections))
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - any storage failure is the bag's, not ours
            raise FormatError(f"bag {str(path)!r} is truncated or corrupt: {_first_line(exc)}") from None
        yield item


def _deserialize(typestore, raw, msgtype: str, topic: str, path: Path):
    try:
        return typestore.deserialize_cdr(raw, msgtype)
    except Exception as exc:  # noqa: BLE001 - garbage bytes fail in many ways
        raise FormatError(f"bag {str(path)!r}: a {msgtype} message on {topic} cannot be decoded "
                          f"(corrupt?): {_first_line(exc)}") from None


def _topic_table(reader) -> dict[str, tuple[str | None, int]]:
    return {name: (info.msgtype, int(info.msgcount)) for name, info in reader.topics.items()}


def _list_topics(table: dict[str, tuple[str | None, int]]) -> str:
    return ", ".join(f"{k} ({v[0]})" for k, v in sorted(table.items())) or "none"


# --------------------------------------------------------------------------------------------------------------
# Summary


def bag_summary(path: str | Path) -> dict[str, Any]:
    """What a bag holds, for a ``bag-info`` command.

    Returns
    -------
    dict
        ``path``, ``storage`` (``sqlite3`` / ``mcap``), ``message_count``, ``start_s``, ``end_s`` (the first
        and last log times, seconds; None for an empty bag), ``duration_s`` (their difference) and ``topics``:
        ``{name: {"type": msgtype, "count": n}}``.

    Raises
    ------
    FormatError
        The path is not a readable rosbag2 bag.
    """
    path = Path(path)
    reader, _ = _open_reader(path)
    try:
        table = _topic_table(reader)
        count = int(reader.message_count)
        start_ns, end_ns = int(reader.start_time), int(reader.end_time) - 1  # rosbags' end is last + 1 ns
        start = _t_of(start_ns) if count else None
        end = _t_of(end_ns) if count else None
        duration = _t_of(end_ns - start_ns) if count else 0.0
    except Exception as exc:  # noqa: BLE001 - as in _open_reader
        raise FormatError(f"bag {str(path)!r}: unreadable metadata: {_first_line(exc)}") from None
    finally:
        reader.close()
    files = [path] if path.is_file() else sorted(path.iterdir())
    suffixes = {p.suffix for p in files}
    storage = "mcap" if ".mcap" in suffixes else "sqlite3" if ".db3" in suffixes else None
    return {"path": str(path), "storage": storage, "message_count": count, "start_s": start, "end_s": end,
            "duration_s": duration,
            "topics": {name: {"type": typ, "count": n} for name, (typ, n) in sorted(table.items())}}


# --------------------------------------------------------------------------------------------------------------
# Export


def _check_frame(frame: Any, k: int) -> Frame:
    name = f"frames[{k}]"
    if not isinstance(frame, Frame):
        raise InputTypeError(f"{name} must be a Frame, got {type(frame).__name__}")
    t = frame.t
    if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)) or not math.isfinite(t) \
            or t < 0:
        raise ValidationError(f"{name}.t must be a finite number of seconds >= 0, got {describe(t)}")
    if not isinstance(frame.camera, CameraIntrinsics):
        raise InputTypeError(f"{name}.camera must be a CameraIntrinsics, got {type(frame.camera).__name__}")
    H, W = frame.camera.height, frame.camera.width
    check_pose(frame.T_world_cam, f"{name}.T_world_cam")
    depth = np.asarray(frame.depth)
    if depth.shape != (H, W) or depth.dtype.kind != "f":
        raise ValidationError(f"{name}.depth must be a float array of shape ({H}, {W}) (the camera's size), "
                              f"got {depth.dtype} {depth.shape}")
    if frame.rgb is not None:
        rgb = np.asarray(frame.rgb)
        if rgb.shape != (H, W, 3) or rgb.dtype != np.uint8:
            raise ValidationError(f"{name}.rgb must be uint8 of shape ({H}, {W}, 3), got {rgb.dtype} {rgb.shape}")
    if frame.pose_cov is not None:
        check_array(frame.pose_cov, f"{name}.pose_cov", shape=(6, 6))
    if frame.instance is not None:
        inst = np.asarray(frame.instance)
        if inst.shape != (H, W) or inst.dtype.kind not in "iu":
            raise ValidationError(f"{name}.instance must be an integer array of shape ({H}, {W}), "
                                  f"got {inst.dtype} {inst.shape}")
        if inst.size and (inst.min() < np.iinfo(np.int32).min or inst.max() > np.iinfo(np.int32).max):
            raise ValidationError(f"{name}.instance must fit in int32")
    if frame.person_keypoints is not None:
        check_array(frame.person_keypoints, f"{name}.person_keypoints", shape=(None, 3), finite=False)
    if frame.T_world_cam_true is not None:
        check_pose(frame.T_world_cam_true, f"{name}.T_world_cam_true")
    if frame.instance_labels is not None:
        for key, value in frame.instance_labels.items():
            if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or not isinstance(value, (tuple, list)) \
                    or len(value) != 2 or not all(isinstance(v, str) for v in value):
                raise ValidationError(f"{name}.instance_labels must map int -> (object_id, cls), "
                                      f"got {describe(key)}: {describe(value)}")
    return frame


class _Msgs:
    """Builders of the messages the exporter writes (typestore classes)."""

    def __init__(self, ts) -> None:
        self.ts = ts
        self.T = ts.types

    def header(self, ns: int, frame_id: str):
        Time, Header = self.T["builtin_interfaces/msg/Time"], self.T["std_msgs/msg/Header"]
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame_id)

    def image(self, ns: int, frame_id: str, arr: np.ndarray, encoding: str):
        a = np.ascontiguousarray(arr)
        H, W = a.shape[:2]
        data = np.frombuffer(a.tobytes(), dtype=np.uint8)
        return self.T[_IMAGE](header=self.header(ns, frame_id), height=H, width=W, encoding=encoding,
                              is_bigendian=0, step=int(data.size // H), data=data)

    def camera_info(self, ns: int, frame_id: str, cam: CameraIntrinsics):
        cx, cy = float(cam.cx) - 0.5, float(cam.cy) - 0.5
        fx, fy = float(cam.fx), float(cam.fy)
        k = np.array([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0])
        p = np.array([fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return self.T[_CAMERA_INFO](header=self.header(ns, frame_id), height=int(cam.height), width=int(cam.width),
                                    distortion_model="plumb_bob", d=np.zeros(5), k=k, r=np.eye(3).reshape(-1),
                                    p=p, binning_x=0, binning_y=0, roi=roi)

    def pose(self, T: np.ndarray):
        q = _quat_from_matrix(T[:3, :3])
        P = self.T["geometry_msgs/msg/Point"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3]))
        Q = self.T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))
        return self.T["geometry_msgs/msg/Pose"](position=P, orientation=Q)

    def tf(self, ns: int, parent: str, child: str, T: np.ndarray):
        q = _quat_from_matrix(T[:3, :3])
        V = self.T["geometry_msgs/msg/Vector3"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3]))
        Q = self.T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))
        tr = self.T["geometry_msgs/msg/Transform"](translation=V, rotation=Q)
        ts = self.T["geometry_msgs/msg/TransformStamped"](header=self.header(ns, parent), child_frame_id=child,
                                                          transform=tr)
        return self.T[_TF](transforms=[ts])

    def pose_with_cov(self, ns: int, frame_id: str, T: np.ndarray, cov_ros: np.ndarray | None):
        cov = np.zeros(36) if cov_ros is None else np.asarray(cov_ros, dtype=float).reshape(-1)
        pwc = self.T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(T), covariance=cov)
        return self.T[_PWCS](header=self.header(ns, frame_id), pose=pwc)

    def pose_stamped(self, ns: int, frame_id: str, T: np.ndarray):
        return self.T[_POSE_STAMPED](header=self.header(ns, frame_id), pose=self.pose(T))

    def string(self, text: str):
        return self.T[_STRING](data=text)

    def keypoints(self, kp: np.ndarray):
        kp = np.asarray(kp, dtype=float).reshape(-1, 3)
        Dim = self.T["std_msgs/msg/MultiArrayDimension"]
        layout = self.T["std_msgs/msg/MultiArrayLayout"](
            dim=[Dim(label="keypoint", size=kp.shape[0], stride=kp.size), Dim(label="xyz", size=3, stride=3)],
            data_offset=0)
        return self.T[_F64_ARRAY](layout=layout, data=kp.reshape(-1).copy())


def _labels_json(labels) -> str:
    return json.dumps({str(int(k)): [str(v[0]), str(v[1])] for k, v in sorted(labels.items())})


def _episode_items(episode) -> tuple[list[Frame], list[tuple[float, Any]]]:
    steps = getattr(episode, "steps", None)
    if steps is None:
        raise InputTypeError(f"episode must be an Episode, got {type(episode).__name__}")
    frames, persons = [], []
    for k, s in enumerate(steps):
        if s.robot_frame is None:
            raise ValidationError(f"episode.steps[{k}].robot_frame is None: export needs rendered frames "
                                  "(simulate(..., render=True), or load_episode(..., frames=True))")
        frames.append(s.robot_frame)
        persons.append((float(s.t), s.person_pose))
    return frames, persons


def export_bag(
    frames_or_episode: Any,
    path: str | Path,
    storage: str = "sqlite3",
    topics: BagTopics = BagTopics(),
    overwrite: bool = False,
    person_poses: Iterable[tuple[float, Any]] | None = None,
) -> Path:
    """Write robot frames as a ROS 2 bag (see the module docstring for what goes on which topic).

    Parameters
    ----------
    frames_or_episode : Episode or iterable of Frame
        An :class:`~tmm_prob.sim.episode.Episode` (its ``steps[k].robot_frame`` and ``person_pose``; the
        frames must be rendered) or frames (a generator is fine; they are written as they come).
    path : str or Path
        The bag folder to create.  It is written in a hidden sibling (``.NAME.partial-XXXX``) and renamed
        into place when complete: an interrupted export leaves no bag at ``path``.
    storage : {"sqlite3", "mcap"}
    topics : BagTopics
    overwrite : bool
        Replace an existing folder at ``path`` (default: refuse, before writing anything).
    person_poses : iterable of (t, PersonPose), optional
        With frames: the person's true poses to write on ``topics.person_topic`` (ignored for an Episode,
        whose steps carry them).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValidationError
        ``storage`` unknown, ``path`` exists (without ``overwrite``) or cannot be written, a frame is
        invalid (the message names ``frames[k].<field>``).  Nothing is left at ``path``.
    """
    if storage not in STORAGES:
        raise ValidationError(f"storage must be one of {list(STORAGES)}, got {describe(storage)}")
    if not isinstance(topics, BagTopics):
        raise InputTypeError(f"topics must be a BagTopics, got {type(topics).__name__}")
    if isinstance(frames_or_episode, Frame):
        raise InputTypeError("frames_or_episode must be an Episode or an iterable of Frame, got one Frame")
    if hasattr(frames_or_episode, "steps"):
        frames, persons = _episode_items(frames_or_episode)
    else:
        try:
            frames = iter(frames_or_episode)
        except TypeError:
            raise InputTypeError("frames_or_episode must be an Episode or an iterable of Frame, got "
                                 f"{type(frames_or_episode).__name__}") from None
        persons = list(person_poses) if person_poses is not None else []
    target = Path(path)
    check_output_dir(target, overwrite, field="path")
    _, Writer, StoragePlugin, typestore = _rosbags()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    try:
        bagdir = tmp / target.name
        with Writer(bagdir, version=_ROS2_BAG_VERSION, storage_plugin=plugin) as writer:
            _write_all(writer, typestore, frames, persons, topics)
        move_into_place(bagdir, target, overwrite, field="path")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    logger.info("wrote bag %s (%s)", target, storage)
    return target


def export_episode_bag(episode: Any, path: str | Path, storage: str = "sqlite3", topics: BagTopics = BagTopics(),
                       overwrite: bool = False) -> Path:
    """:func:`export_bag` of an :class:`~tmm_prob.sim.episode.Episode`: its rendered robot frames and the
    person's true poses."""
    if not hasattr(episode, "steps"):
        raise InputTypeError(f"episode must be an Episode, got {type(episode).__name__}")
    return export_bag(episode, path, storage=storage, topics=topics, overwrite=overwrite)


def _write_all(writer, typestore, frames: Iterable[Frame], persons: list, topics: BagTopics) -> None:
    M = _Msgs(typestore)
    conns: dict[str, Any] = {}

    def put(topic: str, msgtype: str, msg, ns: int) -> None:
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
        writer.write(conns[topic], ns, typestore.serialize_cdr(msg, msgtype))

    cam_frame, map_frame = topics.camera_frame, topics.map_frame
    pose_topic = topics.pose_topic or topics.camera_pose_topic
    last_labels: str | None = None
    n = 0
    for k, frame in enumerate(frames):
        _check_frame(frame, k)
        ns = _ns_of(frame.t)
        T = np.asarray(frame.T_world_cam, dtype=float)
        put(topics.camera_info_topic, _CAMERA_INFO, M.camera_info(ns, cam_frame, frame.camera), ns)
        if frame.rgb is not None and topics.rgb_topic is not None:
            put(topics.rgb_topic, _IMAGE, M.image(ns, cam_frame, np.asarray(frame.rgb, np.uint8), "rgb8"), ns)
        depth = np.asarray(frame.depth).astype("<f4", copy=False)
        put(topics.depth_topic, _IMAGE, M.image(ns, cam_frame, depth, "32FC1"), ns)
        put(topics.tf_topic, _TF, M.tf(ns, map_frame, cam_frame, T), ns)
        if pose_topic is not None:
            cov = None if frame.pose_cov is None else pose_cov_to_ros(frame.pose_cov, T)
            put(pose_topic, _PWCS, M.pose_with_cov(ns, map_frame, T, cov), ns)
        if frame.instance is not None and topics.instance_topic is not None:
            inst = np.asarray(frame.instance).astype("<i4", copy=False)
            put(topics.instance_topic, _IMAGE, M.image(ns, cam_frame, inst, "32SC1"), ns)
        if frame.instance_labels is not None and topics.labels_topic is not None:
            text = _labels_json(frame.instance_labels)
            if text != last_labels:
                put(topics.labels_topic, _STRING, M.string(text), ns)
                last_labels = text
        if frame.person_keypoints is not None and topics.keypoints_topic is not None:
            put(topics.keypoints_topic, _F64_ARRAY, M.keypoints(frame.person_keypoints), ns)
        if frame.T_world_cam_true is not None and topics.true_pose_topic is not None:
            put(topics.true_pose_topic, _POSE_STAMPED,
                M.pose_stamped(ns, map_frame, np.asarray(frame.T_world_cam_true, dtype=float)), ns)
        n += 1
    if n == 0:
        raise ValidationError("frames_or_episode holds no frames: nothing to export")
    if topics.person_topic is not None:
        for j, item in enumerate(persons):
            try:
                t, p = item
                x, y, yaw = float(p.x), float(p.y), float(p.yaw) + float(getattr(p, "head_yaw", 0.0))
            except (TypeError, ValueError, AttributeError):
                raise ValidationError(f"person_poses[{j}] must be (t, PersonPose), got {describe(item)}") from None
            if not all(math.isfinite(v) for v in (float(t), x, y, yaw)) or float(t) < 0:
                raise ValidationError(f"person_poses[{j}] must be finite with t >= 0, got {describe(item)}")
            c, s = math.cos(yaw), math.sin(yaw)
            Tp = np.eye(4)
            Tp[:2, :2] = [[c, -s], [s, c]]
            Tp[:2, 3] = [x, y]
            ns = _ns_of(t)
            put(topics.person_topic, _POSE_STAMPED, M.pose_stamped(ns, map_frame, Tp), ns)


# --------------------------------------------------------------------------------------------------------------
# Reading: tf buffer


class _TfBuffer:
    """Static and dynamic transforms of a bag; lookups of composed chains at a stamp."""

    def __init__(self, tol_ns: int) -> None:
        self.tol_ns = tol_ns
        self.static: dict[str, tuple[str, np.ndarray]] = {}
        self._dyn: dict[str, list[tuple[int, np.ndarray, np.ndarray]]] = {}
        self.dyn_parent: dict[str, str] = {}
        self.stamps: dict[str, np.ndarray] = {}
        self.trans: dict[str, np.ndarray] = {}
        self.quats: dict[str, np.ndarray] = {}

    def add(self, parent: str, child: str, ns: int, t: np.ndarray, q: np.ndarray, static: bool, topic: str) -> None:
        if static:
            self.static[child] = (parent, _pose_matrix(t, q))
            return
        old = self.dyn_parent.setdefault(child, parent)
        if old != parent:
            raise FormatError(f"{topic}: tf frame {child!r} has two parents, {old!r} and {parent!r}")
        self._dyn.setdefault(child, []).append((ns, t, q))

    def finalize(self) -> None:
        for child, samples in self._dyn.items():
            samples.sort(key=lambda s: s[0])
            self.stamps[child] = np.array([s[0] for s in samples], dtype=np.int64)
            self.trans[child] = np.array([s[1] for s in samples])
            q = np.array([s[2] for s in samples])
            self.quats[child] = q / np.linalg.norm(q, axis=1, keepdims=True)
        self._dyn = {}

    @property
    def frames(self) -> set[str]:
        out = set(self.static) | set(self.dyn_parent)
        out |= {p for p, _ in self.static.values()} | set(self.dyn_parent.values())
        return out

    def parent(self, frame: str) -> str | None:
        if frame in self.static:
            return self.static[frame][0]
        return self.dyn_parent.get(frame)

    def chain(self, frame: str) -> list[str]:
        out, seen = [frame], {frame}
        while (p := self.parent(out[-1])) is not None:
            if p in seen:
                raise FormatError(f"tf has a cycle through frame {p!r}")
            out.append(p)
            seen.add(p)
        return out

    def check_linked(self, a: str, b: str, what: str) -> None:
        if a == b:
            return
        ca, cb = self.chain(a), set(self.chain(b))
        if not any(f in cb for f in ca):
            known = ", ".join(sorted(self.frames)) or "none"
            raise FormatError(f"tf never links {a!r} to {b!r} ({what}); tf frames in the bag: {known}")

    def _edge(self, child: str, ns: int) -> np.ndarray | None:
        if child in self.static:
            return self.static[child][1]
        st = self.stamps[child]
        i = int(np.searchsorted(st, ns, side="left"))
        if i < len(st) and st[i] == ns:
            return _pose_matrix(self.trans[child][i], self.quats[child][i])
        before = i - 1 if i > 0 and ns - st[i - 1] <= self.tol_ns else None
        after = i if i < len(st) and st[i] - ns <= self.tol_ns else None
        if before is not None and after is not None:
            a = (ns - st[before]) / (st[after] - st[before])
            t = (1 - a) * self.trans[child][before] + a * self.trans[child][after]
            q = _slerp(self.quats[child][before], self.quats[child][after], a)
            return _pose_matrix(t, q)
        j = before if before is not None else after
        return None if j is None else _pose_matrix(self.trans[child][j], self.quats[child][j])

    def _up_to(self, frame: str, ancestor: str, ns: int) -> np.ndarray | None:
        T = np.eye(4)
        f = frame
        while f != ancestor:
            E = self._edge(f, ns)
            if E is None:
                return None
            T = E @ T
            f = self.parent(f)
        return T

    def lookup(self, target: str, source: str, ns: int) -> np.ndarray | None:
        """``T_target_source`` at ``ns`` (None when a dynamic link has no sample within the tolerance)."""
        if target == source:
            return np.eye(4)
        ct, cs = self.chain(target), self.chain(source)
        common = next(f for f in cs if f in set(ct))  # check_linked was called before
        A = self._up_to(target, common, ns)
        B = self._up_to(source, common, ns)
        if A is None or B is None:
            return None
        return invert_pose(A) @ B


# --------------------------------------------------------------------------------------------------------------
# Reading: decoding


def _norm_frame(name: str) -> str:
    return str(name).lstrip("/")


def _stamp_ns(msg) -> int:
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


def _quat_of(q, topic: str) -> np.ndarray:
    v = np.array([q.x, q.y, q.z, q.w], dtype=float)
    n = np.linalg.norm(v)
    if not np.all(np.isfinite(v)) or n < 1e-6:
        raise FormatError(f"{topic}: a quaternion {v.tolist()} is not a rotation (zero or not finite)")
    return v / n


def _vec_of(p, topic: str) -> np.ndarray:
    v = np.array([p.x, p.y, p.z], dtype=float)
    if not np.all(np.isfinite(v)):
        raise FormatError(f"{topic}: a position {v.tolist()} is not finite")
    return v


def _pose_of(pose, topic: str) -> np.ndarray:
    return _pose_matrix(_vec_of(pose.position, topic), _quat_of(pose.orientation, topic))


def _check_encoding(msg, topic: str, role: str) -> None:
    enc = str(msg.encoding)
    if enc not in _ENCODINGS[role]:
        raise FormatError(f"{topic}: unsupported {role} image encoding {enc!r} "
                          f"(supported: {', '.join(_ENCODINGS[role])})")


def _decode_image(msg, topic: str, role: str) -> np.ndarray:
    _check_encoding(msg, topic, role)
    enc = str(msg.encoding)
    kind, ch = _ENCODINGS[role][enc]
    dt = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    H, W, step = int(msg.height), int(msg.width), int(msg.step)
    row = W * ch * dt.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if H <= 0 or W <= 0 or step < row or data.size < step * H:
        raise FormatError(f"{topic}: a {enc} image of {W}x{H} with step {step} holds {data.size} bytes "
                          f"(needs {step * H}): corrupt message")
    rows = data[: step * H].reshape(H, step)[:, :row]
    img = np.ascontiguousarray(rows).view(dt).reshape((H, W, ch) if ch > 1 else (H, W))
    img = img.astype(dt.newbyteorder("="), copy=True)
    if role == "rgb":
        if enc.startswith("bgr"):
            img = img[:, :, 2::-1]
        return np.ascontiguousarray(img[:, :, :3])
    if role == "depth" and kind == "u2":
        return img.astype(np.float32) / np.float32(1000.0)
    if role == "depth":
        return img.astype(np.float32, copy=False)
    return img.astype(np.int32, copy=False)


def _decode_compressed(msg, topic: str) -> np.ndarray:
    import cv2

    buf = np.asarray(msg.data, dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if img is None:
        raise FormatError(f"{topic}: a CompressedImage ({str(msg.format)!r}, {buf.size} bytes) cannot be decoded")
    return np.ascontiguousarray(img[:, :, ::-1])


def _camera_of(msg, topic: str) -> tuple[CameraIntrinsics, bool]:
    k = np.asarray(msg.k, dtype=float)
    try:
        if k.shape != (9,) or not np.all(np.isfinite(k)):
            raise ValidationError(f"K must be 9 finite numbers, got {describe(k)}")
        cam = CameraIntrinsics.from_K(k.reshape(3, 3), int(msg.width), int(msg.height))
        cam = CameraIntrinsics(cam.fx, cam.fy, cam.cx + 0.5, cam.cy + 0.5, cam.width, cam.height)
    except ValidationError as exc:
        raise FormatError(f"{topic}: unusable CameraInfo: {exc}") from None
    d = np.asarray(msg.d, dtype=float)
    return cam, bool(d.size and np.any(d != 0.0))


def _nearest(stamps: np.ndarray, ns: int, tol_ns: int) -> int | None:
    if stamps.size == 0:
        return None
    i = int(np.searchsorted(stamps, ns))
    best = None
    for j in (i - 1, i):
        if not 0 <= j < stamps.size:
            continue
        d = abs(int(stamps[j]) - ns)
        if d <= tol_ns and (best is None or d < abs(int(stamps[best]) - ns)):
            best = j
    return best


@dataclass
class _Plan:
    ns: int
    depth: tuple[int, int]  # (stamp ns, ordinal in its topic)
    rgb: tuple[int, int] | None
    instance: tuple[int, int] | None
    camera: CameraIntrinsics
    T: np.ndarray
    cov: np.ndarray | None
    labels: dict | None
    keypoints: np.ndarray | None
    T_true: np.ndarray | None


class _Series:
    """Stamped samples of one topic, sorted by stamp."""

    def __init__(self) -> None:
        self._items: list[tuple[int, Any]] = []
        self.stamps = np.zeros(0, dtype=np.int64)
        self.values: list[Any] = []

    def add(self, ns: int, value: Any) -> None:
        self._items.append((ns, value))

    def finalize(self) -> None:
        self._items.sort(key=lambda s: s[0])
        self.stamps = np.array([s[0] for s in self._items], dtype=np.int64)
        self.values = [s[1] for s in self._items]
        self._items = []

    def nearest(self, ns: int, tol_ns: int) -> Any:
        j = _nearest(self.stamps, ns, tol_ns)
        return None if j is None else self.values[j]

    def latest(self, ns: int) -> Any:
        j = int(np.searchsorted(self.stamps, ns, side="right")) - 1
        return None if j < 0 else self.values[j]


def _require(table, topic: str, role: str, types: tuple[str, ...], path: Path) -> str:
    if topic not in table:
        raise FormatError(f"bag {str(path)!r} has no {role} topic {topic!r}; its topics: {_list_topics(table)}")
    typ = table[topic][0]
    if typ not in types:
        raise FormatError(f"bag {str(path)!r}: {role} topic {topic!r} has type {typ}, expected "
                          f"{' or '.join(types)}")
    return typ


def _optional(table, topic: str | None, role: str, types: tuple[str, ...], path: Path) -> str | None:
    if topic is None or topic not in table:
        return None
    return _require(table, topic, role, types, path)


def _labels_of(text: str, topic: str) -> dict[int, tuple[str, str]]:
    try:
        d = json.loads(text)
        if not isinstance(d, dict):
            raise TypeError("not an object")
        out = {}
        for k, v in d.items():
            if not isinstance(v, list) or len(v) != 2 or not all(isinstance(s, str) for s in v):
                raise ValueError(f"entry {k!r} is not [object_id, cls]")
            out[int(k)] = (v[0], v[1])
        return out
    except (ValueError, TypeError) as exc:
        raise FormatError(f"{topic}: instance labels must be JSON {{\"<int>\": [object_id, cls]}}: "
                          f"{_first_line(exc)}") from None


def _keypoints_of(msg, topic: str) -> np.ndarray:
    data = np.asarray(msg.data, dtype=float)
    if data.size % 3:
        raise FormatError(f"{topic}: {data.size} keypoint values is not a multiple of 3 (x, y, z)")
    return data.reshape(-1, 3).copy()


def read_bag(path: str | Path, topics: BagTopics = BagTopics(),
             stats: MutableMapping[str, int] | None = None) -> Iterator[Frame]:
    """Robot frames of a ROS 2 bag, in time order (see the module's Conventions).

    The bag's small messages and every image header are read when this function is called (so a bad bag
    fails here, before the first frame); the images are decoded while iterating.

    Parameters
    ----------
    path : str or Path
        A rosbag2 folder (``metadata.yaml`` + ``.db3`` or ``.mcap``), or a single ``.db3`` / ``.mcap`` file.
    topics : BagTopics
    stats : collections.Counter, optional
        Filled with ``depth_messages``, ``skipped_unsynced`` (no colour image within ``sync_tolerance_s``),
        ``skipped_no_pose`` (no pose message within ``pose_tolerance_s``, or a tf link missing at the
        stamp), ``frames`` (yielded so far) and ``pose_source_<pose_topic|camera_pose_topic|tf>``.

    Yields
    ------
    Frame
        ``agent="robot"``; ``t`` the depth stamp, seconds.

    Raises
    ------
    FormatError
        Missing path or metadata; truncated or corrupt storage; a required topic (depth, colour unless
        ``rgb_topic`` is None, camera info, a pose source) missing or of the wrong type — the message
        names it and lists the bag's topics; an unsupported image encoding (names the topic and the
        encoding); colour, depth and camera info of different sizes; tf frames never linked.
    """
    path = Path(path)
    if not isinstance(topics, BagTopics):
        raise InputTypeError(f"topics must be a BagTopics, got {type(topics).__name__}")
    if stats is not None and not isinstance(stats, MutableMapping):
        raise InputTypeError(f"stats must be a collections.Counter (or None), got {type(stats).__name__}")
    stats = Counter() if stats is None else stats
    reader, typestore = _open_reader(path)
    try:
        plans, image_topics, wanted = _scan(reader, typestore, path, topics, stats)
    finally:
        reader.close()
    return _frames(path, topics, plans, image_topics, wanted, stats)


def _scan(reader, ts, path: Path, topics: BagTopics, stats) -> tuple[list[_Plan], dict[str, str], set[str]]:
    """First pass: everything but the image data; returns the frames to build."""
    table = _topic_table(reader)
    _require(table, topics.depth_topic, "depth", (_IMAGE,), path)
    if topics.rgb_topic is not None:
        if topics.rgb_topic not in table:
            raise FormatError(f"bag {str(path)!r} has no colour (rgb) topic {topics.rgb_topic!r} (rgb_topic=None "
                              f"reads depth-only frames); its topics: {_list_topics(table)}")
        _require(table, topics.rgb_topic, "colour (rgb)", (_IMAGE, _COMPRESSED), path)
    _require(table, topics.camera_info_topic, "camera info", (_CAMERA_INFO,), path)
    if topics.pose_topic is not None:
        pose_topic = topics.pose_topic
        pose_type = _require(table, pose_topic, "pose", (_PWCS, _ODOM, _POSE_STAMPED), path)
        source = "pose_topic"
    elif topics.camera_pose_topic is not None and topics.camera_pose_topic in table:
        pose_topic = topics.camera_pose_topic
        pose_type = _require(table, pose_topic, "camera pose", (_PWCS,), path)
        source = "camera_pose_topic"
    else:
        pose_topic, pose_type, source = None, None, "tf"
        if topics.tf_topic not in table and topics.tf_static_topic not in table:
            raise FormatError(f"bag {str(path)!r} has no pose source: no {topics.tf_topic!r} or "
                              f"{topics.tf_static_topic!r} (tf), no {topics.camera_pose_topic!r}, and no "
                              f"pose_topic given; its topics: {_list_topics(table)}")
    tf_types = {}
    for name in (topics.tf_topic, topics.tf_static_topic):
        tf_types[name] = _optional(table, name, "tf", (_TF,), path)
    inst_type = _optional(table, topics.instance_topic, "instance", (_IMAGE,), path)
    labels_type = _optional(table, topics.labels_topic, "instance labels", (_STRING,), path)
    kp_type = _optional(table, topics.keypoints_topic, "keypoints", (_F64_ARRAY,), path)
    true_type = _optional(table, topics.true_pose_topic, "true camera pose", (_POSE_STAMPED,), path)

    image_topics = {topics.depth_topic: "depth"}
    if topics.rgb_topic is not None:
        image_topics[topics.rgb_topic] = "rgb"
    if inst_type is not None:
        image_topics[topics.instance_topic] = "instance"
    wanted = set(image_topics) | {topics.camera_info_topic}
    wanted |= {n for n, typ in tf_types.items() if typ is not None}
    for name, typ in ((pose_topic, pose_type), (topics.labels_topic, labels_type),
                      (topics.keypoints_topic, kp_type), (topics.true_pose_topic, true_type)):
        if typ is not None:
            wanted.add(name)
    connections = [c for c in reader.connections if c.topic in wanted]

    tol_pose = round(topics.pose_tolerance_s * 1e9)
    tol_sync = round(topics.sync_tolerance_s * 1e9)
    tf = _TfBuffer(tol_pose)
    images: dict[str, list[tuple[int, int]]] = {t: [] for t in image_topics}  # (stamp, ordinal)
    sizes: dict[str, tuple[int, int]] = {}
    cams, poses, labels, kps, trues = _Series(), _Series(), _Series(), _Series(), _Series()
    counts: Counter = Counter()
    distortion = False
    for conn, log_ns, raw in _iter_messages(reader, connections, path):
        topic = conn.topic
        msg = _deserialize(ts, raw, conn.msgtype, topic, path)
        counts[topic] += 1
        if topic in image_topics:
            role = image_topics[topic]
            if conn.msgtype == _IMAGE:
                _check_encoding(msg, topic, role)
                size = (int(msg.width), int(msg.height))
                if sizes.setdefault(topic, size) != size:
                    raise FormatError(f"{topic}: image size changes from {sizes[topic]} to {size}")
            images[topic].append((_stamp_ns(msg), counts[topic] - 1))
        elif topic == topics.camera_info_topic:
            cam, dist = _camera_of(msg, topic)
            distortion |= dist
            cams.add(_stamp_ns(msg), cam)
        elif topic in tf_types:
            for tr in msg.transforms:
                tf.add(_norm_frame(tr.header.frame_id), _norm_frame(tr.child_frame_id), _stamp_ns(tr),
                       _vec_of(tr.transform.translation, topic), _quat_of(tr.transform.rotation, topic),
                       topic == topics.tf_static_topic, topic)
        elif topic == pose_topic:
            T = _pose_of(msg.pose.pose if pose_type != _POSE_STAMPED else msg.pose, topic)
            cov = None
            if pose_type != _POSE_STAMPED:
                cov = np.asarray(msg.pose.covariance, dtype=float)
                if cov.shape != (36,) or not np.all(np.isfinite(cov)):
                    raise FormatError(f"{topic}: a pose covariance is not 36 finite numbers")
                cov = None if not np.any(cov) else cov.reshape(6, 6)
            child = topics.pose_frame or (_norm_frame(msg.child_frame_id) if pose_type == _ODOM else None) \
                or topics.camera_frame
            poses.add(_stamp_ns(msg), (T, cov, _norm_frame(msg.header.frame_id) or topics.map_frame,
                                       _norm_frame(child)))
        elif topic == topics.labels_topic:
            labels.add(log_ns, _labels_of(str(msg.data), topic))
        elif topic == topics.keypoints_topic:
            kps.add(log_ns, _keypoints_of(msg, topic))
        elif topic == topics.true_pose_topic:
            trues.add(_stamp_ns(msg), _pose_of(msg.pose, topic))
    # a storage file cut short can still read cleanly up to the cut: compare with the bag's own counts
    for topic in wanted:
        listed = table.get(topic, (None, 0))[1]
        if path.is_dir() and counts[topic] < listed:
            raise FormatError(f"bag {str(path)!r} is truncated: {topic} has {counts[topic]} of the {listed} "
                              "messages its metadata lists")
    if distortion:
        logger.warning("%s: non-zero distortion coefficients in %s are ignored (pinhole model)", path,
                       topics.camera_info_topic)
    if counts[topics.camera_info_topic] == 0:
        raise FormatError(f"bag {str(path)!r}: camera info topic {topics.camera_info_topic!r} has no messages")
    for s in (cams, poses, labels, kps, trues):
        s.finalize()
    tf.finalize()
    cam_size = {(c.width, c.height) for c in cams.values}
    for topic, size in sizes.items():
        if size not in cam_size:
            raise FormatError(f"{topic}: images of {size[0]}x{size[1]} do not match the camera info "
                              f"{topics.camera_info_topic} ({', '.join(f'{w}x{h}' for w, h in sorted(cam_size))})")
    cam_frame, map_frame = _norm_frame(topics.camera_frame), _norm_frame(topics.map_frame)
    if source == "tf":
        tf.check_linked(map_frame, cam_frame, "map_frame to camera_frame")
    else:
        for parent, child in sorted({(v[2], v[3]) for v in poses.values}):
            tf.check_linked(map_frame, parent, f"{pose_topic}'s header.frame_id to map_frame")
            tf.check_linked(child, cam_frame, f"{pose_topic}'s pose frame to camera_frame")
    stats[f"pose_source_{source}"] = stats.get(f"pose_source_{source}", 0) + 1

    rgb_series = _Series()
    if topics.rgb_topic is not None:
        for ns, o in images[topics.rgb_topic]:
            rgb_series.add(ns, (ns, o))
        rgb_series.finalize()
    inst_series = _Series()
    if inst_type is not None:
        for ns, o in images[topics.instance_topic]:
            inst_series.add(ns, (ns, o))
        inst_series.finalize()
    sigma_cov = None
    if topics.pose_sigma_m is not None:
        sigma_cov = np.diag([topics.pose_sigma_rad ** 2] * 3 + [topics.pose_sigma_m ** 2] * 3)

    plans: list[_Plan] = []
    for ns, o in sorted(images[topics.depth_topic]):
        stats["depth_messages"] = stats.get("depth_messages", 0) + 1
        rgb_o = None
        if topics.rgb_topic is not None:
            rgb_o = rgb_series.nearest(ns, tol_sync)
            if rgb_o is None:
                stats["skipped_unsynced"] = stats.get("skipped_unsynced", 0) + 1
                continue
        pose = _pose_at(ns, source, poses, tf, map_frame, cam_frame, tol_pose, sigma_cov)
        if pose is None:
            stats["skipped_no_pose"] = stats.get("skipped_no_pose", 0) + 1
            continue
        cam = cams.nearest(ns, 2**62)
        labels_now = labels.latest(ns + tol_sync) if labels.values else None
        kp = kps.nearest(ns, tol_sync) if kps.values else None
        T_true = trues.nearest(ns, tol_sync) if trues.values else None
        plans.append(_Plan(ns, (ns, o), rgb_o, inst_series.nearest(ns, tol_sync) if inst_type else None, cam,
                           pose[0], pose[1], None if labels_now is None else dict(labels_now),
                           None if kp is None else kp.copy(), None if T_true is None else T_true.copy()))
    return plans, image_topics, wanted


def _pose_at(ns: int, source: str, poses: _Series, tf: _TfBuffer, map_frame: str, cam_frame: str,
             tol_ns: int, sigma_cov: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None] | None:
    if source == "tf":
        T = tf.lookup(map_frame, cam_frame, ns)
        return None if T is None else (T, None if sigma_cov is None else sigma_cov.copy())
    sample = poses.nearest(ns, tol_ns)
    if sample is None:
        return None
    T_pc, cov_ros, parent, child = sample
    T_mp = tf.lookup(map_frame, parent, ns)
    T_cc = tf.lookup(child, cam_frame, ns)
    if T_mp is None or T_cc is None:
        return None
    if cov_ros is None:
        cov = None if sigma_cov is None else sigma_cov.copy()
    else:
        cov = pose_cov_from_ros(cov_ros, T_pc)
        if child != cam_frame:
            A = _adjoint(invert_pose(T_cc))
            cov = A @ cov @ A.T
    T = T_pc if parent == map_frame and child == cam_frame else T_mp @ T_pc @ T_cc
    return T, cov


def _frames(path: Path, topics: BagTopics, plans: list[_Plan], image_topics: dict[str, str], wanted: set[str],
            stats) -> Iterator[Frame]:
    """Second pass: decode the images the plans need, yield frames in stamp order.

    It reads the same connections as the first pass (so the messages come in the same order and the
    per-topic ordinals agree) and checks each image's stamp against the one the first pass saw."""
    if not plans:
        return
    refs: Counter = Counter()
    expect: dict[tuple[str, int], int] = {}
    for p in plans:
        refs[(topics.depth_topic, p.depth[1])] += 1
        expect[(topics.depth_topic, p.depth[1])] = p.depth[0]
        if p.rgb is not None:
            refs[(topics.rgb_topic, p.rgb[1])] += 1
            expect[(topics.rgb_topic, p.rgb[1])] = p.rgb[0]
        if p.instance is not None:
            refs[(topics.instance_topic, p.instance[1])] += 1
            expect[(topics.instance_topic, p.instance[1])] = p.instance[0]
    reader, ts = _open_reader(path)
    try:
        connections = [c for c in reader.connections if c.topic in wanted]
        ordinals: Counter = Counter()
        cache: dict[tuple[str, int], np.ndarray] = {}
        k = 0

        def take(key):
            refs[key] -= 1
            arr = cache[key]
            if refs[key] == 0:
                del cache[key]
                return arr
            return arr.copy()

        for conn, _, raw in _iter_messages(reader, connections, path):
            if conn.topic not in image_topics:
                continue
            key = (conn.topic, ordinals[conn.topic])
            ordinals[conn.topic] += 1
            if refs.get(key, 0) <= 0:
                continue
            msg = _deserialize(ts, raw, conn.msgtype, conn.topic, path)
            if _stamp_ns(msg) != expect[key]:
                raise FormatError(f"bag {str(path)!r} changed while it was read: message {key[1]} of "
                                  f"{conn.topic} has another stamp than in the first pass")
            role = image_topics[conn.topic]
            cache[key] = _decode_compressed(msg, conn.topic) if conn.msgtype == _COMPRESSED \
                else _decode_image(msg, conn.topic, role)
            while k < len(plans):
                p = plans[k]
                keys = [(topics.depth_topic, p.depth[1])]
                if p.rgb is not None:
                    keys.append((topics.rgb_topic, p.rgb[1]))
                if p.instance is not None:
                    keys.append((topics.instance_topic, p.instance[1]))
                if not all(kk in cache for kk in keys):
                    break
                depth = take(keys[0])
                rgb = take(keys[1]) if p.rgb is not None else None
                inst = take(keys[-1]) if p.instance is not None else None
                H, W = p.camera.height, p.camera.width
                for name, arr in (("depth", depth), ("colour", rgb), ("instance", inst)):
                    if arr is not None and arr.shape[:2] != (H, W):
                        raise FormatError(f"bag {str(path)!r}: a {name} image of {arr.shape[1]}x{arr.shape[0]} "
                                          f"does not match the camera info ({W}x{H})")
                stats["frames"] = stats.get("frames", 0) + 1
                yield Frame(t=_t_of(p.ns), camera=p.camera, T_world_cam=p.T, depth=depth, rgb=rgb,
                            pose_cov=p.cov, instance=inst, instance_labels=p.labels, person_keypoints=p.keypoints,
                            agent="robot", T_world_cam_true=p.T_true)
                k += 1
        if k < len(plans):
            raise FormatError(f"bag {str(path)!r} changed or is corrupt: {len(plans) - k} frame(s) found in the "
                              "first pass are missing in the second")
    finally:
        reader.close()


def read_person_poses(path: str | Path, topics: BagTopics = BagTopics()) -> np.ndarray:
    """The person's true poses an exported bag carries on ``topics.person_topic``.

    Returns
    -------
    ndarray, shape (N, 4)
        Columns ``t`` (seconds), ``x``, ``y`` (metres, ``map_frame``), ``yaw`` (body yaw + head yaw, radians,
        wrapped to (-π, π]), in time order; empty (0, 4) when the bag has no such topic.
    """
    path = Path(path)
    if not isinstance(topics, BagTopics):
        raise InputTypeError(f"topics must be a BagTopics, got {type(topics).__name__}")
    reader, ts = _open_reader(path)
    rows = []
    try:
        table = _topic_table(reader)
        if _optional(table, topics.person_topic, "person pose", (_POSE_STAMPED,), path) is None:
            return np.zeros((0, 4))
        connections = [c for c in reader.connections if c.topic == topics.person_topic]
        for conn, _, raw in _iter_messages(reader, connections, path):
            msg = _deserialize(ts, raw, conn.msgtype, conn.topic, path)
            T = _pose_of(msg.pose, conn.topic)
            rows.append((_t_of(_stamp_ns(msg)), T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])))
    finally:
        reader.close()
    rows.sort(key=lambda r: r[0])
    return np.array(rows, dtype=float).reshape(-1, 4)

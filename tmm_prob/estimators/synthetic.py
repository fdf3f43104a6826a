"""Synthetic camera observation streams (no rendering of meshes): for estimator tests and benchmarks.

A :class:`SyntheticCamera` looks at point objects from a true camera pose and
produces what perception would: camera-frame detections with bearing/range
noise of a known model, a per-object centroid offset (the partial-view error
of a real mask centroid, fixed per object), missed detections, false
positives, the localiser's *estimated* pose (the true pose perturbed with
the stated pose covariance) and a z-buffered depth image in which every
object is a disc at its depth in front of a wall — enough for the negative
information of the factor-graph estimator to be exercised on its real code
path.  It is deliberately simple and fast (a 1-hour stream at 10 Hz takes
seconds to generate); the household simulator (:mod:`tmm_prob.sim`) is the
realistic source.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..observation import Observation, SensorView
from ..world.geometry import CameraIntrinsics, camera_pose, invert_pose

__all__ = ["SyntheticSensorParams", "SyntheticCamera", "look_at"]


@dataclass(frozen=True)
class SyntheticSensorParams:
    """Noise and geometry of a :class:`SyntheticCamera`.

    Attributes
    ----------
    width, height : int
        Image size, pixels (320 x 240).
    hfov_deg : float
        Horizontal field of view, degrees (70).
    max_range_m : float
        Objects farther than this are not detected, metres (6).
    detection_probability : float
        Recall on visible objects (0.9).
    bearing_sigma_rad : float
        Bearing noise, radians (0.01).
    range_sigma_m, range_sigma_per_m2 : float
        Range noise ``range_sigma_m + range_sigma_per_m2 r²`` (0.02 m, 0.005 /m).
    bias_sigma_m : float
        1-sigma of the fixed per-object offset of the observed centroid, metres (0.0).
    pose_sigma_rad, pose_sigma_m : float
        Localiser error 1-sigma, rotation and translation (0.005 rad, 0.01 m).
    false_positives_per_frame : float
        Mean number of false positives per frame (Poisson), of a random known class (0).
    object_radius_m : float
        Radius of the disc an object occupies in the depth image, metres (0.06).
    background_depth_m : float
        Depth of the wall behind everything, metres (9).
    """

    width: int = 320
    height: int = 240
    hfov_deg: float = 70.0
    max_range_m: float = 6.0
    detection_probability: float = 0.9
    bearing_sigma_rad: float = 0.01
    range_sigma_m: float = 0.02
    range_sigma_per_m2: float = 0.005
    bias_sigma_m: float = 0.0
    pose_sigma_rad: float = 0.005
    pose_sigma_m: float = 0.01
    false_positives_per_frame: float = 0.0
    object_radius_m: float = 0.06
    background_depth_m: float = 9.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.detection_probability <= 1.0:
            raise ValidationError(f"detection_probability must be in [0, 1], got {self.detection_probability!r}")
        for name in ("bearing_sigma_rad", "range_sigma_m", "pose_sigma_rad", "pose_sigma_m", "max_range_m",
                     "object_radius_m", "background_depth_m"):
            if not getattr(self, name) > 0:
                raise ValidationError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("range_sigma_per_m2", "bias_sigma_m", "false_positives_per_frame"):
            if not getattr(self, name) >= 0:
                raise ValidationError(f"{name} must be >= 0, got {getattr(self, name)!r}")

    @property
    def pose_cov(self) -> np.ndarray:
        """The localiser covariance (6, 6), GTSAM Pose3 tangent order."""
        return np.diag([self.pose_sigma_rad**2] * 3 + [self.pose_sigma_m**2] * 3)


def look_at(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``T_world_cam`` (4, 4) of a camera at ``position`` whose optical axis points at ``target``."""
    position = np.asarray(position, dtype=float)
    d = np.asarray(target, dtype=float) - position
    yaw = float(np.arctan2(d[1], d[0]))
    pitch = float(np.arctan2(d[2], np.hypot(d[0], d[1])))
    return camera_pose(position, yaw, pitch)


class SyntheticCamera:
    """Detections of point objects from a camera pose, with a known noise model (see the module docstring).

    Parameters
    ----------
    params : SyntheticSensorParams
    classes : sequence of str
        Class of each object (the order of the positions passed to :meth:`observe`).
    rng : numpy.random.Generator
        Source of all randomness (the per-object offsets are drawn here once).
    object_ids : sequence of str, optional
        Ground-truth ids, stored in ``Observation.source_id`` (diagnostics only).
    """

    def __init__(
        self,
        params: SyntheticSensorParams,
        classes: Sequence[str],
        rng: np.random.Generator,
        object_ids: Sequence[str] | None = None,
    ) -> None:
        self.params = params
        self.classes = list(classes)
        self.object_ids = None if object_ids is None else list(object_ids)
        self.rng = rng
        self.camera = CameraIntrinsics.from_fov(params.width, params.height, params.hfov_deg)
        self.bias = rng.normal(0.0, params.bias_sigma_m, size=(len(self.classes), 3)) if params.bias_sigma_m > 0 \
            else np.zeros((len(self.classes), 3))
        self._known = sorted(set(self.classes))

    def _range_sigma(self, r: np.ndarray) -> np.ndarray:
        return self.params.range_sigma_m + self.params.range_sigma_per_m2 * r * r

    def visible(self, positions: np.ndarray, T_true: np.ndarray, extra_occluders: np.ndarray | None = None):
        """Which objects the camera sees (in view, in range, not occluded) and the rendered depth image.

        Parameters
        ----------
        positions : ndarray, shape (N, 3)
            True object positions, world frame.
        T_true : ndarray, shape (4, 4)
            True camera pose.
        extra_occluders : ndarray, shape (M, 4), optional
            Spheres (x, y, z, radius) that occlude but are never detected (e.g. a person).

        Returns
        -------
        visible : ndarray of bool, shape (N,)
        depth : ndarray, shape (H, W), float32
        """
        p = self.params
        cam = self.camera
        spheres = np.hstack([np.asarray(positions, float).reshape(-1, 3),
                             np.full((len(positions), 1), p.object_radius_m)])
        if extra_occluders is not None and len(extra_occluders):
            spheres = np.vstack([spheres, np.asarray(extra_occluders, dtype=float).reshape(-1, 4)])
        pc = (spheres[:, :3] - T_true[:3, 3]) @ T_true[:3, :3]
        uv, z = cam.project(pc)
        depth = np.full((cam.height, cam.width), p.background_depth_m, dtype=np.float32)
        owner = np.full((cam.height, cam.width), -1, dtype=int)
        order = np.argsort(-z)  # far to near: nearer discs overwrite
        for k in order:
            if z[k] <= 0.05 or not np.all(np.isfinite(uv[k])):
                continue
            rad = cam.fx * spheres[k, 3] / z[k]
            u, v = uv[k]
            c0, c1 = int(max(np.floor(u - rad), 0)), int(min(np.ceil(u + rad), cam.width))
            r0, r1 = int(max(np.floor(v - rad), 0)), int(min(np.ceil(v + rad), cam.height))
            if c0 >= c1 or r0 >= r1:
                continue
            cc, rr = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
            disc = (cc - u) ** 2 + (rr - v) ** 2 <= rad * rad
            front = max(z[k] - spheres[k, 3], 0.05)
            block = depth[r0:r1, c0:c1]
            upd = disc & (front < block)
            block[upd] = front
            owner[r0:r1, c0:c1][upd] = k
        n = len(positions)
        rng_m = np.linalg.norm(pc[:n], axis=1)
        inside = cam.in_image(uv[:n]) & (z[:n] > 0.05) & (rng_m <= p.max_range_m)
        vis = np.zeros(n, dtype=bool)
        for k in np.flatnonzero(inside):
            col, row = int(uv[k, 0]), int(uv[k, 1])
            vis[k] = owner[row, col] == k
        return vis, depth

    def observe(
        self,
        positions: np.ndarray,
        T_true: np.ndarray,
        t: float,
        extra_occluders: np.ndarray | None = None,
        present: np.ndarray | None = None,
    ) -> tuple[list[Observation], SensorView]:
        """One frame: the detections and the sensor view (with the *estimated* pose).

        Parameters
        ----------
        positions : ndarray, shape (N, 3)
            True positions.
        T_true : ndarray, shape (4, 4)
            True camera pose.
        t : float
            Time stamp, seconds.
        extra_occluders : ndarray, shape (M, 4), optional
        present : ndarray of bool, shape (N,), optional
            Objects that exist in the scene (others are neither rendered nor detected).
        """
        import gtsam

        p = self.params
        rng = self.rng
        positions = np.asarray(positions, dtype=float)
        idx_present = np.arange(len(positions)) if present is None else np.flatnonzero(present)
        vis_sub, depth = self.visible(positions[idx_present], T_true, extra_occluders)
        vis = np.zeros(len(positions), dtype=bool)
        vis[idx_present[vis_sub]] = True
        xi = rng.normal(0.0, 1.0, 6) * np.sqrt(np.diag(p.pose_cov))
        T_est = T_true @ gtsam.Pose3.Expmap(xi).matrix()
        T_cam_world = invert_pose(T_true)
        obs: list[Observation] = []
        for k in np.flatnonzero(vis):
            if rng.random() >= p.detection_probability:
                continue
            pc_true = T_cam_world[:3, :3] @ (positions[k] + self.bias[k]) + T_cam_world[:3, 3]
            obs.append(self._detection(self.classes[k], pc_true, T_est, t,
                                       None if self.object_ids is None else self.object_ids[k]))
        for _ in range(rng.poisson(p.false_positives_per_frame) if p.false_positives_per_frame > 0 else 0):
            cam = self.camera
            zz = rng.uniform(0.5, p.max_range_m * 0.9)
            pc_true = cam.backproject(rng.uniform(0, cam.width), rng.uniform(0, cam.height), zz)
            obs.append(self._detection(self._known[rng.integers(len(self._known))], pc_true, T_est, t, None))
        order = rng.permutation(len(obs))
        obs = [obs[i] for i in order]
        return obs, SensorView(self.camera, T_est, p.pose_cov, depth, p.max_range_m)

    def _detection(self, cls: str, pc_true: np.ndarray, T_est: np.ndarray, t: float, source: str | None) -> Observation:
        """A noisy camera-frame detection of the point ``pc_true`` (true camera frame) and its covariances."""
        p = self.params
        rng = self.rng
        r = float(np.linalg.norm(pc_true))
        u = pc_true / r
        # bearing noise: perpendicular perturbation of the unit vector
        a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(u, a)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        db = rng.normal(0.0, p.bearing_sigma_rad, 2)
        u_n = u + db[0] * e1 + db[1] * e2
        u_n /= np.linalg.norm(u_n)
        sr = float(self._range_sigma(np.array(r)))
        r_n = r + rng.normal(0.0, sr)
        pc = u_n * r_n
        n_px = max(1, int(round(np.pi * (self.camera.fx * p.object_radius_m / max(pc_true[2], 0.05)) ** 2)))
        cov_cam = sr**2 * np.outer(u, u) + (r * p.bearing_sigma_rad) ** 2 * (np.eye(3) - np.outer(u, u))
        Rot = T_est[:3, :3]
        x, y, z = pc
        J = np.hstack([-Rot @ np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]), Rot])
        mean = Rot @ pc + T_est[:3, 3]
        cov = Rot @ cov_cam @ Rot.T + J @ p.pose_cov @ J.T
        cov = 0.5 * (cov + cov.T)
        return Observation(cls, mean, cov, 1.0, float(t), pc, cov_cam, T_est.copy(), p.pose_cov.copy(),
                           n_points=n_px, source_id=source)


def _separated_points(rng: np.random.Generator, n: int, low: np.ndarray, high: np.ndarray, min_sep_m: float,
                      avoid: np.ndarray | None = None, max_tries: int = 10000) -> np.ndarray:
    """``n`` uniform points in a box, pairwise (and from ``avoid``) at least ``min_sep_m`` apart (floor plane)."""
    pts: list[np.ndarray] = []
    others = [] if avoid is None else [a for a in np.asarray(avoid, dtype=float).reshape(-1, 3)]
    for _ in range(max_tries):
        if len(pts) == n:
            break
        x = rng.uniform(low, high)
        if all(np.hypot(*(x - q)[:2]) >= min_sep_m for q in pts + others):
            pts.append(x)
    if len(pts) < n:
        raise ValidationError(f"could not place {n} points {min_sep_m} m apart in the box {low}..{high}")
    return np.array(pts)


def _view_of(cam: SyntheticCamera, target: np.ndarray, positions: np.ndarray, avoid: np.ndarray,
             rng: np.random.Generator, distance_m: float = 1.6, height_m: float = 1.3) -> np.ndarray:
    """A camera pose looking at ``target`` from ``distance_m`` away that does not see ``avoid`` (best effort)."""
    best = None
    for _ in range(64):
        a = rng.uniform(-np.pi, np.pi)
        pos = np.array([target[0] + distance_m * np.cos(a), target[1] + distance_m * np.sin(a), height_m])
        T = look_at(pos, target)
        vis, _ = cam.visible(np.vstack([target, avoid]), T)
        if vis[0] and not vis[1:].any():
            return T
        if best is None and vis[0]:
            best = T
    return best if best is not None else look_at(np.array([target[0] - distance_m, target[1], height_m]), target)


def relocation_trial(
    make_estimator,
    rng: np.random.Generator,
    order: str = "old_first",
    n_same: int = 3,
    n_other: int = 5,
    sensor: SyntheticSensorParams | None = None,
    frames_per_view: int = 8,
) -> dict:
    """One randomised relocation trial: ``n_same`` instances of a class, one moved while out of view.

    The robot first sweeps the room (everything seen in place), then one
    instance is moved to a random place at least 1 m from every other object.
    With ``order="old_first"`` the robot looks at the old place (now empty),
    then at the new place; with ``"new_first"`` it looks at the new place,
    then at the old place; ``"new_old_new"`` looks at the new place again
    afterwards.  Views are chosen so that the other place is out of view.

    Parameters
    ----------
    make_estimator : callable
        ``make_estimator()`` returns a fresh estimator (the protocol of :mod:`tmm_prob.estimators.base`).
    rng : numpy.random.Generator
    order : {"old_first", "new_first", "new_old_new"}
    n_same, n_other : int
        Instances of the contested class and distractor objects of other classes.
    sensor : SyntheticSensorParams, optional
    frames_per_view : int
        Frames spent at each view.

    Returns
    -------
    dict
        ``resolved`` (bool: the moved object's own id ends within 0.3 m of the new place and no other
        instance of its class does), ``moved_id``, ``closest_id`` (the id nearest the new place at the end),
        ``error_m`` (distance of the moved id's estimate from the new place).
    """
    from ..belief import BeliefState

    if order not in ("old_first", "new_first", "new_old_new"):
        raise ValidationError(f"order must be 'old_first', 'new_first' or 'new_old_new', got {order!r}")
    sensor = SyntheticSensorParams() if sensor is None else sensor
    classes = ["mug"] * n_same + [f"thing{k}" for k in range(n_other)]
    ids = [f"mug_{k}" for k in range(n_same)] + [f"thing{k}_0" for k in range(n_other)]
    low, high = np.array([0.5, 0.5, 0.6]), np.array([5.5, 4.5, 1.0])
    pos = _separated_points(rng, len(classes), low, high, 0.8)
    truth0 = BeliefState.from_arrays(ids, classes, pos)
    cam = SyntheticCamera(sensor, classes, rng, ids)
    est = make_estimator()
    est.initialize(truth0)
    t = 0.0
    dt = 0.1
    # sweep the room from two corners
    for corner, target in (((-0.8, -0.8, 1.4), (3.5, 3.0, 0.8)), ((6.8, 5.8, 1.4), (2.5, 2.0, 0.8))):
        for f in range(frames_per_view):
            jitter = rng.normal(0.0, 0.3, 3) * [1, 1, 0]
            obs, sv = cam.observe(pos, look_at(np.array(corner), np.array(target) + jitter), t)
            est.update(obs, t, sv)
            t += dt
    moved = int(rng.integers(n_same))
    old = pos[moved].copy()
    new = _separated_points(rng, 1, low, high, 1.2, avoid=np.delete(pos, moved, axis=0))[0]
    while np.hypot(*(new - old)[:2]) < 1.5:
        new = _separated_points(rng, 1, low, high, 1.2, avoid=np.delete(pos, moved, axis=0))[0]
    t += 30.0  # the robot was away while the object moved
    pos_after = pos.copy()
    pos_after[moved] = new
    views = {"old": _view_of(cam, old, pos_after, new[None], rng), "new": _view_of(cam, new, pos_after, old[None], rng)}
    sequence = {"old_first": ("old", "new"), "new_first": ("new", "old"), "new_old_new": ("new", "old", "new")}[order]
    for name in sequence:
        for f in range(frames_per_view):
            T = views[name].copy()
            T[:3, 3] += rng.normal(0.0, 0.02, 3)
            obs, sv = cam.observe(pos_after, T, t)
            est.update(obs, t, sv)
            t += dt
    b = est.belief()
    mug_ids = ids[:n_same]
    d = np.array([np.linalg.norm(b[i].mean - new) for i in mug_ids])
    closest = mug_ids[int(np.argmin(d))]
    resolved = bool(d[moved] <= 0.3 and np.all(np.delete(d, moved) > 0.3))
    return {"resolved": resolved, "moved_id": mug_ids[moved], "closest_id": closest, "error_m": float(d[moved])}

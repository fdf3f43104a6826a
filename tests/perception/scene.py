"""Small scenes rendered with Open3D's RaycastingScene for the perception tests.

The renders are real ray casts of triangle meshes (boxes, spheres, a simple
articulated person), producing the z-depth and instance images a simulator
would; nothing here is a mock of the perception code.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tmm_prob.observation import PERSON_CLASS, Frame
from tmm_prob.world.geometry import CameraIntrinsics, camera_pose, rotation_z


@dataclass
class Body:
    """A mesh with an instance value and a label."""

    vertices: np.ndarray
    triangles: np.ndarray
    object_id: str
    cls: str


def box(center, size, yaw: float = 0.0, object_id: str = "box_0", cls: str = "book") -> Body:
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_box(*size)
    v = np.asarray(m.vertices) - np.asarray(size) / 2.0
    v = v @ rotation_z(yaw).T + np.asarray(center, float)
    return Body(v, np.asarray(m.triangles), object_id, cls)


def sphere(center, radius, object_id: str = "ball_0", cls: str = "apple") -> Body:
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius, resolution=24)
    return Body(np.asarray(m.vertices) + np.asarray(center, float), np.asarray(m.triangles), object_id, cls)


# person model, body frame: x forward, y left, z up; feet at the origin
_PERSON_CYLINDERS = [  # (centre, (semi-axis x, semi-axis y, height)): elliptic cylinders
    ((0.0, 0.0, 1.175), (0.11, 0.20, 0.55)),   # torso 0.90 .. 1.45
    ((0.0, 0.09, 0.45), (0.07, 0.065, 0.90)),  # left leg
    ((0.0, -0.09, 0.45), (0.07, 0.065, 0.90)),  # right leg
    ((0.0, 0.25, 1.15), (0.045, 0.045, 0.55)),  # left arm
    ((0.0, -0.25, 1.15), (0.045, 0.045, 0.55)),  # right arm
    ((0.0, 0.0, 1.50), (0.05, 0.05, 0.10)),    # neck
]
_HEAD = ((0.0, 0.0, 1.62), 0.11)
#: COCO-17 keypoints of the model (body frame): joints at the centre of the limbs, face points on the surface.
PERSON_KEYPOINTS_BODY = np.array([
    [0.11, 0.0, 1.62],     # nose
    [0.095, 0.035, 1.65],  # left eye
    [0.095, -0.035, 1.65],  # right eye
    [0.0, 0.11, 1.62],     # left ear
    [0.0, -0.11, 1.62],    # right ear
    [0.0, 0.18, 1.42],     # left shoulder
    [0.0, -0.18, 1.42],    # right shoulder
    [0.0, 0.25, 1.15],     # left elbow
    [0.0, -0.25, 1.15],    # right elbow
    [0.0, 0.25, 0.90],     # left wrist
    [0.0, -0.25, 0.90],    # right wrist
    [0.0, 0.10, 0.92],     # left hip
    [0.0, -0.10, 0.92],    # right hip
    [0.0, 0.09, 0.50],     # left knee
    [0.0, -0.09, 0.50],    # right knee
    [0.0, 0.09, 0.08],     # left ankle
    [0.0, -0.09, 0.08],    # right ankle
])


def person(position_xy, yaw: float, object_id: str = "person") -> tuple[list[Body], np.ndarray]:
    """Meshes of the person model standing at ``position_xy`` facing ``yaw``, and its world keypoints (17, 3)."""
    import open3d as o3d

    R = rotation_z(yaw)
    t = np.array([position_xy[0], position_xy[1], 0.0])
    verts, tris = [], []
    offset = 0
    for c, (ax, ay, h) in _PERSON_CYLINDERS:
        m = o3d.geometry.TriangleMesh.create_cylinder(radius=1.0, height=h, resolution=32)
        v = np.asarray(m.vertices) * np.array([ax, ay, 1.0]) + np.asarray(c)
        verts.append(v)
        tris.append(np.asarray(m.triangles) + offset)
        offset += len(v)
    m = o3d.geometry.TriangleMesh.create_sphere(_HEAD[1], resolution=16)
    verts.append(np.asarray(m.vertices) + np.asarray(_HEAD[0]))
    tris.append(np.asarray(m.triangles) + offset)
    V = np.vstack(verts) @ R.T + t
    body = Body(V, np.vstack(tris), object_id, PERSON_CLASS)
    return [body], PERSON_KEYPOINTS_BODY @ R.T + t


def floor_and_wall(x_wall: float = 6.0) -> list[Body]:
    """A floor (z = 0) and a wall (x = x_wall): background, labelled instance 0."""
    return [
        box((2.0, 0.0, -0.05), (12.0, 12.0, 0.1), object_id="", cls=""),
        box((x_wall + 0.05, 0.0, 1.5), (0.1, 12.0, 3.0), object_id="", cls=""),
    ]


@dataclass
class Render:
    depth: np.ndarray
    instance: np.ndarray
    labels: dict = field(default_factory=dict)
    points_world: np.ndarray | None = None


def render(bodies: list[Body], camera: CameraIntrinsics, T_world_cam: np.ndarray) -> Render:
    """Ray-cast z-depth (float32, 0 = no return) and instance image (int32, 0 = background) of ``bodies``.

    Bodies with an empty ``object_id`` are background (instance 0).
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    geom_to_instance = {}
    labels = {}
    next_value = 1
    for b in bodies:
        gid = scene.add_triangles(
            o3d.core.Tensor(np.asarray(b.vertices, np.float32)), o3d.core.Tensor(np.asarray(b.triangles, np.uint32))
        )
        if b.object_id:
            geom_to_instance[gid] = next_value
            labels[next_value] = (b.object_id, b.cls)
            next_value += 1
        else:
            geom_to_instance[gid] = 0
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    dirs = camera.pixel_rays() @ R.T  # camera-frame z component 1 -> t_hit is z-depth
    origins = np.broadcast_to(t, dirs.shape)
    rays = np.concatenate([origins, dirs], axis=-1).astype(np.float32)
    out = scene.cast_rays(o3d.core.Tensor(rays))
    depth = out["t_hit"].numpy().astype(np.float32)
    gids = out["geometry_ids"].numpy().astype(np.int64)
    hit = np.isfinite(depth)
    depth[~hit] = 0.0
    instance = np.zeros(depth.shape, np.int32)
    for gid, value in geom_to_instance.items():
        instance[hit & (gids == gid)] = value
    pts = origins + dirs * np.where(hit, depth, 0.0)[..., None]
    return Render(depth, instance, labels, pts)


def make_frame(
    bodies: list[Body],
    camera: CameraIntrinsics,
    T_world_cam: np.ndarray,
    keypoints: np.ndarray | None = None,
    pose_cov: np.ndarray | None = None,
    t: float = 0.0,
) -> tuple[Frame, Render]:
    r = render(bodies, camera, T_world_cam)
    frame = Frame(
        t=t, camera=camera, T_world_cam=T_world_cam, depth=r.depth, pose_cov=pose_cov, instance=r.instance,
        instance_labels=r.labels, person_keypoints=keypoints,
    )
    return frame, r


def look_at_pose(eye, target) -> np.ndarray:
    """``T_world_cam`` of a camera at ``eye`` looking at ``target`` (no roll)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    d = target - eye
    yaw = float(np.arctan2(d[1], d[0]))
    pitch = float(np.arctan2(d[2], np.hypot(d[0], d[1])))
    return camera_pose(eye, yaw, pitch)

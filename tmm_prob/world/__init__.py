"""World models: occupancy grids and geometry (poses, intrinsics, frames)."""

from .geometry import (
    CameraIntrinsics,
    camera_pose,
    camera_rotation,
    invert_pose,
    make_pose,
    rotation_z,
    transform_points,
    yaw_of,
)
from .occupancy import OccupancyGrid, load_map, save_map
from .planning import GridPath, shortest_path, snap_to_free

__all__ = [
    "CameraIntrinsics",
    "camera_pose",
    "camera_rotation",
    "invert_pose",
    "make_pose",
    "rotation_z",
    "transform_points",
    "yaw_of",
    "OccupancyGrid",
    "load_map",
    "save_map",
    "GridPath",
    "shortest_path",
    "snap_to_free",
]

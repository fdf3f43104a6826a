import numpy as np
import pytest

from tmm_prob.errors import ValidationError
from tmm_prob.world.geometry import (
    CameraIntrinsics,
    camera_pose,
    invert_pose,
    transform_points,
    yaw_of,
)


def test_from_fov_and_K():
    cam = CameraIntrinsics.from_fov(320, 240, 60.0)
    assert cam.fx == pytest.approx(160 / np.tan(np.radians(30)))
    assert cam.hfov_deg == pytest.approx(60.0)
    cam2 = CameraIntrinsics.from_K(cam.K, 320, 240)
    assert cam2 == cam
    with pytest.raises(ValidationError, match="hfov_deg"):
        CameraIntrinsics.from_fov(320, 240, 200)
    with pytest.raises(ValidationError, match="K must be"):
        CameraIntrinsics.from_K(np.ones((3, 3)), 10, 10)
    with pytest.raises(ValidationError, match="width"):
        CameraIntrinsics(100, 100, 50, 50, 0, 10)


def test_project_backproject_round_trip():
    cam = CameraIntrinsics.from_fov(320, 240, 60.0)
    rng = np.random.default_rng(0)
    p = rng.uniform([-1, -1, 0.5], [1, 1, 5], size=(50, 3))
    uv, z = cam.project(p)
    np.testing.assert_allclose(cam.backproject(uv[:, 0], uv[:, 1], z), p)
    uv_behind, _ = cam.project([[0, 0, -1.0]])
    assert np.isnan(uv_behind).all()
    assert cam.in_image([[0, 0], [319.9, 239.9], [320, 10], [np.nan, 1]]).tolist() == [True, True, False, False]


def test_camera_pose_axes_follow_conventions():
    T = camera_pose([1.0, 2.0, 1.1], yaw=np.pi / 2)
    # the optical axis (camera z) looks along the yaw: world +y
    np.testing.assert_allclose(T[:3, 2], [0, 1, 0], atol=1e-12)
    # camera x is to the right (world +x when facing +y), camera y points down
    np.testing.assert_allclose(T[:3, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)
    assert yaw_of(T) == pytest.approx(np.pi / 2)
    # a point 2 m in front of the camera
    p_cam = transform_points(invert_pose(T), [1.0, 4.0, 1.1])
    np.testing.assert_allclose(p_cam, [0, 0, 2], atol=1e-12)
    up = camera_pose([0, 0, 0], yaw=0.0, pitch=0.3)
    assert up[2, 2] == pytest.approx(np.sin(0.3))

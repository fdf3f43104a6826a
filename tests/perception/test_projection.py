"""Mask + depth -> 3-D on ray-cast renders; pose-covariance propagation against GTSAM."""

from collections import Counter

import numpy as np
import pytest
from scipy import ndimage, stats

from tmm_prob.errors import ValidationError
from tmm_prob.perception import (
    CameraIntrinsics,
    ProjectionParams,
    erode_mask,
    observation_from_projection,
    point_pose_jacobian,
    project_mask,
    propagate_to_world,
)
from tmm_prob.world.geometry import invert_pose, transform_points

from .scene import box, floor_and_wall, look_at_pose, render, sphere

CAM = CameraIntrinsics.from_fov(320, 240, 60.0)


def _visible_surface_mean(r, value):
    return r.points_world[r.instance == value].mean(axis=0)


@pytest.mark.parametrize(
    "eye, obj",
    [
        ((0.0, 0.0, 1.2), box((2.5, 0.3, 0.75), (0.3, 0.2, 0.25), yaw=0.4)),
        ((0.5, -1.0, 1.5), box((3.0, 0.5, 0.6), (0.2, 0.2, 0.2), yaw=1.0)),
        ((0.0, 0.5, 1.0), sphere((2.0, 0.3, 0.8), 0.08)),
    ],
)
def test_centroid_within_2cm_of_visible_surface_mean(eye, obj):
    T = look_at_pose(eye, obj.vertices.mean(axis=0))
    r = render(floor_and_wall() + [obj], CAM, T)
    mask = r.instance == 1
    assert mask.sum() > 200
    proj = project_mask(r.depth, mask, CAM)
    assert proj is not None
    world = transform_points(T, proj.point_cam)
    assert np.linalg.norm(world - _visible_surface_mean(r, 1)) < 0.02
    obs = observation_from_projection(proj, obj.cls, T, None, 1.5, 0.9, obj.object_id)
    np.testing.assert_allclose(obs.mean, world)
    assert obs.kind == "camera" and obs.n_points == proj.n_points and obs.source_id == obj.object_id
    assert np.all(np.linalg.eigvalsh(obs.cov) > 0)


def test_covariance_honestly_covers_the_object_centre():
    """The visible surface's centroid is biased towards the camera; the covariance must cover the true centre."""
    centre = np.array([2.5, 0.2, 0.7])
    d2 = []
    for k, eye in enumerate([(0.0, 0.0, 1.2), (0.5, 1.5, 1.0), (1.0, -1.5, 1.6), (0.0, 0.2, 0.7)]):
        obj = box(centre, (0.25, 0.25, 0.25), yaw=0.3 * k)
        T = look_at_pose(eye, centre)
        r = render(floor_and_wall() + [obj], CAM, T)
        proj = project_mask(r.depth, r.instance == 1, CAM)
        mean, cov = propagate_to_world(proj.point_cam, proj.cov_cam, T)
        err = centre - mean
        assert np.linalg.norm(err) > 0.05  # the partial-view bias is real ...
        d2.append(float(err @ np.linalg.solve(cov, err)))
    assert max(d2) < stats.chi2.ppf(0.99, 3)  # ... and the covariance says so


def test_mask_bleed_and_invalid_depth_are_rejected():
    obj = box((2.0, 0.0, 0.8), (0.3, 0.3, 0.3), yaw=0.5)
    T = look_at_pose((0.0, 0.0, 1.1), (2.0, 0.0, 0.8))
    r = render(floor_and_wall() + [obj], CAM, T)
    truth = _visible_surface_mean(r, 1)
    bled = ndimage.binary_dilation(r.instance == 1, iterations=3)  # a sloppy segmenter: 3 px onto the wall/floor
    depth = r.depth.copy()
    holes = (r.instance == 1) & (np.random.default_rng(3).random(depth.shape) < 0.2)
    depth[holes] = 0.0
    depth[holes & (np.arange(depth.shape[1]) % 2 == 0)] = np.nan
    naive = transform_points(T, CAM.backproject(*np.nonzero(bled)[::-1], r.depth[bled]).mean(axis=0))
    assert np.linalg.norm(naive - truth) > 0.05  # the bleed matters ...
    proj = project_mask(depth, bled, CAM, ProjectionParams(erode_px=1))
    assert np.linalg.norm(transform_points(T, proj.point_cam) - truth) < 0.02  # ... and is removed
    assert proj.n_rejected > holes.sum()


def test_window_and_full_mask_agree():
    obj = box((2.2, -0.3, 0.6), (0.2, 0.3, 0.2))
    T = look_at_pose((0.0, 0.0, 1.0), (2.2, -0.3, 0.6))
    r = render(floor_and_wall() + [obj], CAM, T)
    mask = r.instance == 1
    (window,) = ndimage.find_objects(mask.astype(int))
    a = project_mask(r.depth, mask, CAM)
    b = project_mask(r.depth, mask[window], CAM, window=window)
    np.testing.assert_allclose(a.point_cam, b.point_cam)
    np.testing.assert_allclose(a.cov_cam, b.cov_cam)


def test_no_projection_without_enough_valid_depth():
    mask = np.zeros((CAM.height, CAM.width), bool)
    mask[100:110, 100:110] = True
    stats_ = Counter()
    assert project_mask(np.zeros((240, 320), np.float32), mask, CAM, stats=stats_) is None
    assert project_mask(np.full((240, 320), np.nan, np.float32), mask, CAM, stats=stats_) is None
    assert project_mask(np.ones((240, 320), np.float32), np.zeros_like(mask), CAM, stats=stats_) is None
    assert stats_["object_too_few_depth_points"] == 2 and stats_["object_empty_mask"] == 1
    with pytest.raises(ValidationError, match="mask must have shape"):
        project_mask(np.ones((240, 320)), mask[:10], CAM)


def test_erosion_keeps_the_image_border():
    mask = np.zeros((20, 20), bool)
    mask[0:8, 5:12] = True
    e = erode_mask(mask, 1, (True, False, False, False))
    assert e[0, 6:11].all() and not e[7].any() and not e[:, 5].any()
    e = erode_mask(mask, 1, (False, False, False, False))
    assert not e[0].any()


def test_range_grows_the_depth_noise_term():
    params = ProjectionParams(extent_scale=0.0, ray_extent_scale=0.0, partial_view_scale=0.0, independent_depth_samples=1,
                              min_sigma_m=1e-6)
    covs = []
    for x in (1.5, 4.0):
        obj = box((x, 0.0, 1.0), (0.05, 0.6, 0.6))
        T = look_at_pose((0.0, 0.0, 1.0), (x, 0.0, 1.0))
        r = render([obj], CAM, T)
        covs.append(project_mask(r.depth, r.instance == 1, CAM, params).cov_cam[2, 2])
    s1, s2 = np.sqrt(covs)
    expected = params.depth_sigma(np.array([1.5 - 0.025, 4.0 - 0.025]))
    np.testing.assert_allclose([s1, s2], expected, rtol=0.05)


@pytest.mark.parametrize("field, value", [("erode_px", -1), ("min_points", 0), ("outlier_gap_rel", -1.0),
                                          ("depth_sigma_base_m", -0.1), ("min_depth_m", 9.0)])
def test_projection_params_validate(field, value):
    with pytest.raises(ValidationError, match=field):
        ProjectionParams(**{field: value})


def test_pose_jacobian_matches_gtsam_retract():
    gtsam = pytest.importorskip("gtsam")
    rng = np.random.default_rng(0)
    T = look_at_pose((1.0, 2.0, 1.3), (3.0, 1.0, 0.5))
    p_c = np.array([0.2, -0.1, 2.5])
    pose = gtsam.Pose3(T)
    J_num = np.zeros((3, 6))
    eps = 1e-6
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = eps
        J_num[:, i] = (pose.retract(xi).transformFrom(p_c) - pose.retract(-xi).transformFrom(p_c)) / (2 * eps)
    np.testing.assert_allclose(point_pose_jacobian(T, p_c), J_num, atol=1e-6)
    # Monte Carlo of the propagated covariance under small pose noise
    C = np.diag([0.01, 0.01, 0.02, 0.03, 0.03, 0.01]) ** 2
    xis = rng.multivariate_normal(np.zeros(6), C, size=20000)
    pts = np.array([pose.retract(x).transformFrom(p_c) for x in xis])
    _, cov = propagate_to_world(p_c, np.zeros((3, 3)), T, C)
    assert np.linalg.norm(np.cov(pts.T) - cov) < 0.05 * np.linalg.norm(cov)
    mean, _ = propagate_to_world(p_c, np.zeros((3, 3)), T, C)
    np.testing.assert_allclose(mean, transform_points(T, p_c))
    np.testing.assert_allclose(transform_points(invert_pose(T), mean), p_c, atol=1e-12)

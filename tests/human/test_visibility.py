"""Graded visibility: field of view x range x occlusion, vectorised; and the binary baseline cone."""

from __future__ import annotations

import numpy as np
import pytest

from tmm_prob.errors import InputTypeError, ValidationError
from tmm_prob.human.visibility import VisibilityModel, VisibilityParams, binary_visibility, visibility_weights
from tmm_prob.world.occupancy import OccupancyGrid

EYE = np.array([[2.0, 2.0, 1.6]])


@pytest.fixture(scope="module")
def model(flat):
    return VisibilityModel(flat)


def test_ahead_behind_far_and_behind_a_wall(model):
    objects = np.array([
        [3.0, 2.0, 0.8],   # 1 m ahead
        [1.0, 2.0, 0.8],   # 1 m behind
        [3.8, 3.5, 0.8],   # ahead-left, same room
        [6.0, 0.6, 0.8],   # other room, behind the wall (no line through the door)
        [7.5, 2.0, 0.8],   # through the door, 5.5 m: range falloff
    ])
    w = model.weights(EYE, [0.0], objects)
    assert w.shape == (1, 5)
    assert w[0, 0] > 0.95
    assert w[0, 1] < 1e-3
    assert w[0, 2] > 0.8
    assert w[0, 3] == 0.0
    assert 0.05 < w[0, 4] < 0.9
    vis = model.visible(EYE, [0.0], objects)
    np.testing.assert_array_equal(vis[0], [True, False, True, False, True])


def test_range_falloff_is_monotone(model):
    xs = np.linspace(2.5, 3.9, 8)
    objects = np.column_stack([xs, np.full(8, 2.0), np.full(8, 1.5)])
    p = VisibilityParams(range_m=1.0, range_falloff_m=0.3)
    w = VisibilityModel(model.grid, p).weights(EYE, [0.0], objects)[0]
    assert np.all(np.diff(w) < 0)
    assert w[0] > 0.9 and w[-1] < 2e-3


def test_field_of_view_with_heading_uncertainty_matches_monte_carlo():
    grid = OccupancyGrid(np.zeros((200, 200), dtype=bool), 0.05, (-5.0, -5.0, 0.0))
    p = VisibilityParams(fov_deg=90.0, fov_falloff_deg=1e-3, vfov_deg=180.0, pitch_deg=0.0, range_m=100.0)
    model = VisibilityModel(grid, p)
    angles = np.linspace(-np.pi, np.pi, 13)[:-1]
    objects = np.column_stack([2 * np.cos(angles), 2 * np.sin(angles), np.full(12, 1.6)])
    sigma = 1.5
    w = model.weights(np.array([[0.0, 0.0, 1.6]]), [0.3], objects, heading_sigma=[sigma])[0]
    rng = np.random.default_rng(0)
    h = 0.3 + rng.normal(0.0, sigma, 200_000)
    rel = np.angle(np.exp(1j * (angles[None, :] - h[:, None])))
    mc = np.mean(np.abs(rel) <= np.pi / 4, axis=0)
    np.testing.assert_allclose(w, mc, atol=0.01)
    # an unknown heading smears the cone to about fov / 360 everywhere
    w_unknown = model.weights(np.array([[0.0, 0.0, 1.6]]), [0.3], objects, heading_sigma=[20.0])[0]
    np.testing.assert_allclose(w_unknown, 0.25, atol=0.01)


def test_objects_at_the_feet_are_less_visible(model):
    objects = np.array([[2.6, 2.0, 1.2], [2.35, 2.0, 0.0]])
    w = model.weights(EYE, [0.0], objects)[0]
    assert w[0] > 0.95 and w[1] < 0.5


def test_soft_shadow_at_a_door_edge(model):
    # from (2, 0.6) towards the door edge at (4, 1.5): objects at x = 6 m behind the wall, sliding into view
    ys = np.linspace(1.6, 3.5, 12)
    eye = np.array([[2.0, 0.6, 1.6]])
    objects = np.column_stack([np.full(12, 6.0), ys, np.full(12, 1.0)])
    heading = np.arctan2(2.0 - 0.6, 4.0)
    w = VisibilityModel(model.grid, VisibilityParams(object_radius_m=0.3)).weights(eye, [heading], objects)[0]
    blocked = model.grid.segments_blocked(np.repeat(eye[:, :2], 12, axis=0), objects[:, :2])
    assert np.all(w[blocked] == 0.0)
    seen = w[~blocked]
    assert len(seen) >= 2 and np.any((seen > 0.0) & (seen < 0.9 * seen.max()))


def test_vectorised_equals_pose_by_pose_and_permutation(model):
    rng = np.random.default_rng(1)
    eyes = np.column_stack([rng.uniform(0.3, 7.7, 30), rng.uniform(0.3, 3.7, 30), np.full(30, 1.6)])
    headings = rng.uniform(-np.pi, np.pi, 30)
    sig = rng.uniform(0.0, 1.0, 30)
    objects = np.column_stack([rng.uniform(0.2, 7.8, 40), rng.uniform(0.2, 3.8, 40), rng.uniform(0, 1.5, 40)])
    w = model.weights(eyes, headings, objects, sig)
    assert np.all((w >= 0) & (w <= 1)) and (w > 0.5).any()
    rows = np.vstack([model.weights(eyes[i : i + 1], headings[i : i + 1], objects, sig[i : i + 1]) for i in range(30)])
    np.testing.assert_allclose(w, rows, atol=1e-12)
    perm = rng.permutation(40)
    np.testing.assert_allclose(model.weights(eyes, headings, objects[perm], sig), w[:, perm], atol=1e-12)
    np.testing.assert_allclose(visibility_weights(eyes, headings, objects, model.grid, heading_sigma=sig), w)
    np.testing.assert_array_equal(binary_visibility(eyes, headings, objects, model.grid),
                                  model.visible(eyes, headings, objects))


def test_binary_visibility_agrees_with_the_grid_ray_cast(model):
    """Inside the cone and range, the binary view is the grid's segment test (up to the end margin)."""
    rng = np.random.default_rng(2)
    eyes = np.column_stack([rng.uniform(0.3, 7.7, 20), rng.uniform(0.3, 3.7, 20), np.full(20, 1.6)])
    objects = np.column_stack([rng.uniform(0.3, 7.7, 30), rng.uniform(0.3, 3.7, 30), np.full(30, 1.0)])
    p = VisibilityParams(fov_deg=360.0, vfov_deg=180.0, pitch_deg=0.0, range_m=50.0, occlusion_end_margin_m=0.0)
    vis = VisibilityModel(model.grid, p).visible(eyes, np.zeros(20), objects)
    ii, jj = np.meshgrid(np.arange(20), np.arange(30), indexing="ij")
    ref = ~model.grid.segments_blocked(eyes[ii.ravel(), :2], objects[jj.ravel(), :2]).reshape(20, 30)
    assert np.mean(vis == ref) > 0.99


def test_off_map_blocks(model):
    w = model.weights(EYE, [np.pi], np.array([[-3.0, 2.0, 1.0]]))
    assert w[0, 0] == 0.0


def test_empty_inputs(model):
    assert model.weights(np.zeros((0, 3)), np.zeros(0), np.ones((4, 3))).shape == (0, 4)
    assert model.visible(EYE, [0.0], np.zeros((0, 3))).shape == (1, 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"fov_deg": 400}, "fov_deg"), ({"range_m": 0}, "range_m"), ({"ray_step_cells": 2.0}, "ray_step_cells"),
     ({"pitch_deg": 120}, "pitch_deg")],
)
def test_params_are_validated(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        VisibilityParams(**kwargs)


def test_inputs_are_validated(model):
    with pytest.raises(ValidationError, match="eyes"):
        model.weights(np.zeros((2, 2)), [0, 0], np.ones((1, 3)))
    with pytest.raises(ValidationError, match="headings"):
        model.weights(np.zeros((2, 3)), [0], np.ones((1, 3)))
    with pytest.raises(ValidationError, match="objects"):
        model.weights(np.zeros((1, 3)), [0], np.ones((1, 2)))
    with pytest.raises(ValidationError, match="heading_sigma"):
        model.weights(np.zeros((1, 3)), [0], np.ones((1, 3)), heading_sigma=[-1.0])
    with pytest.raises(InputTypeError, match="grid"):
        VisibilityModel(np.zeros((3, 3)))


@pytest.mark.parametrize("sigma", [0.2, 1.0, 1.49, 1.51, 2.5, 4.0])
def test_soft_window_is_continuous_across_its_two_formulas(sigma):
    from tmm_prob.human.visibility import _soft_window

    rng = np.random.default_rng(4)
    delta = np.linspace(-np.pi, np.pi, 9)
    h = rng.normal(0.0, sigma, 400_000)
    rel = np.angle(np.exp(1j * (delta[None, :] + h[:, None])))
    mc = np.mean(np.abs(rel) <= 1.0, axis=0)
    np.testing.assert_allclose(_soft_window(delta, 1.0, np.full(9, sigma), wrap=True), mc, atol=6e-3)


def test_params_and_ranges_for_a_camera():
    from tmm_prob.human.visibility import class_ranges_for_camera, params_for_camera
    from tmm_prob.world.geometry import CameraIntrinsics

    cam = CameraIntrinsics.from_fov(320, 240, 60.0)
    p = params_for_camera(cam, pitch_deg=-10.0, range_m=5.0)
    assert p.fov_deg == pytest.approx(60.0)
    assert p.vfov_deg == pytest.approx(np.degrees(2 * np.arctan(np.tan(np.radians(30)) * 0.75)))
    assert p.pitch_deg == -10.0 and p.range_m == 5.0
    r = class_ranges_for_camera(cam, {"mug": [0.1, 0.1, 0.12], "sofa": [2.0, 0.9, 0.8]}, min_pixels=20)
    f = 160 / np.tan(np.radians(30))
    assert r["mug"] == pytest.approx(f * np.sqrt(0.1 * 0.12 / 20))
    assert r["sofa"] > 10 * r["mug"]
    with pytest.raises(ValidationError, match="min_pixels"):
        class_ranges_for_camera(cam, {}, min_pixels=0)


def test_view_factors_times_the_window_is_the_graded_weight(model):
    """The heading-free factors with the field-of-view window at zero offset give :meth:`weights`
    (up to the ``min_weight`` cut), and an offset turns the view."""
    rng = np.random.default_rng(3)
    eyes = np.column_stack([rng.uniform(0.3, 7.7, 25), rng.uniform(0.3, 3.7, 25), np.full(25, 1.6)])
    headings = rng.uniform(-np.pi, np.pi, 25)
    sig = rng.uniform(0.0, 0.6, 25)
    objects = np.column_stack([rng.uniform(0.2, 7.8, 30), rng.uniform(0.2, 3.8, 30), rng.uniform(0, 1.5, 30)])
    f = model.view_factors(eyes, headings, objects)
    rebuilt = np.zeros((25, 30))
    rebuilt[f.pose, f.obj] = f.other * model.fov_window(f.bearing, sig[f.pose])
    w = model.weights(eyes, headings, objects, sig)
    np.testing.assert_allclose(rebuilt, w, atol=model.params.min_weight)
    assert len(f) and np.all((f.other > 0) & (f.other <= 1))
    # a view offset of 0.4 rad is the same as turning every heading by 0.4 rad
    turned = np.zeros((25, 30))
    turned[f.pose, f.obj] = f.other * model.fov_window(f.bearing - 0.4, sig[f.pose])
    np.testing.assert_allclose(turned, model.weights(eyes, headings + 0.4, objects, sig), atol=model.params.min_weight)


def test_offset_views_at_zero_offset_are_the_binary_view_and_turn_with_the_offset(model):
    rng = np.random.default_rng(4)
    eyes = np.column_stack([rng.uniform(0.3, 7.7, 20), rng.uniform(0.3, 3.7, 20), np.full(20, 1.6)])
    headings = rng.uniform(-np.pi, np.pi, 20)
    objects = np.column_stack([rng.uniform(0.2, 7.8, 30), rng.uniform(0.2, 3.8, 30), rng.uniform(0, 1.5, 30)])
    ranges = rng.uniform(2.0, 6.0, 30)
    f = model.view_factors(eyes, headings, objects, ranges, max_offset_rad=np.pi, max_range_scale=1.5)
    views = model.offset_views(f, np.stack([np.zeros(20), np.full(20, 0.5)]), np.array([1.0, 1.0]))
    as_grid = np.zeros((2, 20, 30), dtype=bool)
    as_grid[:, f.pose, f.obj] = views
    np.testing.assert_array_equal(as_grid[0], model.visible(eyes, headings, objects, object_range_m=ranges))
    np.testing.assert_array_equal(as_grid[1], model.visible(eyes, headings + 0.5, objects, object_range_m=ranges))
    assert as_grid[0].any() and (as_grid[0] != as_grid[1]).any()
    longer = np.zeros((20, 30), dtype=bool)
    longer[f.pose, f.obj] = model.offset_views(f, np.zeros((1, 20)), 1.5)[0]
    np.testing.assert_array_equal(longer, model.visible(eyes, headings, objects, object_range_m=ranges * 1.5))
    with pytest.raises(ValidationError, match="offsets"):
        model.offset_views(f, np.zeros((2, 19)))
    with pytest.raises(ValidationError, match="range_scale"):
        model.offset_views(f, np.zeros((1, 20)), 0.0)


def test_visible_surface_offset_geometry():
    from tmm_prob.human.visibility import visible_surface_offset

    c = np.zeros((4, 3))
    size = np.array([[0.2, 0.2, 0.3]] * 4)
    eyes = np.array([[0.0, 0.0, 5.0],  # straight above: only the top face
                     [3.0, 0.0, 0.0],  # level, along +x: only the +x face
                     [2.0, 2.0, 0.0],  # level, on the diagonal: the +x and +y faces, equally
                     [-2.0, 0.5, 1.6]])  # above and to the west
    off = visible_surface_offset(c, size, eyes)
    np.testing.assert_allclose(off[0], [0.0, 0.0, 0.15], atol=1e-12)
    np.testing.assert_allclose(off[1], [0.1, 0.0, 0.0], atol=1e-12)
    assert off[2, 0] == pytest.approx(off[2, 1]) and 0.0 < off[2, 0] < 0.1 and off[2, 2] == pytest.approx(0.0)
    assert off[3, 0] < 0.0 and off[3, 1] > 0.0 and off[3, 2] > 0.0  # towards the eye, up on the top face
    assert np.all(np.einsum("ij,ij->i", off, eyes - c) > 0.0)
    # the footprint is square (yaw unknown): swapping the two horizontal sizes changes nothing
    np.testing.assert_allclose(visible_surface_offset(c, size[:, [1, 0, 2]], eyes), off)
    # an eye inside the box sees no face; a zero-size object is placed at its centre
    np.testing.assert_array_equal(visible_surface_offset(c[:1], size[:1], np.zeros((1, 3))), np.zeros((1, 3)))
    np.testing.assert_array_equal(visible_surface_offset(c[:1], np.zeros((1, 3)), eyes[:1]), np.zeros((1, 3)))


def test_visible_surface_offset_matches_a_rendered_depth_centroid():
    """The face model against the mean of the depth pixels of a box rendered with the real ray caster."""
    pytest.importorskip("open3d")
    from tmm_prob.human.visibility import visible_surface_offset
    from tmm_prob.sim.mesh import box_mesh
    from tmm_prob.sim.render import Renderer
    from tmm_prob.world.geometry import CameraIntrinsics, camera_pose

    centre, size = np.array([2.0, 0.0, 0.8]), np.array([0.3, 0.3, 0.2])
    cam = CameraIntrinsics(300.0, 300.0, 160.0, 120.0, 320, 240)
    renderer = Renderer(box_mesh(centre, size, 0.0, 1, np.array([200, 0, 0], dtype=np.uint8)))
    for eye in (np.array([0.0, 0.3, 1.6]), np.array([0.5, -1.2, 1.2]), np.array([3.5, 0.8, 0.85])):
        d = centre - eye
        T = camera_pose(eye, float(np.arctan2(d[1], d[0])), float(np.arctan2(d[2], np.hypot(d[0], d[1]))))
        view = renderer.render(cam, T)
        sel = np.flatnonzero(view.instance.ravel() == 1)
        pc = cam.backproject(sel % cam.width + 0.5, sel // cam.width + 0.5, view.depth.ravel()[sel].astype(float))
        measured = (pc @ T[:3, :3].T + T[:3, 3]).mean(axis=0) - centre
        model = visible_surface_offset(centre[None], size[None], eye[None])[0]
        assert np.linalg.norm(model - measured) < 0.01, (eye, model, measured)
        assert np.linalg.norm(measured) > 0.05  # the centroid really is off the centre


def test_visible_surface_offset_validates_its_inputs():
    from tmm_prob.human.visibility import visible_surface_offset

    with pytest.raises(ValidationError, match="sizes_m"):
        visible_surface_offset(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(ValidationError, match="eyes"):
        visible_surface_offset(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(ValidationError, match="sizes_m"):
        visible_surface_offset(np.zeros((1, 3)), -np.ones((1, 3)), np.ones((1, 3)))

"""Renderer geometry: known boxes at known distances give the right z-depth, instance ids and colours."""

from __future__ import annotations

import numpy as np
import pytest

from tmm_prob.errors import ValidationError
from tmm_prob.sim.mesh import box_mesh, concatenate_meshes
from tmm_prob.sim.render import Renderer, RenderParams
from tmm_prob.world.geometry import CameraIntrinsics, camera_pose

CAM = CameraIntrinsics.from_fov(320, 240, 60.0)


def _wall_scene():
    # a 0.2 m thick slab whose front face is the plane x = 3.0 (4 m wide, z from 0.5 to 1.5), instance 7
    slab = box_mesh((3.1, 0.0, 1.0), (0.2, 4.0, 1.0), 0.0, instance=7, rgb=(200, 100, 50))
    small = box_mesh((2.0, 0.0, 1.0), (0.1, 0.1, 0.1), 0.0, instance=9, rgb=(0, 0, 255))  # front face x = 1.95
    return concatenate_meshes([slab, small])


@pytest.mark.parametrize("block_px", [1, 2, 3])
def test_box_at_known_distance(block_px):
    r = Renderer(_wall_scene(), RenderParams(block_px=block_px))
    T = camera_pose(np.array([0.0, 0.0, 1.0]), yaw=0.0)
    out = r.render(CAM, T)
    assert out.depth.dtype == np.float32 and out.instance.dtype == np.int32 and out.rgb.dtype == np.uint8
    v, u = 120, 160  # pixel centre (160.5, 120.5): ray direction (1/f/2, 1/f/2, 1): hits the small box
    assert out.instance[v, u] == 9
    assert out.depth[v, u] == pytest.approx(1.95, abs=1e-4)
    # off-axis on the slab: z-depth (not ray length) is the plane distance everywhere on the face
    for vv, uu in [(120, 40), (100, 160), (150, 280)]:
        assert out.instance[vv, uu] == 7
        assert out.depth[vv, uu] == pytest.approx(3.0, abs=1e-4)
    # the slab's top edge z = 1.5 at x = 3 is at row cy - f * 0.5 / 3: above it nothing is hit -> 0, 0, black
    v_edge = int(CAM.cy - CAM.fx * 0.5 / 3.0)
    assert out.instance[v_edge + 2, 160] == 7
    assert out.instance[v_edge - 2, 160] == 0 and out.depth[v_edge - 2, 160] == 0.0
    assert np.all(out.rgb[v_edge - 2, 160] == 0)
    # the slab's colour times the Lambertian shade of its +-x face
    light = np.asarray(RenderParams().light_dir) / np.linalg.norm(RenderParams().light_dir)
    shade = 0.35 + 0.65 * abs(light[0])
    assert np.allclose(out.rgb[100, 100], np.array([200, 100, 50]) * shade, atol=1.0)


def test_adaptive_sampling_matches_exact_rendering():
    rng = np.random.default_rng(0)
    boxes = [box_mesh(rng.uniform([1, -2, 0], [6, 2, 2]), rng.uniform(0.1, 0.8, 3), rng.uniform(-3, 3), k + 1,
                      rng.uniform(0, 255, 3)) for k in range(25)]
    room = box_mesh((3.0, 0.0, 1.25), (8.0, 6.0, 2.5), 0.0, 0, (220, 220, 220))
    mesh = concatenate_meshes([room] + boxes)
    exact = Renderer(mesh, RenderParams(block_px=1))
    fast = Renderer(mesh, RenderParams(block_px=2))
    for yaw in (-0.4, 0.0, 0.5):
        T = camera_pose(np.array([-0.5, 0.3, 1.1]), yaw, 0.1)
        a, b = exact.render(CAM, T), fast.render(CAM, T)
        assert b.rays_cast < 0.6 * a.rays_cast
        assert np.mean(a.instance != b.instance) < 1e-3
        close = np.abs(a.depth - b.depth) < 1e-3
        assert close.mean() > 0.999


def test_max_range_and_dynamic_mesh():
    r = Renderer(_wall_scene(), RenderParams(max_range_m=2.5))
    T = camera_pose(np.array([0.0, 0.0, 1.0]), yaw=0.0)
    out = r.render(CAM, T)
    assert out.instance[100, 100] == 0 and out.depth[100, 100] == 0.0  # the slab at 3 m is beyond the range
    person = box_mesh((1.0, 0.3, 1.0), (0.2, 0.2, 1.0), 0.0, instance=42, rgb=(255, 0, 0))
    out = r.render(CAM, T, dynamic=person)
    u = int(round(CAM.cx - CAM.fx * 0.3 / 0.9))  # the dynamic box's front face at x = 0.9, y = 0.3
    assert out.instance[120, u] == 42 and out.depth[120, u] == pytest.approx(0.9, abs=1e-4)
    # the dynamic mesh is per call only
    assert 42 not in r.render(CAM, T).instance


def test_render_params_validation():
    with pytest.raises(ValidationError, match="block_px"):
        RenderParams(block_px=0)
    with pytest.raises(ValidationError, match="max_range_m"):
        RenderParams(max_range_m=-1.0)

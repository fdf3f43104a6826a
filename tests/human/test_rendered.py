"""RenderedView: the person's view ray cast from the robot's 3-D map, per gaze hypothesis."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from tmm_prob.errors import InputTypeError, ValidationError
from tmm_prob.human.rendered import RenderedView, RenderedViewParams, box_triangles
from tmm_prob.world.geometry import CameraIntrinsics

pytest.importorskip("open3d")

CAM = CameraIntrinsics(277.128, 277.128, 160.0, 120.0, 320, 240)  # 60° x 46.8°, the simulated person's
SIZES = {"mug": (0.1, 0.1, 0.12), "tv": (1.0, 0.1, 0.6), "pen": (0.02, 0.02, 0.02)}


def _mesh(boxes):
    v, t = box_triangles(np.array([c for c, _ in boxes]), np.array([s for _, s in boxes]))
    return SimpleNamespace(vertices=v, triangles=t)


def _house():
    """A floor and one wall across x = 5 m (from y = -3 to 3 m, 2.5 m high)."""
    return _mesh([((0.0, 0.0, -0.05), (20.0, 20.0, 0.1)), ((5.0, 0.0, 1.25), (0.1, 6.0, 2.5))])


def _view(params=None):
    return RenderedView(_house(), CAM, SIZES, params)


def test_box_triangles_belong_to_their_box():
    v, t = box_triangles(np.array([[0, 0, 0], [5, 5, 5]]), np.array([[1, 2, 3], [2, 2, 2]]))
    assert v.shape == (16, 3) and t.shape == (24, 3)
    np.testing.assert_allclose(v[t[:12]].reshape(-1, 3).max(axis=0), [0.5, 1.0, 1.5])
    np.testing.assert_allclose(v[t[12:]].reshape(-1, 3).min(axis=0), [4, 4, 4])


def test_seen_ahead_hidden_behind_a_wall_too_small_far_off_and_aside():
    view = _view()
    pos = np.array([[3.0, 0.0, 1.0],    # mug ahead, in the open
                    [7.0, 0.0, 1.0],    # tv behind the wall
                    [4.0, 0.5, 1.2],    # a pen 4 m away: a pixel or two
                    [1.5, 1.26, 1.0]])  # mug 40° to the left: only if the eyes turn that way
    view.set_objects(pos, ["mug", "tv", "pen", "mug"])
    eyes, headings = np.array([[0.0, 0.0, 1.6]]), np.zeros(1)
    offsets = np.array([[0.0], [0.3], [-0.3]])
    pitches = np.full((3, 1), -0.3)
    pose, obj = np.zeros(4, dtype=int), np.arange(4)
    v = view.views(eyes, headings, offsets, pitches, pose, obj)
    assert v.shape == (3, 4)
    assert v[:, 0].all()  # ahead: under every hypothesis
    assert not v[:, 1].any() and not v[:, 2].any()
    assert list(v[:, 3]) == [False, True, False]
    # without the wall the tv is in view
    open_view = RenderedView(_mesh([((0.0, 0.0, -0.05), (20.0, 20.0, 0.1))]), CAM, SIZES)
    open_view.set_objects(pos, ["mug", "tv", "pen", "mug"])
    assert open_view.views(eyes, headings, offsets, pitches, pose, obj)[0, 1]
    assert view.stats["scene_builds"] == 1 and view.stats["samples_rendered"] == 1


def test_pitch_decides_objects_at_the_feet_and_the_scene_is_rebuilt_only_on_change():
    view = _view()
    pos = np.array([[0.8, 0.0, 0.3]])  # at the feet: 52° below the eyes
    view.set_objects(pos, ["mug"])
    eyes, headings = np.array([[0.0, 0.0, 1.6]]), np.zeros(1)
    v = view.views(eyes, headings, np.zeros((2, 1)), np.array([[-0.3], [-0.9]]), np.zeros(1, dtype=int),
                   np.zeros(1, dtype=int))
    assert list(v[:, 0]) == [False, True]
    view.set_objects(pos.copy(), ["mug"])
    assert view.stats["scene_builds"] == 1
    view.set_objects(pos + 0.1, ["mug"])
    assert view.stats["scene_builds"] == 2


def test_pixel_counts_agree_with_the_real_renderer():
    """The ray grid's count x step² against the instance image of the simulator's renderer."""
    from tmm_prob.sim.mesh import box_mesh, concatenate_meshes
    from tmm_prob.sim.render import Renderer
    from tmm_prob.world.geometry import camera_pose

    centre = np.array([3.0, 0.4, 0.9])
    floor = box_mesh((0.0, 0.0, -0.05), (20.0, 20.0, 0.1), 0.0, 0)
    renderer = Renderer(concatenate_meshes([floor, box_mesh(centre, SIZES["tv"], 0.0, 1)]))
    eye = np.array([0.0, 0.0, 1.6])
    img = renderer.render(CAM, camera_pose(eye, 0.0, -0.3), rgb=False)
    truth = int((img.instance == 1).sum())
    for step in (2.0, 4.0):
        view = RenderedView(SimpleNamespace(vertices=floor.vertices, triangles=floor.triangles), CAM, SIZES,
                            RenderedViewParams(min_pixels=int(0.8 * truth), step_px=step))
        view.set_objects(centre[None], ["tv"])
        args = (eye[None], np.zeros(1), np.zeros((1, 1)), np.full((1, 1), -0.3), np.zeros(1, dtype=int),
                np.zeros(1, dtype=int))
        assert view.views(*args)[0, 0]
        strict = dataclasses.replace(view.params, min_pixels=int(1.25 * truth))
        view.params = strict
        assert not view.views(*args)[0, 0]


def test_walking_and_standing_pitches():
    view = _view()
    times, eyes = np.array([0.0, 1.0, 2.0]), np.array([[0, 0, 1.6], [1, 0, 1.6], [1, 0, 1.6]])
    hyp = np.array([-0.8, -0.4])

    class T(SimpleNamespace):
        def __len__(self):
            return len(self.times)

    p = view.pitches(T(times=times, eyes=eyes), hyp)
    assert p.shape == (2, 3)
    np.testing.assert_allclose(p[:, 0], -0.3)  # walking at 1 m/s
    np.testing.assert_allclose(p[:, 2], hyp)  # standing
    single = T(times=np.array([5.0]), eyes=np.array([[0, 0, 1.6]]))
    np.testing.assert_allclose(view.pitches(single, hyp, speed_m_s=1.2)[:, 0], -0.3)
    np.testing.assert_allclose(view.pitches(single, hyp, speed_m_s=0.0)[:, 0], hyp)


def test_validation():
    with pytest.raises(InputTypeError, match="house_mesh"):
        RenderedView(object(), CAM, SIZES)
    with pytest.raises(ValidationError, match="house_mesh.triangles"):
        RenderedView(SimpleNamespace(vertices=np.zeros((3, 3)), triangles=np.array([[0, 1, 7]])), CAM, SIZES)
    with pytest.raises(ValidationError, match=r"class_size_m\['mug'\]"):
        RenderedView(_house(), CAM, {"mug": (1.0, 2.0)})
    with pytest.raises(ValidationError, match=r"class_size_m\['mug'\] must be >= 0"):
        RenderedView(_house(), CAM, {"mug": (1.0, -2.0, 1.0)})
    with pytest.raises(ValidationError, match="set_objects"):
        _view().views(np.zeros((1, 3)), np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1, dtype=int),
                      np.zeros(1, dtype=int))
    with pytest.raises(ValidationError, match="classes"):
        _view().set_objects(np.zeros((2, 3)), ["mug"])
    for kwargs, match in (({"min_pixels": 0}, "min_pixels"), ({"step_px": 0.0}, "step_px"),
                          ({"stand_pitch_range_rad": (0.2, -0.2)}, "stand_pitch_range_rad"),
                          ({"walk_pitch_rad": 2.0}, "walk_pitch_rad")):
        with pytest.raises(ValidationError, match=match):
            RenderedViewParams(**kwargs)
    assert math.isclose(_view().hfov_rad, math.radians(60.0), abs_tol=1e-3)


def test_grid_mesh_extrudes_the_blocked_cells(flat):
    from tmm_prob.human.rendered import grid_mesh

    mesh = grid_mesh(flat, height_m=2.0)
    assert mesh.triangles.shape[1] == 3 and mesh.triangles.max() < len(mesh.vertices)
    np.testing.assert_allclose(mesh.vertices.min(axis=0), [0.0, 0.0, -0.1], atol=1e-9)
    np.testing.assert_allclose(mesh.vertices.max(axis=0), [8.0, 4.0, 2.0], atol=1e-9)
    # the middle wall hides what is behind it; its door does not
    view = RenderedView(mesh, CAM, SIZES)
    view.set_objects(np.array([[6.0, 0.8, 1.0], [6.0, 2.0, 1.0]]), ["tv", "tv"])
    v = view.views(np.array([[2.0, 2.0, 1.6]]), np.zeros(1), np.zeros((1, 1)), np.full((1, 1), -0.2),
                   np.zeros(2, dtype=int), np.arange(2))
    assert list(v[0]) == [False, True]
    with pytest.raises(ValidationError, match="height_m"):
        grid_mesh(flat, height_m=0.0)

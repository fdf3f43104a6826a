"""Triangle meshes of boxes, with per-face instance ids and colours (what the renderer casts rays against).

Every shape of the simulator is made of boxes: walls, furniture parts,
object instances and the person's body segments.  A :class:`Mesh` is a flat
triangle soup whose triangles are grouped into planar *faces* (the two
triangles of a box side share one face); each face carries the instance id
(0 = background) and the colour it is rendered with.  Faces matter to the
renderer: two pixels that hit the same planar face can be interpolated
exactly (see :mod:`tmm_prob.sim.render`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Mesh", "box_mesh", "boxes_mesh", "segment_box_mesh", "segment_boxes_mesh", "concatenate_meshes"]

# The 8 corners of a unit box (x, y, z in {-1, 1}) and its 12 triangles, two per side, side by side.
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
_TRIANGLES = np.array(
    [
        [0, 1, 3], [0, 3, 2],  # x = -1
        [4, 6, 7], [4, 7, 5],  # x = +1
        [0, 4, 5], [0, 5, 1],  # y = -1
        [2, 3, 7], [2, 7, 6],  # y = +1
        [0, 2, 6], [0, 6, 4],  # z = -1
        [1, 5, 7], [1, 7, 3],  # z = +1
    ],
    dtype=np.int64,
)


@dataclass
class Mesh:
    """A triangle soup grouped into planar faces.

    Attributes
    ----------
    vertices : ndarray, shape (V, 3), float
        Metres, world frame.
    triangles : ndarray, shape (T, 3), int64
        Vertex indices.
    tri_face : ndarray, shape (T,), int64
        Face index of each triangle (into the per-face arrays).
    face_instance : ndarray, shape (F,), int32
        Instance id of each face (0 = background: walls, floor, furniture).
    face_rgb : ndarray, shape (F, 3), float
        Base colour of each face, 0-255.
    face_normal : ndarray, shape (F, 3), float
        Unit normal of each face (sign arbitrary).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    tri_face: np.ndarray
    face_instance: np.ndarray
    face_rgb: np.ndarray
    face_normal: np.ndarray

    @property
    def n_faces(self) -> int:
        return len(self.face_instance)

    @classmethod
    def empty(cls) -> Mesh:
        return cls(
            np.zeros((0, 3)),
            np.zeros((0, 3), dtype=np.int64),
            np.zeros(0, dtype=np.int64),
            np.zeros(0, dtype=np.int32),
            np.zeros((0, 3)),
            np.zeros((0, 3)),
        )


def _box_from_corners(corners: np.ndarray, instance: int, rgb: Sequence[float]) -> Mesh:
    tri = _TRIANGLES
    v = corners
    n_tri = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    face_normal = n_tri[0::2]
    norms = np.linalg.norm(face_normal, axis=1, keepdims=True)
    face_normal = face_normal / np.where(norms > 0, norms, 1.0)
    return Mesh(
        vertices=v,
        triangles=tri.copy(),
        tri_face=np.repeat(np.arange(6), 2),
        face_instance=np.full(6, instance, dtype=np.int32),
        face_rgb=np.tile(np.asarray(rgb, dtype=float), (6, 1)),
        face_normal=face_normal,
    )


def box_mesh(
    center: Sequence[float], size: Sequence[float], yaw: float = 0.0, instance: int = 0, rgb: Sequence[float] = (128, 128, 128)
) -> Mesh:
    """A box of ``size`` (x, y, z extents, metres) centred at ``center`` (3,), rotated by ``yaw`` (rad) about +z."""
    half = 0.5 * np.asarray(size, dtype=float)
    local = _CORNERS * half
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return _box_from_corners(local @ R.T + np.asarray(center, dtype=float), instance, rgb)


def segment_box_mesh(
    p0: Sequence[float], p1: Sequence[float], width: float, depth: float | None = None, instance: int = 0,
    rgb: Sequence[float] = (128, 128, 128), side: Sequence[float] | None = None,
) -> Mesh:
    """A box whose long axis runs from ``p0`` to ``p1`` (3,), with cross-section ``width`` x ``depth`` (metres).

    ``side`` (3,) is the direction of the ``width`` axis (projected perpendicular
    to the segment); by default a horizontal direction is chosen.
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    depth = width if depth is None else depth
    axis = p1 - p0
    length = np.linalg.norm(axis)
    a = axis / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    ref = np.asarray(side, dtype=float) if side is not None else (
        np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    )
    u = ref - a * (ref @ a)
    if np.linalg.norm(u) < 1e-9:
        u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(a, u)
    mid = 0.5 * (p0 + p1)
    local = _CORNERS * np.array([0.5 * length, 0.5 * width, 0.5 * depth])
    R = np.stack([a, u, w], axis=1)
    return _box_from_corners(local @ R.T + mid, instance, rgb)


def boxes_mesh(centers: np.ndarray, rotations: np.ndarray, half_sizes: np.ndarray, instance: int | np.ndarray,
               rgb: np.ndarray) -> Mesh:
    """Many boxes at once (vectorised).

    Parameters
    ----------
    centers : ndarray, shape (N, 3)
    rotations : ndarray, shape (N, 3, 3)
        World-from-box rotations (columns: the box axes).
    half_sizes : ndarray, shape (N, 3)
        Half extents along the box axes, metres.
    instance : int or ndarray, shape (N,)
    rgb : ndarray, shape (3,) or (N, 3)
    """
    c = np.asarray(centers, dtype=float).reshape(-1, 3)
    n = len(c)
    R = np.asarray(rotations, dtype=float).reshape(n, 3, 3)
    h = np.asarray(half_sizes, dtype=float).reshape(n, 3)
    local = _CORNERS[None, :, :] * h[:, None, :]  # (N, 8, 3)
    verts = np.einsum("nij,nkj->nki", R, local) + c[:, None, :]
    tris = (_TRIANGLES[None, :, :] + 8 * np.arange(n)[:, None, None]).reshape(-1, 3)
    normals = np.repeat(np.transpose(R, (0, 2, 1)), 2, axis=1).reshape(-1, 3)  # faces x-, x+, y-, y+, z-, z+
    inst = np.broadcast_to(np.asarray(instance, dtype=np.int32).reshape(-1, 1), (n, 6)).reshape(-1)
    colours = np.broadcast_to(np.asarray(rgb, dtype=float).reshape(-1, 1, 3), (n, 6, 3)).reshape(-1, 3)
    return Mesh(verts.reshape(-1, 3), tris, np.repeat(np.arange(6 * n), 2), inst.copy(), colours.copy(), normals)


def segment_boxes_mesh(p0: np.ndarray, p1: np.ndarray, widths: np.ndarray, depths: np.ndarray, side: np.ndarray,
                       instance: int, rgb: np.ndarray) -> Mesh:
    """Vectorised :func:`segment_box_mesh`: boxes from ``p0[i]`` to ``p1[i]`` (N, 3), width axis along ``side`` (3,)."""
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    axis = p1 - p0
    length = np.linalg.norm(axis, axis=1)
    a = axis / np.maximum(length, 1e-9)[:, None]
    ref = np.asarray(side, dtype=float)
    u = ref[None, :] - a * (a @ ref)[:, None]
    un = np.linalg.norm(u, axis=1)
    bad = un < 1e-6
    if bad.any():
        alt = np.cross(a[bad], [0.0, 0.0, 1.0])
        u[bad] = alt
        un[bad] = np.linalg.norm(alt, axis=1)
    u = u / np.maximum(un, 1e-9)[:, None]
    w = np.cross(a, u)
    R = np.stack([a, u, w], axis=2)
    half = np.stack([0.5 * length, 0.5 * np.asarray(widths, dtype=float), 0.5 * np.asarray(depths, dtype=float)], axis=1)
    return boxes_mesh(0.5 * (p0 + p1), R, half, instance, rgb)


def concatenate_meshes(meshes: Sequence[Mesh]) -> Mesh:
    """One mesh holding all of ``meshes`` (vertex and face indices offset)."""
    meshes = [m for m in meshes if len(m.triangles)]
    if not meshes:
        return Mesh.empty()
    v_off = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    f_off = np.cumsum([0] + [m.n_faces for m in meshes[:-1]])
    return Mesh(
        vertices=np.concatenate([m.vertices for m in meshes]),
        triangles=np.concatenate([m.triangles + o for m, o in zip(meshes, v_off)]),
        tri_face=np.concatenate([m.tri_face + o for m, o in zip(meshes, f_off)]),
        face_instance=np.concatenate([m.face_instance for m in meshes]),
        face_rgb=np.concatenate([m.face_rgb for m in meshes]),
        face_normal=np.concatenate([m.face_normal for m in meshes]),
    )

"""The person's view rendered from the robot's 3-D map: which objects cover enough pixels under each gaze hypothesis.

The baseline's view is a cone: fixed pitch, a per-class range, a ray cast on
the 2-D sight grid.  A person sees an object when it covers enough of their
view — which depends on its size and distance, on what stands in front of it
in 3-D (shelf boards, other objects, a cabinet's sides) and on where they
look, also up and down.  :class:`RenderedView` ray casts the robot's 3-D map
— the house as a triangle mesh plus every object of ``β_robot`` as a box of
its class size at its estimated place — from each trajectory sample, over a
window wide enough for every gaze hypothesis, with
``open3d.t.geometry.RaycastingScene``; under one hypothesis (a view offset in
yaw and a pitch) an object is in view when the rays that hit it inside that
hypothesis' field of view stand for at least ``min_pixels`` pixels of the
person's camera.  Rays are cast every ``step_px`` pixels, each standing for
``step_px²`` pixels (the central pixel's solid angle).

Where the eyes point up or down is uncertain too: while the person walks
(path speed at least ``slow_speed_m_s``) the pitch is ``walk_pitch_rad``;
while they stand, people look at the furniture in front of them, and each
hypothesis has its own pitch, drawn once (seeded) uniformly in
``stand_pitch_range_rad``.

A sample costs one ray cast, whatever the number of hypotheses: only the rays
inside the angular box of some candidate object (its bounding box seen from
the eye, plus half a ray step) are cast — the others cannot hit one — and each
hypothesis' exact count of rays per object comes from testing the rays that hit
a candidate against the hypothesis' window.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputTypeError, ValidationError
from ..validation import check_array, check_positive
from .trajectory import sample_speeds
from .visibility import check_class_sizes

__all__ = ["RenderedViewParams", "RenderedView", "TriangleMesh", "box_triangles", "grid_mesh"]

_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
# 12 triangles over the 8 corners (index = 4 * (x > 0) + 2 * (y > 0) + (z > 0))
_BOX_TRIS = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int64)
_NO_HIT = np.iinfo(np.uint32).max


@dataclass(frozen=True)
class RenderedViewParams:
    """Parameters of :class:`RenderedView`.

    Attributes
    ----------
    min_pixels : int
        Pixels an object needs in the person's view to count as seen.
    step_px : float
        Ray spacing, pixels of the person's camera (each ray stands for ``step_px²`` pixels).
    walk_pitch_rad : float
        Pitch of the view while walking, radians (negative: down).
    stand_pitch_range_rad : (float, float)
        Range the hypotheses' pitches are drawn from while the person stands, radians.
    slow_speed_m_s : float
        Below this path speed the person counts as standing, m/s.
    """

    min_pixels: int = 20
    step_px: float = 4.0
    walk_pitch_rad: float = -0.3
    stand_pitch_range_rad: tuple[float, float] = (-0.9, -0.2)
    slow_speed_m_s: float = 0.3

    def __post_init__(self) -> None:
        if not (isinstance(self.min_pixels, (int, np.integer)) and self.min_pixels >= 1):
            raise ValidationError(f"min_pixels must be an integer >= 1, got {self.min_pixels!r}")
        check_positive(self.step_px, "step_px")
        check_positive(self.slow_speed_m_s, "slow_speed_m_s", allow_zero=True)
        lo, hi = self.stand_pitch_range_rad
        if not (-math.pi / 2 < lo <= hi < math.pi / 2):
            raise ValidationError(f"stand_pitch_range_rad must be (lo, hi) with -pi/2 < lo <= hi < pi/2, "
                                  f"got {self.stand_pitch_range_rad!r}")
        if not -math.pi / 2 < self.walk_pitch_rad < math.pi / 2:
            raise ValidationError(f"walk_pitch_rad must be in (-pi/2, pi/2), got {self.walk_pitch_rad!r}")


def box_triangles(centres: np.ndarray, sizes_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned boxes as one triangle mesh: vertices (8K, 3) and triangles (12K, 3); box ``k`` owns
    triangles ``12k .. 12k + 11``."""
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    sizes = np.asarray(sizes_m, dtype=float).reshape(-1, 3)
    v = centres[:, None, :] + 0.5 * sizes[:, None, :] * _CORNERS[None]
    t = _BOX_TRIS[None] + 8 * np.arange(len(centres))[:, None, None]
    return v.reshape(-1, 3), t.reshape(-1, 3)


def grid_mesh(grid, height_m: float = 2.5) -> "TriangleMesh":
    """An occupancy grid's blocked cells extruded to ``height_m`` (one box per run of blocked cells in a row),
    plus a floor: a house mesh where only a 2-D map exists.

    Parameters
    ----------
    grid : OccupancyGrid
    height_m : float
        Height of the extruded cells, metres.

    Returns
    -------
    TriangleMesh
        ``vertices`` (V, 3) and ``triangles`` (T, 3), world frame.
    """
    height_m = check_positive(height_m, "height_m")
    res = grid.resolution
    centres, sizes = [], []
    for r, row in enumerate(np.asarray(grid.blocked, dtype=bool)):
        edges = np.flatnonzero(np.diff(np.r_[0, row.astype(np.int8), 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            x0, y0 = grid.cell_to_world(np.array([[a, r]]))[0] - res / 2
            centres.append((x0 + (b - a) * res / 2, y0 + res / 2, height_m / 2))
            sizes.append(((b - a) * res, res, height_m))
    w, h = grid.shape[1] * res, grid.shape[0] * res
    o = grid.cell_to_world(np.array([[0, 0]]))[0] - res / 2
    centres.append((o[0] + w / 2, o[1] + h / 2, -0.05))
    sizes.append((w, h, 0.1))
    return TriangleMesh(*box_triangles(np.array(centres), np.array(sizes)))


@dataclass(frozen=True)
class TriangleMesh:
    """A triangle mesh: ``vertices`` (V, 3), metres, and ``triangles`` (T, 3) indices."""

    vertices: np.ndarray
    triangles: np.ndarray


class RenderedView:
    """Which objects of the robot's 3-D map a person sees from trajectory samples, per gaze hypothesis.

    Parameters
    ----------
    house_mesh : object with ``vertices`` (V, 3) and ``triangles`` (T, 3)
        The house as a triangle mesh, world frame, metres (walls, floor, furniture) — the robot's map.
    camera : CameraIntrinsics
        The person's view as a pinhole camera (its fields of view and focal length).
    class_size_m : mapping of str to sequence of 3 floats
        Box size per class, metres (objects of other classes are not rendered and never seen).
    params : RenderedViewParams, optional
    """

    def __init__(self, house_mesh, camera, class_size_m: Mapping[str, Sequence[float]],
                 params: RenderedViewParams | None = None) -> None:
        if not (hasattr(house_mesh, "vertices") and hasattr(house_mesh, "triangles")):
            raise InputTypeError(f"house_mesh must have vertices and triangles, got {type(house_mesh).__name__}")
        if params is not None and not isinstance(params, RenderedViewParams):
            raise InputTypeError(f"params must be RenderedViewParams, got {type(params).__name__}")
        self.params = params or RenderedViewParams()
        self._house_v = check_array(house_mesh.vertices, "house_mesh.vertices", shape=(None, 3))
        tri = np.asarray(house_mesh.triangles)
        if tri.ndim != 2 or tri.shape[1] != 3 or (len(tri) and (tri.min() < 0 or tri.max() >= len(self._house_v))):
            raise ValidationError(f"house_mesh.triangles must be (T, 3) indices into the vertices, got shape {tri.shape}")
        self._house_t = tri.astype(np.int64)
        fx, fy = float(camera.fx), float(camera.fy)
        self.fx = fx
        self.hfov_rad = 2.0 * math.atan(camera.width / (2.0 * fx))
        self.vfov_rad = 2.0 * math.atan(camera.height / (2.0 * fy))
        self.class_size_m = check_class_sizes(class_size_m)
        self._key: bytes | None = None
        self._scene = None
        self._n_objects = 0
        self.stats = {"scene_builds": 0, "samples_rendered": 0, "rays": 0}

    # ------------------------------------------------------------------ scene
    def set_objects(self, positions: np.ndarray, classes: Sequence[str]) -> None:
        """The objects to render (``β_robot`` means, (M, 3), and their classes); rebuilt only when they change."""
        positions = check_array(positions, "positions", shape=(None, 3))
        if len(classes) != len(positions):
            raise ValidationError(f"classes must have one entry per position ({len(positions)}), got {len(classes)}")
        sizes = np.array([self.class_size_m.get(c, np.zeros(3)) for c in classes]).reshape(-1, 3)
        key = np.round(positions, 3).tobytes() + sizes.tobytes()
        if key == self._key:
            return
        import open3d as o3d

        bv, bt = box_triangles(positions, sizes)
        verts = np.concatenate([self._house_v, bv]).astype(np.float32)
        tris = np.concatenate([self._house_t, bt + len(self._house_v)]).astype(np.uint32)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(verts)), o3d.core.Tensor(np.ascontiguousarray(tris)))
        self._o3d = o3d
        self._scene = scene
        self._key = key
        self._n_objects = len(positions)
        self._sized = np.any(sizes > 0, axis=1)
        self._lo = positions - 0.5 * sizes  # the boxes' corners, for the rays that can reach them
        self._hi = positions + 0.5 * sizes
        self.stats["scene_builds"] += 1

    # ------------------------------------------------------------------ views
    def pitches(self, traj, hypothesis_pitch: np.ndarray, speed_m_s: float = 0.0) -> np.ndarray:
        """Per hypothesis and sample (K, N), the view's pitch: walking pitch, or the hypothesis' own while standing.

        The speed along the path decides (``traj.speed_m_s`` where the trajectory carries it); a single sample (or samples at one time) takes ``speed_m_s``
        (e.g. the person track's).
        """
        speed = sample_speeds(traj, speed_m_s)
        standing = speed < self.params.slow_speed_m_s
        return np.where(standing[None, :], np.asarray(hypothesis_pitch, dtype=float)[:, None],
                        self.params.walk_pitch_rad)

    def _reachable(self, eye: np.ndarray, heading: float, yaws: np.ndarray, pitches: np.ndarray,
                   objs: np.ndarray, step: float) -> np.ndarray:
        """(len(pitches), len(yaws)): the rays of the grid that fall inside the angular box of one of ``objs``.

        The yaw extent of an axis-aligned box seen from outside its footprint is spanned by its corners
        (all yaws from inside it); its pitch extent runs from its bottom to its top seen at the nearest and
        farthest horizontal distances of its footprint.  Half a ray step is added on every side.
        """
        lo, hi = self._lo[objs], self._hi[objs]
        ex, ey, ez = (float(c) for c in eye)
        cx = np.stack([lo[:, 0], hi[:, 0], hi[:, 0], lo[:, 0]], axis=1) - ex  # footprint corners (M, 4)
        cy = np.stack([lo[:, 1], lo[:, 1], hi[:, 1], hi[:, 1]], axis=1) - ey
        centre = np.arctan2(0.5 * (lo[:, 1] + hi[:, 1]) - ey, 0.5 * (lo[:, 0] + hi[:, 0]) - ex)
        rel = np.angle(np.exp(1j * (np.arctan2(cy, cx) - centre[:, None])))  # corner bearings about the centre's
        margin = 0.5 * step + 1e-4
        y_lo = centre - heading + rel.min(axis=1) - margin
        y_hi = y_lo + rel.max(axis=1) - rel.min(axis=1) + 2 * margin
        inside = (lo[:, 0] <= ex) & (ex <= hi[:, 0]) & (lo[:, 1] <= ey) & (ey <= hi[:, 1])
        dx = np.maximum(np.maximum(lo[:, 0] - ex, ex - hi[:, 0]), 0.0)
        dy = np.maximum(np.maximum(lo[:, 1] - ey, ey - hi[:, 1]), 0.0)
        h_near = np.hypot(dx, dy)
        h_far = np.sqrt(cx**2 + cy**2).max(axis=1)
        top, bottom = hi[:, 2] - ez, lo[:, 2] - ez
        p_hi = np.where(top > 0, np.arctan2(top, h_near), np.arctan2(top, h_far)) + margin
        p_lo = np.where(bottom < 0, np.arctan2(bottom, h_near), np.arctan2(bottom, h_far)) - margin
        # each box a rectangle of grid cells (its yaw interval once per turn the grid spans), painted into a
        # 2-D difference array
        ny, nz = len(yaws), len(pitches)
        r0 = np.searchsorted(pitches, p_lo)
        r1 = np.searchsorted(pitches, p_hi, side="right")
        turns = np.arange(math.floor((yaws[0] - float(y_hi.max())) / (2 * math.pi)),
                          math.ceil((yaws[-1] - float(y_lo.min())) / (2 * math.pi)) + 1) * 2 * math.pi
        lo_t = np.where(inside[:, None], yaws[0], y_lo[:, None] + turns[None, :])
        hi_t = np.where(inside[:, None], yaws[-1], y_hi[:, None] + turns[None, :])
        c0 = np.searchsorted(yaws, lo_t)
        c1 = np.searchsorted(yaws, hi_t, side="right")
        r0, r1 = np.broadcast_to(r0[:, None], c0.shape), np.broadcast_to(r1[:, None], c0.shape)
        ok = (r0 < r1) & (c0 < c1)
        r0, r1, c0, c1 = r0[ok], r1[ok], c0[ok], c1[ok]
        paint = np.zeros((nz + 1, ny + 1), dtype=np.int32)
        np.add.at(paint, (r0, c0), 1)
        np.add.at(paint, (r0, c1), -1)
        np.add.at(paint, (r1, c0), -1)
        np.add.at(paint, (r1, c1), 1)
        return paint.cumsum(axis=0).cumsum(axis=1)[:nz, :ny] > 0

    def views(self, eyes: np.ndarray, headings: np.ndarray, offsets: np.ndarray, pitches: np.ndarray,
              pose: np.ndarray, obj: np.ndarray) -> np.ndarray:
        """Whether object ``obj[p]`` is in view from sample ``pose[p]`` under each hypothesis.

        Parameters
        ----------
        eyes : ndarray, shape (N, 3)
        headings : ndarray, shape (N,)
            Yaw of each sample's view, radians.
        offsets : ndarray, shape (K, N)
            Each hypothesis' yaw offset from the heading, radians.
        pitches : ndarray, shape (K, N)
            Each hypothesis' pitch, radians.
        pose, obj : ndarray of int, shape (P,)
            The sample x object pairs to decide (``obj`` indexes the objects of :meth:`set_objects`).

        Returns
        -------
        ndarray of bool, shape (K, P)
        """
        if self._scene is None:
            raise ValidationError("RenderedView: call set_objects() before views()")
        o3d = self._o3d
        K = offsets.shape[0]
        out = np.zeros((K, len(pose)), dtype=bool)
        if len(pose) == 0:
            return out
        d = self.params.step_px / self.fx
        half_h, half_v = self.hfov_rad / 2.0, self.vfov_rad / 2.0
        scale = self.params.step_px**2
        order = np.argsort(pose, kind="stable")
        bounds = np.flatnonzero(np.r_[True, pose[order][1:] != pose[order][:-1], True])
        for a, b in zip(bounds[:-1], bounds[1:]):
            sel = order[a:b]
            i = int(pose[sel[0]])
            off, pk = offsets[:, i], pitches[:, i]
            y0, y1 = float(off.min()) - half_h, float(off.max()) + half_h
            p0, p1 = max(float(pk.min()) - half_v, -math.pi / 2 + 1e-3), min(float(pk.max()) + half_v, math.pi / 2 - 1e-3)
            ny, nz = int(math.ceil((y1 - y0) / d)) + 1, int(math.ceil((p1 - p0) / d)) + 1
            yaws, pit = np.linspace(y0, y1, ny), np.linspace(p0, p1, nz)
            wanted = np.unique(obj[sel])
            # only the rays inside some wanted object's angular box can hit it; the others are not cast
            cast = self._reachable(eyes[i], float(headings[i]), yaws, pit, wanted, d).ravel()
            prim = np.full(ny * nz, _NO_HIT, dtype=np.int64)
            if not cast.any():
                continue
            idx = np.flatnonzero(cast)
            Y, P = (yaws + float(headings[i]))[idx % ny], pit[idx // ny]
            cp = np.cos(P)
            dirs = np.stack([cp * np.cos(Y), cp * np.sin(Y), np.sin(P)], axis=-1)
            rays = np.concatenate([np.broadcast_to(eyes[i], dirs.shape), dirs], axis=1).astype(np.float32)
            prim[idx] = self._scene.cast_rays(o3d.core.Tensor(rays))["primitive_ids"].numpy()
            self.stats["samples_rendered"] += 1
            self.stats["rays"] += len(rays)
            n_house = len(self._house_t)
            hit = (prim >= n_house) & (prim != _NO_HIT)
            # only the wanted objects that some ray hits can be in view; the rest of the pairs stay False
            hit_obj = (prim[hit] - n_house) // 12
            remap = np.full(self._n_objects, -1)
            present = np.intersect1d(wanted, hit_obj)
            if not len(present):
                continue
            remap[present] = np.arange(len(present))
            ob = np.full(len(prim), -1)
            ob[hit] = remap[hit_obj]
            keep = np.flatnonzero(ob >= 0)
            keep = keep[np.argsort(ob[keep], kind="stable")]  # the rays on wanted objects, grouped by object
            rr, cc = keep // ny, keep % ny
            # each hypothesis' window: rows r0 <= r < r1, columns c0 <= c < c1 of the ray grid
            c0 = np.searchsorted(yaws, off - half_h)
            c1 = np.searchsorted(yaws, off + half_h, side="right")
            r0 = np.searchsorted(pit, pk - half_v)
            r1 = np.searchsorted(pit, pk + half_v, side="right")
            inside = ((rr[None, :] >= r0[:, None]) & (rr[None, :] < r1[:, None])
                      & (cc[None, :] >= c0[:, None]) & (cc[None, :] < c1[:, None]))  # (K, rays)
            starts = np.flatnonzero(np.r_[True, ob[keep][1:] != ob[keep][:-1]])
            counts = np.add.reduceat(inside.astype(np.int32), starts, axis=1)  # (K, present): exact ray counts
            local = remap[obj[sel]]
            rows = local >= 0
            cols, local = sel[rows], local[rows]
            out[:, cols] = counts[:, local] * scale >= self.params.min_pixels
        return out

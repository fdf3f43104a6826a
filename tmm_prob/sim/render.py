"""RGB-D and instance rendering by ray casting with ``open3d.t.geometry.RaycastingScene``.

One :class:`Renderer` holds the static scene (walls, floor, ceiling, furniture,
resting objects) as an Embree BVH; it is rebuilt only when the static mesh
changes (an object was relocated).  Moving parts (the person's body, carried
objects) are passed per call as a *dynamic* mesh: the scene is then rebuilt
with both meshes, which costs well under a millisecond for the few thousand
triangles of a household.

Outputs (:class:`RenderResult`)
-------------------------------
* ``depth`` — metric **z-depth** (along the optical axis, not ray length),
  float32 metres; ``0`` where nothing is hit within ``max_range_m`` (the RGB-D
  convention of real sensors).  Rays are cast with direction ``R (x, y, 1)`` so
  the hit distance *is* the z-depth.
* ``instance`` — int32, the face's instance id, 0 for background (walls,
  floor, ceiling, furniture) and for no return.
* ``rgb`` — uint8, the face's colour times Lambertian shading
  ``ambient + (1 - ambient) |n . l|`` under one directional light ``l``; black
  where nothing is hit.

Adaptive sampling
-----------------
With ``block_px = b > 1`` rays are cast on a coarse grid of every ``b``-th
pixel first.  A ``b x b`` block whose four corner rays hit the *same planar
face* is filled without casting: on a plane ``1/z`` is an affine function of
the pixel coordinates, so bilinear interpolation of ``1/z`` is exact, and the
projection of a convex face is convex, so the whole block lies on it.  Every
other block is ray cast pixel by pixel.  The only approximation: a feature
narrower than ``b`` pixels lying entirely inside a uniform block is missed.
``block_px = 1`` casts every pixel.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..validation import check_pose, check_positive
from ..world.geometry import CameraIntrinsics
from .mesh import Mesh

__all__ = ["RenderParams", "RenderResult", "Renderer"]

logger = logging.getLogger(__name__)

_INVALID = np.uint32(0xFFFFFFFF)


@dataclass(frozen=True)
class RenderParams:
    """Renderer settings.

    Attributes
    ----------
    max_range_m : float
        Hits farther than this (z-depth, metres) count as no return (depth 0).
    block_px : int
        Adaptive sampling block size in pixels (1 = cast every pixel; see the module docstring).
    ambient : float
        Ambient share of the shading, in [0, 1].
    light_dir : tuple of float
        Direction towards the light, world frame (normalised internally).
    nthreads : int
        Threads Embree may use per cast (1 = one core; 0 = all).
    """

    max_range_m: float = 10.0
    block_px: int = 2
    ambient: float = 0.35
    light_dir: tuple[float, float, float] = (0.4, 0.25, 0.88)
    nthreads: int = 1

    def __post_init__(self) -> None:
        check_positive(self.max_range_m, "max_range_m")
        if isinstance(self.block_px, bool) or not isinstance(self.block_px, int) or not 1 <= self.block_px <= 8:
            raise ValidationError(f"block_px must be an integer in [1, 8], got {self.block_px!r}")
        if not 0.0 <= float(self.ambient) <= 1.0:
            raise ValidationError(f"ambient must be in [0, 1], got {self.ambient!r}")
        if isinstance(self.nthreads, bool) or not isinstance(self.nthreads, int) or self.nthreads < 0:
            raise ValidationError(f"nthreads must be a non-negative integer, got {self.nthreads!r}")


@dataclass
class RenderResult:
    """One rendered view.

    Attributes
    ----------
    depth : ndarray, shape (H, W), float32
        z-depth, metres; 0 = no return.
    instance : ndarray, shape (H, W), int32
        0 = background / no return.
    rgb : ndarray, shape (H, W, 3), uint8, or None
        None when rendered with ``rgb=False``.
    rays_cast : int
        Rays actually cast (for benchmarks).
    """

    depth: np.ndarray
    instance: np.ndarray
    rgb: np.ndarray | None
    rays_cast: int = 0


class _CameraPlan:
    """Per-intrinsics precomputation: pixel rays, coarse grid, block interpolation indices."""

    def __init__(self, camera: CameraIntrinsics, block: int) -> None:
        W, H = camera.width, camera.height
        rays_cam = camera.pixel_rays().reshape(-1, 3)  # z = 1
        self.ray_x = np.ascontiguousarray(rays_cam[:, 0], dtype=np.float32)
        self.ray_y = np.ascontiguousarray(rays_cam[:, 1], dtype=np.float32)
        self.shape = (H, W)
        if block == 2:  # the sliced 2x2 path: even pixels only; a trailing odd row/column is cast
            us, vs = np.arange(0, W, 2), np.arange(0, H, 2)
        else:
            us = np.unique(np.r_[np.arange(0, W, block), W - 1])
            vs = np.unique(np.r_[np.arange(0, H, block), H - 1])
        self.us, self.vs = us, vs
        uu, vv = np.meshgrid(us, vs)
        self.coarse_flat = (vv * W + uu).ravel()
        is_coarse = np.zeros(H * W, dtype=bool)
        is_coarse[self.coarse_flat] = True
        rest = np.flatnonzero(~is_coarse)
        self.rest_flat = rest
        ru, rv = rest % W, rest // W
        # block columns / rows: the coarse interval containing each pixel
        cj = np.clip(np.searchsorted(us, ru, side="right") - 1, 0, len(us) - 2)
        ci = np.clip(np.searchsorted(vs, rv, side="right") - 1, 0, len(vs) - 2)
        self.wu = ((ru - us[cj]) / (us[cj + 1] - us[cj])).astype(np.float32)
        self.wv = ((rv - vs[ci]) / (vs[ci + 1] - vs[ci])).astype(np.float32)
        self.all_flat = np.arange(H * W)
        nc = len(us)
        self.c00 = ci * nc + cj
        self.c01 = ci * nc + cj + 1
        self.c10 = (ci + 1) * nc + cj
        self.c11 = (ci + 1) * nc + cj + 1


class Renderer:
    """Ray-cast renderer of a static mesh plus an optional per-call dynamic mesh.

    Parameters
    ----------
    static : Mesh
        Walls, floor, ceiling, furniture and resting objects.
    params : RenderParams, optional
    """

    def __init__(self, static: Mesh, params: RenderParams | None = None) -> None:
        self.params = params or RenderParams()
        light = np.asarray(self.params.light_dir, dtype=float)
        self._light = light / np.linalg.norm(light)
        self._plans: dict[tuple[CameraIntrinsics, int], _CameraPlan] = {}
        self._last_dynamic: tuple[Mesh, object] | None = None
        self.set_static(static)

    # Scene management ---------------------------------------------------
    def set_static(self, static: Mesh) -> None:
        """Replace the static mesh (rebuilds the BVH)."""
        import open3d as o3d

        self._o3d = o3d
        self.static = static
        self._static_v = o3d.core.Tensor(np.ascontiguousarray(static.vertices, dtype=np.float32))
        self._static_t = o3d.core.Tensor(np.ascontiguousarray(static.triangles, dtype=np.uint32))
        self._static_tables = self._face_tables(static)
        self._static_scene = self._build([])
        self._last_dynamic = None

    def _face_tables(self, mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-triangle face index; per-face instance and shaded colour, each with a sentinel row (no return) last."""
        shade = self.params.ambient + (1.0 - self.params.ambient) * np.abs(mesh.face_normal @ self._light)
        rgb = np.clip(mesh.face_rgb * shade[:, None], 0, 255).astype(np.uint8)
        inst = np.r_[mesh.face_instance.astype(np.int32), np.int32(0)]
        rgba = np.zeros((len(rgb) + 1, 4), dtype=np.uint8)
        rgba[:-1, :3] = rgb
        # packed as one uint32 per face: gathering 4-byte words is much faster than (N, 3) uint8 rows
        return mesh.tri_face.astype(np.int64), inst, rgba.view(np.uint32).ravel()

    def _build(self, dynamic: list[tuple]) -> object:
        o3d = self._o3d
        scene = o3d.t.geometry.RaycastingScene(nthreads=self.params.nthreads)
        if len(self.static.triangles):
            scene.add_triangles(self._static_v, self._static_t)
        for v, t in dynamic:
            scene.add_triangles(v, t)
        return scene

    def _dynamic_scene(self, dv, dt) -> tuple:
        """The scenes a view with moving geometry casts into: ``(static scene or None, dynamic-only scene)``."""
        dyn = self._o3d.t.geometry.RaycastingScene(nthreads=self.params.nthreads)
        dyn.add_triangles(dv, dt)
        return (self._static_scene if len(self.static.triangles) else None, dyn)

    def _cast(self, scene, rays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast ``rays`` into one scene, or into a (static, dynamic) pair taking the nearer hit per ray.

        Returns geometry ids (static 0, dynamic 1 — or 0 when there is no static mesh; ``_INVALID`` where
        nothing is hit), primitive ids (int64) and hit distances (float32, inf where nothing is hit).
        """
        nthreads = self.params.nthreads
        if not isinstance(scene, tuple):
            out = scene.cast_rays(rays, nthreads=nthreads)
            return out["geometry_ids"].numpy(), out["primitive_ids"].numpy().astype(np.int64), out["t_hit"].numpy()
        static, dyn = scene
        d = dyn.cast_rays(rays, nthreads=nthreads)
        d_gid, d_prim, d_t = d["geometry_ids"].numpy(), d["primitive_ids"].numpy().astype(np.int64), d["t_hit"].numpy()
        if static is None:
            return d_gid, d_prim, d_t
        s = static.cast_rays(rays, nthreads=nthreads)
        s_gid, s_prim, s_t = s["geometry_ids"].numpy(), s["primitive_ids"].numpy().astype(np.int64), s["t_hit"].numpy()
        use_d = (d_gid != _INVALID) & ((s_gid == _INVALID) | (d_t < s_t))
        gid = np.where(use_d, np.uint32(1), s_gid).astype(s_gid.dtype)
        return gid, np.where(use_d, d_prim, s_prim), np.where(use_d, d_t, s_t)

    def _plan(self, camera: CameraIntrinsics) -> _CameraPlan:
        key = (camera, self.params.block_px)
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = _CameraPlan(camera, self.params.block_px)
        return plan

    # Rendering ----------------------------------------------------------
    def render(
        self, camera: CameraIntrinsics, T_world_cam: np.ndarray, dynamic: Mesh | None = None, rgb: bool = True
    ) -> RenderResult:
        """Render one view.

        Parameters
        ----------
        camera : CameraIntrinsics
        T_world_cam : ndarray, shape (4, 4)
            Camera-to-world pose (OpenCV camera frame).
        dynamic : Mesh, optional
            Moving geometry for this view only (the person, carried objects).
        rgb : bool
            Also produce the colour image.

        Returns
        -------
        RenderResult
        """
        return self._render(camera, check_pose(T_world_cam, "T_world_cam"), dynamic, rgb)

    def _render(self, camera: CameraIntrinsics, T: np.ndarray, dynamic: Mesh | None, rgb: bool) -> RenderResult:
        """:meth:`render` without input validation (the simulator's inner loop)."""
        o3d = self._o3d
        plan = self._plan(camera)
        # Face tables (static first, then dynamic; a sentinel row at the end, picked by face index -1).
        if dynamic is not None and len(dynamic.triangles):
            dv = o3d.core.Tensor(np.ascontiguousarray(dynamic.vertices, dtype=np.float32))
            dt = o3d.core.Tensor(np.ascontiguousarray(dynamic.triangles, dtype=np.uint32))
            # the moving geometry gets a scene (BVH) of its own, and each ray the nearer of its two hits: the
            # static scene's BVH is built once, not again with the person in it for every view
            scene = self._dynamic_scene(dv, dt)
            self._last_dynamic = (dynamic, scene)  # reused by cast_distances with the same dynamic mesh
            s_tri, s_inst, s_rgb = self._static_tables
            d_tri, d_inst, d_rgb = self._face_tables(dynamic)
            n_static_faces = len(s_inst) - 1
            tri_face = np.concatenate([s_tri, d_tri + n_static_faces])
            face_inst = np.concatenate([s_inst[:-1], d_inst])
            face_rgb = np.concatenate([s_rgb[:-1], d_rgb])
            geom_offset = (np.array([0, len(s_tri)], dtype=np.int64) if len(self.static.triangles)
                           else np.array([0], dtype=np.int64))
        else:
            scene = self._static_scene
            tri_face, face_inst, face_rgb = self._static_tables
            geom_offset = np.array([0], dtype=np.int64)
        R = T[:3, :3].astype(np.float32)
        origin = T[:3, 3].astype(np.float32)
        H, W = plan.shape
        n = H * W
        face = np.empty(n, dtype=np.int64)
        z = np.empty(n, dtype=np.float32)

        def cast(flat: np.ndarray) -> None:
            # d = R (x, y, 1), written out: a BLAS matmul of (N, 3) x (3, 3) is slower than this
            rx, ry = plan.ray_x[flat], plan.ray_y[flat]
            rays = np.empty((len(flat), 6), dtype=np.float32)
            rays[:, :3] = origin
            for a in range(3):
                rays[:, 3 + a] = rx * R[a, 0] + ry * R[a, 1] + R[a, 2]
            gid, prim, t_hit = self._cast(scene, o3d.core.Tensor(rays))
            miss = gid == _INVALID
            if len(geom_offset) > 1:
                prim += geom_offset[np.where(miss, 0, gid)]
            prim[miss] = 0
            f = tri_face[prim]
            f[miss] = -1
            face[flat] = f
            t_hit[miss] = 0.0
            z[flat] = t_hit

        if self.params.block_px == 1:
            cast(plan.all_flat)
            rays_cast = n
        elif self.params.block_px == 2:
            # Regular 2x2 blocks by slicing: a pixel between two coarse samples needs those two on one face,
            # a block centre all four; 1/z at the midpoint (centre) is the mean of the two (four) samples.
            face[:] = -2  # -2: still to cast
            cast(plan.coarse_flat)
            F = face.reshape(H, W)
            Z = z.reshape(H, W)
            Fc = F[0::2, 0::2]
            Zc = Z[0::2, 0::2]
            iz = np.zeros_like(Zc)
            np.divide(1.0, Zc, out=iz, where=Zc > 0)
            hc, wc = Fc.shape

            def fill(rows: slice, cols: slice, keys: list[np.ndarray], invs: list[np.ndarray]) -> None:
                same = keys[0] == keys[1]
                for k in keys[2:]:
                    same &= keys[0] == k
                inv = sum(invs) / len(invs)
                zz = np.zeros_like(inv)
                np.divide(1.0, inv, out=zz, where=inv > 0)
                F[rows, cols] = np.where(same, keys[0], -2)
                Z[rows, cols] = zz

            odd_c, odd_r = slice(1, 2 * wc - 1, 2), slice(1, 2 * hc - 1, 2)
            fill(slice(0, None, 2), odd_c, [Fc[:, :-1], Fc[:, 1:]], [iz[:, :-1], iz[:, 1:]])
            fill(odd_r, slice(0, None, 2), [Fc[:-1], Fc[1:]], [iz[:-1], iz[1:]])
            fill(odd_r, odd_c, [Fc[:-1, :-1], Fc[:-1, 1:], Fc[1:, :-1], Fc[1:, 1:]],
                 [iz[:-1, :-1], iz[:-1, 1:], iz[1:, :-1], iz[1:, 1:]])
            refine = np.flatnonzero(face == -2)
            if len(refine):
                cast(refine)
            rays_cast = len(plan.coarse_flat) + len(refine)
        else:
            cast(plan.coarse_flat)
            fc = face[plan.coarse_flat]
            zc = z[plan.coarse_flat]
            k00 = fc[plan.c00]
            uniform = (k00 == fc[plan.c01]) & (k00 == fc[plan.c10]) & (k00 == fc[plan.c11])
            iz = np.zeros_like(zc)
            np.divide(1.0, zc, out=iz, where=zc > 0)
            idx = np.flatnonzero(uniform)
            wu, wv = plan.wu[idx], plan.wv[idx]
            i00, i01, i10, i11 = iz[plan.c00[idx]], iz[plan.c01[idx]], iz[plan.c10[idx]], iz[plan.c11[idx]]
            inv = i00 + wu * (i01 - i00) + wv * (i10 - i00 + wu * (i11 - i10 - i01 + i00))
            flat_u = plan.rest_flat[idx]
            face[flat_u] = k00[idx]
            zu = np.zeros_like(inv)
            np.divide(1.0, inv, out=zu, where=inv > 0)
            z[flat_u] = zu
            refine = plan.rest_flat[~uniform]
            if len(refine):
                cast(refine)
            rays_cast = len(plan.coarse_flat) + len(refine)
        face[z > self.params.max_range_m] = -1
        no_return = face < 0
        z[no_return] = 0.0
        depth = z.reshape(H, W)
        instance = face_inst[face].reshape(H, W)
        image = None
        if rgb:
            image = np.ascontiguousarray(face_rgb[face].view(np.uint8).reshape(H, W, 4)[:, :, :3])
        return RenderResult(depth, instance, image, rays_cast)

    def cast_distances(self, origins: np.ndarray, targets: np.ndarray, dynamic: Mesh | None = None) -> np.ndarray:
        """Distance (metres) from each origin (N, 3) towards its target (N, 3) to the first surface hit.

        The static scene plus ``dynamic`` (e.g. the person's body) is tested;
        ``inf`` where nothing is hit.  Used for keypoint occlusion tests.
        """
        o = np.asarray(origins, dtype=np.float32).reshape(-1, 3)
        d = np.asarray(targets, dtype=np.float32).reshape(-1, 3) - o
        length = np.linalg.norm(d, axis=1)
        d = d / np.maximum(length, 1e-9)[:, None]
        rays = np.ascontiguousarray(np.concatenate([o, d], axis=1), dtype=np.float32)
        scene = self._static_scene
        if dynamic is not None and self._last_dynamic is not None and self._last_dynamic[0] is dynamic:
            scene = self._last_dynamic[1]
        elif dynamic is not None and len(dynamic.triangles):
            o3d = self._o3d
            scene = self._dynamic_scene(o3d.core.Tensor(np.ascontiguousarray(dynamic.vertices, dtype=np.float32)),
                                        o3d.core.Tensor(np.ascontiguousarray(dynamic.triangles, dtype=np.uint32)))
        return self._cast(scene, self._o3d.core.Tensor(rays))[2].astype(float)

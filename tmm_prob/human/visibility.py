"""Graded visibility of objects from a person's poses: field of view x range x occlusion.

For every pose ``i`` (eye point, heading, heading uncertainty) and every
object ``j`` the weight is

    w[i, j] = f_fov(i, j) * f_vert(i, j) * f_range(i, j) * f_occ(i, j)   in [0, 1]

* ``f_fov`` — the probability that the object's bearing lies inside a cone of
  ``fov_deg`` centred on the *uncertain* heading: with the heading
  ``~ N(h, sigma_h^2 + sigma_edge^2)`` (``sigma_edge = fov_falloff_deg``, the
  softness of attention at the edge of the view) it is
  ``Phi((a + half - Δ) / sigma) - Phi((a - half - Δ) / sigma)`` summed over
  the wrapped copies ``a = -2π, 0, 2π`` (``Δ`` the bearing relative to ``h``).
  Far from a sighting the heading is uncertain and the cone smears out into a
  nearly isotropic weight of about ``fov / 360°``.
* ``f_vert`` — the same soft window in elevation (``vfov_deg`` about the
  eye pitch ``pitch_deg``): objects at the person's feet are less seen.
* ``f_range`` — ``Phi((range_m - d) / range_falloff_m)``, ``d`` the 3-D distance.
* ``f_occ`` — a soft shadow from a ray cast on the grid: 0 when the ray from
  the eye to the object crosses a blocked cell; otherwise
  ``min(1, min_s sdf(s) / rho(s))``, where ``sdf`` is the clearance of the
  ray (signed distance to the nearest blocked cell) and ``rho(s)`` the radius
  at ``s`` of the cone from the eye to a disc of ``object_radius_m`` around
  the object (plus half a cell of grid uncertainty).  A ray that clears
  every obstacle by the cone radius sees the whole object; one that grazes a
  wall corner sees part of it.  The last ``occlusion_end_margin_m`` of each
  ray is not tested (the furniture an object stands on or leans against does
  not hide it).

Everything is vectorised over all pose x object pairs; pairs whose other
factors are below ``min_weight`` are not ray cast (their weight is 0).  The
rays are sphere-traced together on the grid's signed distance field (built
once per grid): each step advances a ray by its clearance (at least
``ray_step_cells``), so a ray across an open room takes a handful of steps
instead of one per cell.  The loop is over steps, never over rays or objects.

:func:`visible_surface_offset` is where a viewer places an object it sees:
not its centre but the centroid of the surface in view (the faces of its box
turned towards the eye, each weighted by the pixels it covers), which lies
towards the viewer and, seen from above, up on the top face.

:func:`binary_visibility` is the deterministic baseline's view: a hard cone
of the same ``fov_deg`` / ``vfov_deg``, a hard ``range_m`` and the same ray cast
(visible when the ray crosses no blocked cell).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from ..errors import InputTypeError, ValidationError
from ..validation import check_array, check_positive
from ..world.occupancy import OccupancyGrid

__all__ = ["VisibilityParams", "VisibilityModel", "ViewFactors", "visibility_weights", "binary_visibility",
           "params_for_camera", "class_ranges_for_camera", "visible_surface_offset", "check_class_sizes"]


@dataclass(frozen=True)
class VisibilityParams:
    """Parameters of the graded visibility.

    Attributes
    ----------
    fov_deg : float
        Full horizontal field of view, degrees.
    fov_falloff_deg : float
        1-sigma softness of the edge of the horizontal view, degrees (added in
        quadrature to the heading uncertainty of each pose).
    vfov_deg : float
        Full vertical field of view, degrees.
    pitch_deg : float
        Elevation of the centre of the vertical view, degrees (negative: looking down).
    vfov_falloff_deg : float
        1-sigma softness of the vertical edges, degrees.
    range_m : float
        Distance at which the range factor is 1/2, metres.
    range_falloff_m : float
        1-sigma width of the range falloff, metres.
    object_radius_m : float
        Radius of the disc around an object that must be unobstructed for it
        to count as fully seen (the soft-shadow cone), metres.
    occlusion_end_margin_m : float
        Blocked cells within this distance of the object do not occlude it, metres.
    ray_step_cells : float
        Smallest sphere-tracing step, in cells (<= 1).
    min_weight : float
        Pairs whose field-of-view x range factor is below this are not ray cast and get 0.
    """

    fov_deg: float = 120.0
    fov_falloff_deg: float = 8.0
    vfov_deg: float = 100.0
    pitch_deg: float = -20.0
    vfov_falloff_deg: float = 8.0
    range_m: float = 6.0
    range_falloff_m: float = 0.75
    object_radius_m: float = 0.1
    occlusion_end_margin_m: float = 0.3
    ray_step_cells: float = 1.0
    min_weight: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("fov_deg", "vfov_deg"):
            v = check_positive(getattr(self, name), name)
            if v > 360.0:
                raise ValidationError(f"{name} must be in (0, 360] degrees, got {v!r}")
        for name in ("fov_falloff_deg", "vfov_falloff_deg", "range_m", "range_falloff_m"):
            check_positive(getattr(self, name), name)
        for name in ("object_radius_m", "occlusion_end_margin_m", "min_weight"):
            check_positive(getattr(self, name), name, allow_zero=True)
        step = check_positive(self.ray_step_cells, "ray_step_cells")
        if step > 1.0:
            raise ValidationError(f"ray_step_cells must be in (0, 1], got {step!r}")
        if not np.isfinite(self.pitch_deg) or abs(self.pitch_deg) > 90.0:
            raise ValidationError(f"pitch_deg must be in [-90, 90], got {self.pitch_deg!r}")


@dataclass(frozen=True)
class ViewFactors:
    """Pose x object pairs that could be in view, with everything but the horizontal field of view.

    Attributes
    ----------
    pose, obj : ndarray of int, shape (P,)
        Pose (sample) and object index of each pair.
    bearing : ndarray, shape (P,)
        Bearing of the object relative to the pose's heading, radians in [-pi, pi].
    dist : ndarray, shape (P,)
        Eye-to-object distance, metres.
    range_m : ndarray, shape (P,)
        The object's visibility range, metres.
    elevation : ndarray, shape (P,)
        Elevation of the object relative to the centre of the vertical view (``pitch_deg``), radians.
    f_range, f_vert, f_occ : ndarray, shape (P,)
        The range, elevation and occlusion factors of :meth:`VisibilityModel.weights`
        (``f_occ > 0``: the ray from the eye reaches the object).
    n_poses, n_objects : int
    """

    pose: np.ndarray
    obj: np.ndarray
    bearing: np.ndarray
    dist: np.ndarray
    range_m: np.ndarray
    elevation: np.ndarray
    f_range: np.ndarray
    f_vert: np.ndarray
    f_occ: np.ndarray
    n_poses: int
    n_objects: int

    @property
    def other(self) -> np.ndarray:
        """Range x elevation x occlusion: :meth:`VisibilityModel.weights` without the horizontal view."""
        return self.f_range * self.f_vert * self.f_occ

    def __len__(self) -> int:
        return len(self.pose)


def _soft_window(delta: np.ndarray, half: float, sigma: np.ndarray | float, wrap: bool) -> np.ndarray:
    """P(|delta + e| <= half) for e ~ N(0, sigma²), on the circle when ``wrap`` (delta in [-pi, pi]).

    On the circle, up to sigma = 1.5 rad the copies at ±2π are added (the next ones
    contribute < 1e-6); above it the wrapped normal's Fourier series is used,
    ``half/π + Σ_n 2 sin(n half) cos(n delta) exp(-n² sigma² / 2) / (n π)``, which
    converges in a few terms there.
    """
    sigma = np.maximum(np.broadcast_to(sigma, np.shape(delta)), 1e-6)
    if not wrap:
        return np.clip(ndtr((half - delta) / sigma) - ndtr((-half - delta) / sigma), 0.0, 1.0)
    flat_d, flat_s = np.ravel(delta), np.ravel(sigma)
    out = np.empty(flat_d.shape)
    wide = flat_s > 1.5
    near = np.nonzero(~wide)[0]
    dl, sg = flat_d[near], flat_s[near]
    res = ndtr((half - dl) / sg) - ndtr((-half - dl) / sg)
    # the copies at ±2π matter only where the blur reaches past ±π
    far = np.nonzero(sg * 6.0 > np.pi - half)[0]
    if len(far):
        d2, s2 = dl[far], sg[far]
        for a in (-2.0 * np.pi, 2.0 * np.pi):
            res[far] += ndtr((half - d2 - a) / s2) - ndtr((-half - d2 - a) / s2)
    out[near] = res
    wide_i = np.nonzero(wide)[0]
    if len(wide_i):
        dl, sg = flat_d[wide_i], flat_s[wide_i]
        res = np.full(len(wide_i), half / np.pi)
        for k in range(1, 8):
            res += 2.0 * np.sin(k * half) * np.cos(k * dl) * np.exp(-0.5 * (k * sg) ** 2) / (k * np.pi)
        out[wide_i] = res
    return np.clip(out.reshape(np.shape(delta)), 0.0, 1.0)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class VisibilityModel:
    """Graded (and binary) visibility on one grid; the grid's lookup table is built once.

    Parameters
    ----------
    grid : OccupancyGrid
        Cells that block sight (occupied or unknown).  Use the map itself, not
        the inflated one.
    params : VisibilityParams, optional
    """

    def __init__(self, grid: OccupancyGrid, params: VisibilityParams | None = None) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise InputTypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        if params is not None and not isinstance(params, VisibilityParams):
            raise InputTypeError(f"params must be VisibilityParams, got {type(params).__name__}")
        self.grid = grid
        self.params = params or VisibilityParams()
        h, w = grid.shape
        # one padding cell of "blocked" around the map: off-map ray samples block
        padded = np.ones((h + 2, w + 2), dtype=bool)
        padded[1:-1, 1:-1] = grid.blocked
        self._blocked_flat = padded.ravel()
        self._pw = w + 2
        self._ph = h + 2
        self._sdf_flat: np.ndarray | None = None

    # ------------------------------------------------------------------
    def _check(self, eyes, headings, objects, heading_sigma):
        eyes = check_array(eyes, "eyes")
        if eyes.ndim != 2 or eyes.shape[1] != 3:
            raise ValidationError(f"eyes must have shape (N, 3), got {eyes.shape}")
        n = len(eyes)
        headings = check_array(headings, "headings", shape=(n,))
        objects = check_array(objects, "objects")
        if objects.ndim != 2 or objects.shape[1] != 3:
            raise ValidationError(f"objects must have shape (M, 3), got {objects.shape}")
        if heading_sigma is None:
            heading_sigma = np.zeros(n)
        else:
            heading_sigma = np.broadcast_to(check_array(heading_sigma, "heading_sigma"), (n,)).astype(float)
            if np.any(heading_sigma < 0):
                raise ValidationError("heading_sigma must be >= 0")
        return eyes, headings, objects, heading_sigma

    def _pairs(self, eyes: np.ndarray, headings: np.ndarray, objects: np.ndarray, max_dist: float):
        """Flat indices of the pairs within ``max_dist`` and their distance, bearing and elevation."""
        m = len(objects)
        dxy2 = (objects[None, :, 0] - eyes[:, None, 0]) ** 2 + (objects[None, :, 1] - eyes[:, None, 1]) ** 2
        dz = objects[None, :, 2] - eyes[:, None, 2]
        dist2 = dxy2 + dz**2
        cand = np.nonzero(dist2.ravel() <= max_dist**2)[0]
        ii, jj = np.divmod(cand, m)
        dist = np.sqrt(dist2.ravel()[cand])
        dx, dy = objects[jj, 0] - eyes[ii, 0], objects[jj, 1] - eyes[ii, 1]
        bearing = _wrap(np.arctan2(dy, dx) - headings[ii])
        elevation = np.arctan2(dz.ravel()[cand], np.sqrt(dxy2.ravel()[cand]))
        return cand, ii, jj, dist, bearing, elevation

    def _ranges(self, object_range_m: np.ndarray | None, m: int) -> np.ndarray:
        if object_range_m is None:
            return np.full(m, self.params.range_m)
        r = np.broadcast_to(check_array(object_range_m, "object_range_m"), (m,)).astype(float)
        if np.any(r <= 0):
            raise ValidationError("object_range_m must be > 0")
        return r

    def weights(
        self, eyes: np.ndarray, headings: np.ndarray, objects: np.ndarray, heading_sigma: np.ndarray | None = None,
        object_range_m: np.ndarray | None = None,
    ) -> np.ndarray:
        """Graded visibility ``w[pose, object]``.

        Parameters
        ----------
        eyes : array_like, shape (N, 3)
            Eye points, metres, world frame.
        headings : array_like, shape (N,)
            Gaze yaw, radians.
        objects : array_like, shape (M, 3)
            Object positions, metres, world frame.
        heading_sigma : array_like, shape (N,), optional
            1-sigma heading uncertainty of each pose, radians (0 by default).
        object_range_m : array_like, shape (M,), optional
            Per-object ``range_m`` (small objects are noticed only up close), metres.

        Returns
        -------
        ndarray, shape (N, M)
            In [0, 1].
        """
        eyes, headings, objects, heading_sigma = self._check(eyes, headings, objects, heading_sigma)
        p = self.params
        n, m = len(eyes), len(objects)
        out = np.zeros(n * m)
        if n == 0 or m == 0:
            return out.reshape(n, m)
        ranges = self._ranges(object_range_m, m)
        # beyond range_m + 5 falloff widths the range factor is < 3e-7
        cand, ii, jj, dist, bearing, elevation = self._pairs(eyes, headings, objects,
                                                             float(ranges.max()) + 5 * p.range_falloff_m)
        sig_h = np.sqrt(heading_sigma**2 + np.radians(p.fov_falloff_deg) ** 2)[ii]
        w = ndtr((ranges[jj] - dist) / p.range_falloff_m)
        w *= _soft_window(bearing, np.radians(p.fov_deg) / 2.0, sig_h, wrap=True)
        w *= _soft_window(elevation - np.radians(p.pitch_deg), np.radians(p.vfov_deg) / 2.0,
                          np.radians(p.vfov_falloff_deg), wrap=False)
        keep = np.nonzero(w >= max(p.min_weight, 1e-12))[0]
        if len(keep):
            k_i, k_j = ii[keep], jj[keep]
            out[cand[keep]] = w[keep] * self._trace(eyes[k_i, :2], objects[k_j, :2], graded=True)
        return out.reshape(n, m)

    def view_factors(
        self, eyes: np.ndarray, headings: np.ndarray, objects: np.ndarray, object_range_m: np.ndarray | None = None,
        max_offset_rad: float = np.pi, max_range_scale: float = 1.0,
    ) -> ViewFactors:
        """The heading-free parts of :meth:`weights`, per candidate pose x object pair.

        For a view direction ``headings + offset`` the weight of a pair is
        ``other * fov_window(bearing - offset, sigma)`` (see :meth:`fov_window`), which
        with ``offset = 0`` is :meth:`weights`.  Pairs are kept whose elevation factor is
        at least ``min_weight``, whose distance is within ``max_range_scale`` times the
        object's range (plus five falloff widths) and whose bearing is within
        ``fov_deg / 2 + max_offset_rad`` of the heading; only those are ray cast.

        Parameters
        ----------
        eyes, headings, objects, object_range_m
            As in :meth:`weights`.
        max_offset_rad : float
            Largest view offset the caller will apply, radians (``pi``: every bearing).
        max_range_scale : float
            Largest factor the caller will apply to the ranges.

        Returns
        -------
        ViewFactors
        """
        eyes, headings, objects, _ = self._check(eyes, headings, objects, None)
        max_offset_rad = check_positive(max_offset_rad, "max_offset_rad", allow_zero=True)
        max_range_scale = check_positive(max_range_scale, "max_range_scale")
        p = self.params
        n, m = len(eyes), len(objects)
        if n == 0 or m == 0:
            e_i, e_f = np.zeros(0, dtype=np.int64), np.zeros(0)
            return ViewFactors(e_i, e_i, e_f, e_f, e_f, e_f, e_f, e_f, e_f, n, m)
        ranges = self._ranges(object_range_m, m)
        slack = 5 * p.range_falloff_m
        cand, ii, jj, dist, bearing, elevation = self._pairs(eyes, headings, objects,
                                                             float(ranges.max()) * max_range_scale + slack)
        vert = _soft_window(elevation - np.radians(p.pitch_deg), np.radians(p.vfov_deg) / 2.0,
                            np.radians(p.vfov_falloff_deg), wrap=False)
        reach = np.radians(p.fov_deg) / 2.0 + max_offset_rad + 5.0 * np.radians(p.fov_falloff_deg)
        keep = np.nonzero((vert >= max(p.min_weight, 1e-12)) & (np.abs(bearing) <= reach)
                          & (dist <= ranges[jj] * max_range_scale + slack))[0]
        ii, jj, bearing, dist, vert = ii[keep], jj[keep], bearing[keep], dist[keep], vert[keep]
        elevation = elevation[keep] - np.radians(p.pitch_deg)
        occ = self._trace(eyes[ii, :2], objects[jj, :2], graded=True) if len(keep) else np.zeros(0)
        seen = np.nonzero(occ > 0.0)[0]
        ii, jj, dist = ii[seen], jj[seen], dist[seen]
        r = ranges[jj]
        return ViewFactors(ii, jj, bearing[seen], dist, r, elevation[seen], ndtr((r - dist) / p.range_falloff_m),
                           vert[seen], occ[seen], n, m)

    def offset_views(self, factors: ViewFactors, offsets: np.ndarray, range_scale: np.ndarray | float = 1.0
                     ) -> np.ndarray:
        """The baseline's sharp view of every pair under view-offset hypotheses.

        Hypothesis ``k`` turns every pose's view by ``offsets[k, pose]`` and scales the ranges by
        ``range_scale[k]``: a pair is in view when its bearing is inside the turned cone
        (``fov_deg``), its elevation inside ``vfov_deg``, its distance within the scaled range and
        the ray reaches it.  With zero offsets and scale 1 this is :meth:`visible`.

        Parameters
        ----------
        factors : ViewFactors
            From :meth:`view_factors` (with ``max_offset_rad`` / ``max_range_scale`` covering the hypotheses).
        offsets : array_like, shape (K, n_poses)
            View offsets, radians.
        range_scale : float or array_like, shape (K,)

        Returns
        -------
        ndarray of bool, shape (K, P)
        """
        if not isinstance(factors, ViewFactors):
            raise InputTypeError(f"factors must be ViewFactors, got {type(factors).__name__}")
        offsets = check_array(offsets, "offsets")
        if offsets.ndim != 2 or offsets.shape[1] != factors.n_poses:
            raise ValidationError(f"offsets must have shape (K, {factors.n_poses}), got {offsets.shape}")
        k = offsets.shape[0]
        scale = np.broadcast_to(check_array(range_scale, "range_scale"), (k,))
        if np.any(scale <= 0):
            raise ValidationError("range_scale must be > 0")
        bearing = _wrap(factors.bearing[None, :] - offsets[:, factors.pose])
        return self._in_cone(bearing, factors.dist[None, :], factors.range_m[None, :] * scale[:, None],
                             factors.elevation[None, :])

    def _in_cone(self, bearing, dist, range_m, elevation) -> np.ndarray:
        """The baseline's sharp view test (ray cast aside): bearing in ``fov_deg``, distance within the
        range, elevation (relative to ``pitch_deg``) in ``vfov_deg``."""
        p = self.params
        return ((np.abs(bearing) <= np.radians(p.fov_deg) / 2.0) & (dist <= range_m)
                & (np.abs(elevation) <= np.radians(p.vfov_deg) / 2.0))

    def fov_window(self, bearing: np.ndarray, sigma: np.ndarray | float = 0.0) -> np.ndarray:
        """The horizontal field-of-view factor of :meth:`weights` for bearings relative to the view direction.

        ``sigma`` (radians) is the view-direction uncertainty, added in quadrature to ``fov_falloff_deg``.
        """
        p = self.params
        sig = np.sqrt(np.asarray(sigma, dtype=float) ** 2 + np.radians(p.fov_falloff_deg) ** 2)
        return _soft_window(_wrap(np.asarray(bearing, dtype=float)), np.radians(p.fov_deg) / 2.0, sig, wrap=True)

    def visible(self, eyes: np.ndarray, headings: np.ndarray, objects: np.ndarray,
                object_range_m: np.ndarray | None = None) -> np.ndarray:
        """Binary visibility (the deterministic baseline): hard cone, hard range (per object when given), the ray cast.

        Returns
        -------
        ndarray of bool, shape (N, M)
        """
        eyes, headings, objects, _ = self._check(eyes, headings, objects, None)
        p = self.params
        n, m = len(eyes), len(objects)
        if n == 0 or m == 0:
            return np.zeros((n, m), dtype=bool)
        ranges = self._ranges(object_range_m, m)
        cand, ii, jj, dist, bearing, elevation = self._pairs(eyes, headings, objects, float(ranges.max()))
        keep = np.nonzero(self._in_cone(bearing, dist, ranges[jj], elevation - np.radians(p.pitch_deg)))[0]
        out = np.zeros(n * m, dtype=bool)
        if len(keep):
            out[cand[keep]] = self._trace(eyes[ii[keep], :2], objects[jj[keep], :2], graded=False) > 0.5
        return out.reshape(n, m)

    # ------------------------------------------------------------------
    def _sdf(self) -> np.ndarray:
        """Signed distance to the nearest blocked cell, in cells, of the padded grid (flat); built once."""
        if self._sdf_flat is None:
            from scipy import ndimage

            padded = self._blocked_flat.reshape(self._ph, self._pw)
            outside = ndimage.distance_transform_edt(~padded) - 0.5
            inside = ndimage.distance_transform_edt(padded) - 0.5
            sdf = np.where(padded, -inside, outside)
            sdf[0, :] = sdf[-1, :] = sdf[:, 0] = sdf[:, -1] = -np.inf  # off the map blocks
            self._sdf_flat = sdf.ravel()
        return self._sdf_flat

    def _trace(self, start: np.ndarray, end: np.ndarray, graded: bool) -> np.ndarray:
        """Sphere-trace segments on the grid's signed distance field.

        Returns the occlusion factor of each segment (K,): 0 when the ray
        crosses a blocked cell, else ``min(1, min_s sdf(s) / rho(s))`` with the
        cone radius ``rho(s) = object_radius * s / L + 1/2 cell`` (graded), or
        1 (not graded).  The first half cell and the last ``occlusion_end_margin_m``
        are not tested.
        """
        grid, p = self.grid, self.params
        sdf = self._sdf()
        pw, ph = self._pw, self._ph
        # + 1: the padding cell; end points clipped into the padded box so that every point of a
        # segment indexes it without a per-step clip
        hi_x, hi_y = pw - 1e-6, ph - 1e-6
        raw0, raw1 = grid._to_grid_frame(start) + 1.0, grid._to_grid_frame(end) + 1.0
        off_map = ((raw0 < 1.0) | (raw0 >= [pw - 1.0, ph - 1.0])).any(axis=1)
        off_map |= ((raw1 < 1.0) | (raw1 >= [pw - 1.0, ph - 1.0])).any(axis=1)
        g0 = np.clip(raw0, 0.0, [hi_x, hi_y])
        g1 = np.clip(raw1, 0.0, [hi_x, hi_y])
        d = g1 - g0
        length = np.hypot(d[:, 0], d[:, 1])
        unit = d / np.maximum(length, 1e-12)[:, None]
        margin = p.occlusion_end_margin_m / grid.resolution
        s = np.minimum(0.5, length)
        s_hi = length - max(margin, 0.5)
        r_obj = p.object_radius_m / grid.resolution
        out = np.where(off_map, 0.0, 1.0)  # an eye or an object off the map sees / is seen by nothing
        idx = np.nonzero((s_hi > s) & ~off_map)[0]
        s, s_hi, x0, y0 = s[idx], s_hi[idx], g0[idx, 0], g0[idx, 1]
        ux, uy = unit[idx, 0], unit[idx, 1]
        cone = r_obj / np.maximum(length[idx], 1e-12)
        ratio = np.full(len(idx), np.inf)
        alive = np.ones(len(idx), dtype=bool)
        n_alive = len(idx)
        step_min = p.ray_step_cells
        while n_alive:
            v = sdf[(y0 + s * uy).astype(np.int64) * pw + (x0 + s * ux).astype(np.int64)]
            ratio = np.minimum(ratio, v / (cone * s + 0.5) if graded else v)
            hit = v <= 0.0
            done = alive & (hit | (s >= s_hi))
            if done.any():
                fin = np.nonzero(done)[0]
                out[idx[fin]] = np.where(hit[fin], 0.0, np.clip(ratio[fin], 0.0, 1.0) if graded else 1.0)
                alive[fin] = False
                n_alive -= len(fin)
                if n_alive < 0.6 * len(idx):
                    keep = np.nonzero(alive)[0]
                    idx, s, s_hi, x0, y0 = idx[keep], s[keep], s_hi[keep], x0[keep], y0[keep]
                    ux, uy, cone, ratio, v = ux[keep], uy[keep], cone[keep], ratio[keep], v[keep]
                    alive = np.ones(len(idx), dtype=bool)
            # a free cell's value is at most ~0.92 cells more than the clearance of any point in it
            s = np.minimum(s + np.maximum(v - 1.0, step_min), s_hi)
        return out


def visibility_weights(
    eyes: np.ndarray,
    headings: np.ndarray,
    objects: np.ndarray,
    grid: OccupancyGrid,
    params: VisibilityParams | None = None,
    heading_sigma: np.ndarray | None = None,
) -> np.ndarray:
    """Graded visibility ``w[pose, object]`` in [0, 1] (see :meth:`VisibilityModel.weights`).

    Builds a :class:`VisibilityModel` per call; keep one for repeated queries on the same grid.
    """
    return VisibilityModel(grid, params).weights(eyes, headings, objects, heading_sigma)


def binary_visibility(
    eyes: np.ndarray, headings: np.ndarray, objects: np.ndarray, grid: OccupancyGrid,
    params: VisibilityParams | None = None,
) -> np.ndarray:
    """Binary visibility of the deterministic baseline (see :meth:`VisibilityModel.visible`)."""
    return VisibilityModel(grid, params).visible(eyes, headings, objects)


def params_for_camera(camera, pitch_deg: float = -17.0, **overrides) -> VisibilityParams:
    """:class:`VisibilityParams` whose view is a pinhole camera's (e.g. the simulated person's head camera).

    Parameters
    ----------
    camera : CameraIntrinsics
        ``fov_deg`` and ``vfov_deg`` come from its width, height and focal lengths.
    pitch_deg : float
        Elevation of the optical axis, degrees (the simulated person walks with the head pitched ~ -17°).
    **overrides
        Any other :class:`VisibilityParams` field.
    """
    import math

    hfov = math.degrees(2.0 * math.atan(camera.width / (2.0 * camera.fx)))
    vfov = math.degrees(2.0 * math.atan(camera.height / (2.0 * camera.fy)))
    return VisibilityParams(**{"fov_deg": hfov, "vfov_deg": vfov, "pitch_deg": pitch_deg, **overrides})


def class_ranges_for_camera(camera, class_sizes_m, min_pixels: int = 20) -> dict[str, float]:
    """Per class, the distance at which an object still covers ``min_pixels`` pixels of ``camera``, metres.

    An object of extent ``a x b`` (its two largest dimensions) covers about
    ``(f a / d)(f b / d)`` pixels at distance ``d``, so its range is ``f sqrt(a b / min_pixels)``.

    Parameters
    ----------
    camera : CameraIntrinsics
    class_sizes_m : mapping of str to sequence of 3 floats
        Object size per class, metres.
    min_pixels : int
        Pixels an object needs to count as seen.
    """
    import math

    if not (isinstance(min_pixels, (int, np.integer)) and min_pixels >= 1):
        raise ValidationError(f"min_pixels must be an integer >= 1, got {min_pixels!r}")
    f = math.sqrt(float(camera.fx) * float(camera.fy))
    out = {}
    for cls, size in class_sizes_m.items():
        dims = sorted(check_array(size, f"class_sizes_m[{cls!r}]", shape=(3,)))
        a, b = dims[-2], dims[-1]
        out[str(cls)] = float(f * math.sqrt(max(a * b, 1e-12) / min_pixels))
    return out


def visible_surface_offset(centres: np.ndarray, sizes_m: np.ndarray, eyes: np.ndarray) -> np.ndarray:
    """Offset from an object's centre to the centroid of its surface in view from ``eyes``, metres.

    A viewer that locates an object from what it sees of it (the mean of the object's depth pixels,
    as a person's or a depth camera's view does) places it on the visible surface, not at the centre:
    towards the eye and, seen from above, up on the top face.  The object is modelled as a box of its
    class size, axis-aligned with a square footprint (its side the mean of the two horizontal sizes,
    since the object's yaw is not known); each face turned towards the eye contributes its centre,
    weighted by the pixels it covers (area x cos(incidence) / distance²).

    Parameters
    ----------
    centres : ndarray, shape (K, 3)
        Object centres, world frame, metres.
    sizes_m : ndarray, shape (K, 3)
        Box sizes (x, y, z), metres.
    eyes : ndarray, shape (K, 3)
        The eye each object is seen from, world frame, metres.

    Returns
    -------
    ndarray, shape (K, 3)
        ``centroid - centre``; zero where no face is turned towards the eye (an eye inside the box).
    """
    centres = check_array(centres, "centres", shape=(None, 3))
    k = len(centres)
    sizes = check_array(sizes_m, "sizes_m", shape=(k, 3))
    eyes = check_array(eyes, "eyes", shape=(k, 3))
    if np.any(sizes < 0):
        raise ValidationError(f"sizes_m must be >= 0, got a minimum of {float(sizes.min())!r}")
    side = 0.5 * (sizes[:, 0] + sizes[:, 1])
    ext = np.stack([side, side, sizes[:, 2]], axis=1)  # (K, 3)
    half = 0.5 * ext
    num = np.zeros((k, 3))
    den = np.zeros(k)
    for ax in range(3):
        o1, o2 = [a for a in range(3) if a != ax]
        area = ext[:, o1] * ext[:, o2]
        for sgn in (-1.0, 1.0):
            off = np.zeros((k, 3))
            off[:, ax] = sgn * half[:, ax]
            v = eyes - (centres + off)
            d2 = np.einsum("ij,ij->i", v, v)
            cos = sgn * v[:, ax] / np.sqrt(np.maximum(d2, 1e-12))
            w = np.where(cos > 0.0, area * cos / np.maximum(d2, 1e-6), 0.0)
            num += w[:, None] * off
            den += w
    return np.where(den[:, None] > 0.0, num / np.maximum(den, 1e-300)[:, None], 0.0)


def check_class_sizes(class_size_m, name: str = "class_size_m") -> dict[str, np.ndarray]:
    """A per-class box size mapping, validated: each value 3 non-negative floats (x, y, z), metres."""
    out = {}
    for k, v in class_size_m.items():
        size = check_array(v, f"{name}[{k!r}]", shape=(3,))
        if np.any(size < 0):
            raise ValidationError(f"{name}[{k!r}] must be >= 0, got {size.tolist()!r}")
        out[str(k)] = size
    return out

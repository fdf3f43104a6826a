"""Occupancy grids in the ROS ``map_server`` format, and vectorised grid ray casting.

The array convention inside :class:`OccupancyGrid` is ``occupied[iy, ix]``
with ``iy`` growing with world y (row 0 is the southern edge, at
``origin``).  The map_server image has row 0 at the *top* (northern edge), so
loading and saving flip the rows.  Cells that are unknown in a trinary map are
kept in ``unknown`` and count as blocking for ray casts and path planning.

References
----------
ROS ``map_server`` map format: ``image``, ``resolution``, ``origin``
``[x, y, yaw]``, ``negate``, ``occupied_thresh``, ``free_thresh``;
``p = (255 - value) / 255`` (``value / 255`` when negated); a cell is occupied
when ``p > occupied_thresh``, free when ``p < free_thresh``, unknown otherwise.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FormatError, ValidationError
from ..io.files import read_text, write_text_atomic
from ..validation import check_array, check_positive, describe, file_number

__all__ = ["OccupancyGrid", "load_map", "save_map"]


@dataclass(frozen=True)
class OccupancyGrid:
    """A 2-D occupancy grid of the floor plane.

    Attributes
    ----------
    occupied : ndarray of bool, shape (H, W)
        ``occupied[iy, ix]``; row ``iy`` grows with world y.
    resolution : float
        Cell size, metres.
    origin : tuple of float
        ``(x, y, yaw)`` of the lower-left corner of cell (0, 0), metres and radians
        (the map_server convention).
    unknown : ndarray of bool, shape (H, W), optional
        Cells of unknown state (trinary maps); blocking like occupied cells.
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    unknown: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied)
        if occ.ndim != 2 or occ.size == 0:
            raise ValidationError(f"occupied must be a non-empty 2-D array, got shape {occ.shape}")
        object.__setattr__(self, "occupied", occ.astype(bool))
        object.__setattr__(self, "resolution", check_positive(self.resolution, "resolution"))
        origin = tuple(float(v) for v in check_array(self.origin, "origin", shape=(3,)))
        object.__setattr__(self, "origin", origin)
        if self.unknown is not None:
            unk = np.asarray(self.unknown).astype(bool)
            if unk.shape != occ.shape:
                raise ValidationError(f"unknown must have shape {occ.shape}, got {unk.shape}")
            object.__setattr__(self, "unknown", unk)

    # Geometry -------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) in cells."""
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def blocked(self) -> np.ndarray:
        """Cells that block motion and sight: occupied or unknown."""
        return self.occupied if self.unknown is None else (self.occupied | self.unknown)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of an axis-aligned grid (yaw = 0), metres."""
        h, w = self.shape
        x0, y0, _ = self.origin
        return x0, x0 + w * self.resolution, y0, y0 + h * self.resolution

    def _to_grid_frame(self, xy: np.ndarray) -> np.ndarray:
        x0, y0, yaw = self.origin
        d = np.asarray(xy, dtype=float)[..., :2] - (x0, y0)
        if yaw != 0.0:
            c, s = math.cos(yaw), math.sin(yaw)
            d = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
        return d / self.resolution

    def world_to_cell(self, xy: Any) -> np.ndarray:
        """Integer cells ``(ix, iy)`` containing world points; shape (..., 2).  May be out of bounds."""
        return np.floor(self._to_grid_frame(xy)).astype(np.int64)

    def cell_to_world(self, cells: Any) -> np.ndarray:
        """World ``(x, y)`` of cell centres ``(ix, iy)``; shape (..., 2)."""
        c = (np.asarray(cells, dtype=float) + 0.5) * self.resolution
        x0, y0, yaw = self.origin
        if yaw != 0.0:
            cs, sn = math.cos(yaw), math.sin(yaw)
            c = np.stack([cs * c[..., 0] - sn * c[..., 1], sn * c[..., 0] + cs * c[..., 1]], axis=-1)
        return c + (x0, y0)

    def in_bounds(self, cells: Any) -> np.ndarray:
        """Boolean mask of cells ``(ix, iy)`` inside the grid."""
        c = np.asarray(cells)
        h, w = self.shape
        return (c[..., 0] >= 0) & (c[..., 0] < w) & (c[..., 1] >= 0) & (c[..., 1] < h)

    def is_blocked(self, xy: Any) -> np.ndarray:
        """Boolean mask: world points in a blocked cell or off the map."""
        cells = self.world_to_cell(xy)
        inside = self.in_bounds(cells)
        out = np.ones(cells.shape[:-1], dtype=bool)
        blocked = self.blocked
        out[inside] = blocked[cells[inside][:, 1], cells[inside][:, 0]]
        return out

    def inflate(self, radius_m: float) -> OccupancyGrid:
        """A grid whose blocked cells are grown by ``radius_m`` (a disc), e.g. a body radius."""
        from scipy import ndimage

        radius_m = check_positive(radius_m, "radius_m", allow_zero=True)
        if radius_m == 0.0:
            return self
        dist = ndimage.distance_transform_edt(~self.blocked) * self.resolution
        return OccupancyGrid(dist <= radius_m, self.resolution, self.origin)

    # Ray casting ------------------------------------------------------------
    def segments_blocked(self, start: Any, end: Any, chunk: int = 4096) -> np.ndarray:
        """For many segments at once: is each crossed by a blocked cell?

        Each segment is sampled every half cell, end points excluded (the
        cells holding the start and the end do not block, so that an object
        resting against a wall, or an eye inside an inflated margin, is not
        self-occluded).  Off-map samples block.

        Parameters
        ----------
        start, end : array_like, shape (N, 2) (or (N, 3); z is ignored)
            World coordinates, metres.
        chunk : int
            Segments processed at a time, bounding memory.

        Returns
        -------
        ndarray of bool, shape (N,)
        """
        p0 = check_array(start, "start")
        p1 = check_array(end, "end")
        if p0.ndim != 2 or p0.shape[1] < 2 or p0.shape != p1.shape:
            raise ValidationError(f"start and end must both have shape (N, 2), got {p0.shape} and {p1.shape}")
        g0 = self._to_grid_frame(p0[:, :2])
        g1 = self._to_grid_frame(p1[:, :2])
        n = len(g0)
        out = np.zeros(n, dtype=bool)
        if n == 0:
            return out
        blocked = self.blocked
        h, w = self.shape
        lengths = np.linalg.norm(g1 - g0, axis=1)
        c_start = np.floor(g0).astype(np.int64)
        c_end = np.floor(g1).astype(np.int64)
        for lo in range(0, n, chunk):
            hi = min(n, lo + chunk)
            n_steps = int(np.ceil(2.0 * lengths[lo:hi].max())) + 1
            if n_steps <= 1:
                continue
            s = (np.arange(1, n_steps) / n_steps)[None, :, None]
            pts = g0[lo:hi, None, :] + s * (g1[lo:hi] - g0[lo:hi])[:, None, :]
            cells = np.floor(pts).astype(np.int64)
            skip = np.all(cells == c_start[lo:hi, None, :], axis=2) | np.all(cells == c_end[lo:hi, None, :], axis=2)
            inside = (cells[..., 0] >= 0) & (cells[..., 0] < w) & (cells[..., 1] >= 0) & (cells[..., 1] < h)
            ix = np.clip(cells[..., 0], 0, w - 1)
            iy = np.clip(cells[..., 1], 0, h - 1)
            hit = np.where(inside, blocked[iy, ix], True) & ~skip
            out[lo:hi] = hit.any(axis=1)
        return out

    # I/O --------------------------------------------------------------------
    def to_image(self) -> np.ndarray:
        """The map_server image (row 0 north): 0 occupied, 254 free, 205 unknown; uint8."""
        img = np.full(self.shape, 254, dtype=np.uint8)
        if self.unknown is not None:
            img[self.unknown] = 205
        img[self.occupied] = 0
        return img[::-1].copy()


def _write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename (all or nothing)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_map(grid: OccupancyGrid, yaml_path: str | Path, image_format: str = "pgm") -> Path:
    """Write ``grid`` as a map_server YAML file and an image beside it (PGM or PNG).

    Both files are written atomically (a temporary file and a rename), the image first, so a reader
    never sees a half-written file.  Returns the YAML path.
    """
    import cv2
    import yaml

    if image_format not in ("pgm", "png"):
        raise ValidationError(f"image_format must be 'pgm' or 'png', got {image_format!r}")
    yaml_path = Path(yaml_path)
    image_path = yaml_path.with_suffix("." + image_format)
    ok, buf = cv2.imencode("." + image_format, grid.to_image())
    if not ok:
        raise FormatError(f"could not encode the map image {image_path}")
    _write_bytes_atomic(image_path, buf.tobytes())
    meta = {
        "image": image_path.name,
        "mode": "trinary",
        "resolution": float(grid.resolution),
        "origin": [float(v) for v in grid.origin],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    write_text_atomic(yaml_path, yaml.safe_dump(meta, sort_keys=False))
    return yaml_path


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _yaml_number(meta: dict, key: str, where: str, default: float | None = None) -> float:
    """``meta[key]`` as a finite float: a YAML number, not a bool or a string."""
    return file_number(meta.get(key, default), f"{where}: field {key!r}")


def load_map(yaml_path: str | Path, allow_outside_image: bool = False) -> OccupancyGrid:
    """Read a map_server map (YAML + PGM/PNG), honouring ``negate``, the thresholds and ``origin``.

    Parameters
    ----------
    yaml_path : str or Path
        The map's YAML file.
    allow_outside_image : bool
        Accept an ``image`` that lies outside the YAML's folder (after resolving symlinks and ``..``).
        By default such a map is refused, so that a map file cannot make the reader open an
        arbitrary file elsewhere.

    Raises
    ------
    FormatError
        A one-line message naming the file and the field: the YAML is missing, a folder, not UTF-8
        text, not YAML, not a mapping, lacks a field or has a field of the wrong type or value; the
        image is missing, outside the folder (unless allowed), or not an image OpenCV can decode.
    """
    import yaml

    yaml_path = Path(yaml_path)
    text = read_text(yaml_path, "map YAML")
    where = f"map YAML {yaml_path}"
    try:
        meta = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise FormatError(f"{where} is not valid YAML: {_one_line(exc)}") from None
    except RecursionError:
        raise FormatError(f"{where} is nested too deeply to be a map YAML") from None
    except (ValueError, TypeError, OverflowError) as exc:  # e.g. a date 2001-13-45, an over-long integer
        raise FormatError(f"{where} holds a value YAML cannot build: {_one_line(exc)}") from None
    if not isinstance(meta, dict):
        raise FormatError(f"{where} must hold a mapping, got {type(meta).__name__}")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise FormatError(f"{where} is missing the field {key!r}")
    resolution = _yaml_number(meta, "resolution", where)
    if not resolution > 0:
        raise FormatError(f"{where}: field 'resolution' must be > 0, got {describe(meta['resolution'])}")
    origin_raw = meta["origin"]
    if not isinstance(origin_raw, list) or len(origin_raw) != 3:
        raise FormatError(f"{where}: field 'origin' must be [x, y, yaw], got {describe(origin_raw)}")
    origin = tuple(_yaml_number({"origin": v}, "origin", where) for v in origin_raw)
    negate = meta.get("negate", 0)
    if negate not in (0, 1) or not isinstance(negate, int):
        raise FormatError(f"{where}: field 'negate' must be 0 or 1, got {describe(negate)}")
    occ_t = _yaml_number(meta, "occupied_thresh", where, 0.65)
    free_t = _yaml_number(meta, "free_thresh", where, 0.196)
    if not 0.0 <= free_t < occ_t <= 1.0:
        raise FormatError(f"{where}: fields 'free_thresh' ({free_t}) and 'occupied_thresh' ({occ_t}) must satisfy "
                          "0 <= free < occupied <= 1")
    mode = meta.get("mode", "trinary")
    if not isinstance(mode, str) or mode not in ("trinary", "scale", "raw"):
        raise FormatError(f"{where}: field 'mode' must be trinary, scale or raw, got {describe(mode)}")
    image = meta["image"]
    if not isinstance(image, str) or not image or "\0" in image:
        raise FormatError(f"{where}: field 'image' must be a file name, got {describe(image)}")
    image_path = yaml_path.parent / image  # an absolute image replaces the folder
    try:
        resolved = image_path.resolve()
        folder = yaml_path.parent.resolve()
    except (OSError, RuntimeError, ValueError) as exc:  # a symlink loop, ...
        raise FormatError(f"{where}: field 'image' ({image_path}) cannot be resolved: {_one_line(exc)}") from None
    if not allow_outside_image and not resolved.is_relative_to(folder):
        raise FormatError(f"{where}: field 'image' ({image_path}) lies outside the map's folder {folder}; "
                          "pass allow_outside_image=True to read it")
    img = _read_image(image_path, f"map image {image_path} (field 'image' of {yaml_path})")
    if img.ndim == 3:
        # map_server averages the colour channels (alpha ignored)
        img = img[..., :3].mean(axis=2)
    value = img.astype(float)
    if img.dtype == np.uint16:
        value = value / 257.0
    p = value / 255.0 if negate else (255.0 - value) / 255.0
    occupied = p > occ_t
    unknown = ~occupied & ~(p < free_t)
    if mode == "raw":
        occupied = value >= 100
        unknown = value == 255
    try:
        return OccupancyGrid(occupied[::-1].copy(), resolution, origin, unknown[::-1].copy() if unknown.any() else None)
    except ValueError as exc:
        raise FormatError(f"{where}: {_one_line(exc)}") from exc


def _read_image(path: Path, what: str) -> np.ndarray:
    """Decode the image at ``path`` (any depth, channels kept); anything unreadable is a :class:`FormatError`."""
    import cv2

    try:
        if path.is_dir():
            raise FormatError(f"cannot read {what}: it is a directory")
        if not path.is_file():
            raise FormatError(f"cannot read {what}: no such file")
        data = path.read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read {what}: {exc.strerror or _one_line(exc)}") from None
    if not data:
        raise FormatError(f"cannot read {what}: the file is empty")
    try:
        img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise FormatError(f"cannot read {what}: OpenCV cannot decode it ({_one_line(exc)[:200]})") from None
    if img is None or img.size == 0 or img.ndim not in (2, 3):
        raise FormatError(f"cannot read {what}: not an image OpenCV can decode")
    if not (np.issubdtype(img.dtype, np.integer) or np.issubdtype(img.dtype, np.floating)):
        raise FormatError(f"cannot read {what}: unsupported pixel type {img.dtype}")
    return img

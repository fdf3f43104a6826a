"""Households as data: rooms, walls, doorways, furniture with surfaces, placement rules, object counts.

A household is a JSON file of the schema documented in ``tmm_prob/sim/SCHEMA.md``
(``"schema": "tmm_prob.household"``, ``"schema_version": 1``).  The built-in
layouts live in ``tmm_prob/sim/households/*.json`` and are loaded by name
(:func:`builtin_households` lists them); any other argument to
:func:`load_household` is read as a path.  A malformed or inconsistent file
raises :class:`~tmm_prob.errors.FormatError` whose message names the field:
overlapping walls, an unknown object class, a surface outside the house, a
doorway blocked by a wall, a room the entrance cannot reach, ...
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FormatError, InputTypeError
from ..io.files import read_json
from ..validation import describe, file_number
from ..world.occupancy import OccupancyGrid
from .mesh import Mesh, box_mesh, concatenate_meshes

__all__ = [
    "HOUSEHOLD_SCHEMA_VERSION",
    "Room",
    "Wall",
    "Doorway",
    "Surface",
    "Furniture",
    "ObjectSpec",
    "Household",
    "load_household",
    "builtin_households",
    "object_classes",
    "object_models",
]

logger = logging.getLogger(__name__)

#: Version of the household JSON schema this module reads.
HOUSEHOLD_SCHEMA_VERSION = 1

#: Furniture shapes and the kinds that default to each.
SHAPES = ("box", "table", "shelf", "sofa", "floor")
_DEFAULT_SHAPE = {"table": "table", "desk": "table", "shelf": "shelf", "sofa": "sofa", "floor": "floor"}

#: Colours of the fixed geometry, 0-255.
WALL_RGB = (215, 210, 200)
FLOOR_RGB = (150, 120, 90)
CEILING_RGB = (240, 240, 240)
_FURNITURE_RGB = {
    "counter": (170, 170, 175), "sink": (200, 205, 210), "table": (140, 95, 55), "desk": (120, 85, 60),
    "shelf": (160, 120, 80), "sofa": (70, 90, 130), "bed": (190, 180, 210), "cabinet": (130, 100, 70),
    "nightstand": (150, 110, 70), "washbasin": (230, 235, 240), "floor": (150, 120, 90),
}
_BOARD_M = 0.025  # shelf board / table top thickness
_LEG_M = 0.05  # table leg cross-section
_SOFA_BACK_M = 0.22  # sofa back depth
_SOFA_SEAT_M = 0.45  # sofa seat height


# Class data --------------------------------------------------------------
def _class_data() -> dict[str, Any]:
    text = resources.files("tmm_prob").joinpath("data/object_classes.json").read_text()
    return json.loads(text)


def object_classes() -> list[str]:
    """The project's object class names (copied from shared/data/activities.json), in order."""
    return list(_class_data()["classes"])


def object_models() -> dict[str, dict[str, list[float]]]:
    """Per-class simulator model: ``{"size_m": [x, y, z], "rgb": [r, g, b]}``."""
    return dict(_class_data()["sim_models"])


# Parsed structures -------------------------------------------------------
@dataclass(frozen=True)
class Room:
    """An axis-aligned room: ``rect = (xmin, ymin, xmax, ymax)``, metres."""

    name: str
    kind: str
    rect: tuple[float, float, float, float]

    def contains(self, xy: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        """Boolean mask of points (N, 2) inside the room (grown by ``tol`` metres)."""
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        x0, y0, x1, y1 = self.rect
        return (p[:, 0] >= x0 - tol) & (p[:, 0] <= x1 + tol) & (p[:, 1] >= y0 - tol) & (p[:, 1] <= y1 + tol)

    @property
    def center(self) -> np.ndarray:
        x0, y0, x1, y1 = self.rect
        return np.array([(x0 + x1) / 2, (y0 + y1) / 2])


@dataclass(frozen=True)
class Wall:
    """A straight wall: centreline from ``start`` to ``end`` (x, y), ``thickness_m`` wide, ``height_m`` high."""

    start: tuple[float, float]
    end: tuple[float, float]
    thickness_m: float
    height_m: float

    @property
    def length(self) -> float:
        return float(math.dist(self.start, self.end))


@dataclass(frozen=True)
class Doorway:
    """A gap joining two rooms, centred at ``center`` (x, y), ``width_m`` wide."""

    rooms: tuple[str, str]
    center: tuple[float, float]
    width_m: float


@dataclass(frozen=True)
class Surface:
    """A horizontal rectangle objects can rest on.

    Attributes
    ----------
    id : str
        ``furniture_id`` or ``furniture_id/shelf<k>``.
    furniture : str
    kind : str
        The furniture kind (the key of the placement rules).
    room : str
    center : ndarray, shape (2,)
    half_extents : ndarray, shape (2,)
        Half size along the furniture's local x and y, metres.
    yaw : float
        Radians.
    height_m : float
        Height of the top of the surface above the floor.
    clearance_m : float
        Free height above the surface (to the next shelf board), metres; inf if open.
    allowed : frozenset of str
        Object classes that may rest here.
    """

    id: str
    furniture: str
    kind: str
    room: str
    center: np.ndarray
    half_extents: np.ndarray
    yaw: float
    height_m: float
    clearance_m: float
    allowed: frozenset[str]

    def to_world(self, local_xy: np.ndarray) -> np.ndarray:
        """Surface-local (N, 2) points (centred, furniture axes) to world (N, 2)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        p = np.asarray(local_xy, dtype=float).reshape(-1, 2)
        return np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]], axis=1) + self.center

    def to_local(self, world_xy: np.ndarray) -> np.ndarray:
        """World (N, 2) points to surface-local coordinates."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = np.asarray(world_xy, dtype=float).reshape(-1, 2) - self.center
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    def corners(self) -> np.ndarray:
        """World (4, 2) corners."""
        hx, hy = self.half_extents
        return self.to_world(np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]))


@dataclass(frozen=True)
class Furniture:
    """One piece of furniture (see SCHEMA.md for the fields)."""

    id: str
    kind: str
    shape: str
    room: str
    center: tuple[float, float]
    size_m: tuple[float, float, float]
    yaw: float
    shelf_heights_m: tuple[float, ...]
    allowed: frozenset[str]
    is_obstacle: bool = True

    def footprint(self) -> np.ndarray:
        """World (4, 2) corners of the footprint."""
        hx, hy = self.size_m[0] / 2, self.size_m[1] / 2
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.center)

    def surfaces(self) -> list[Surface]:
        """The surfaces of this piece: the top (shelf boards too for a shelf, the seat for a sofa)."""
        sx, sy, h = self.size_m
        center = np.asarray(self.center, dtype=float)
        common = dict(furniture=self.id, kind=self.kind, room=self.room, yaw=self.yaw, allowed=self.allowed)
        if self.shape == "sofa":
            # seat in front of the back (the back is on the local -y side)
            depth = sy - _SOFA_BACK_M
            off = np.array([0.0, _SOFA_BACK_M / 2])
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            seat_c = center + np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
            return [Surface(self.id, center=seat_c, half_extents=np.array([sx / 2, depth / 2]),
                            height_m=min(_SOFA_SEAT_M, h), clearance_m=math.inf, **common)]
        half = np.array([sx / 2, sy / 2])
        if self.shape == "shelf":
            heights = sorted(self.shelf_heights_m) + [h]
            out = []
            for k, z in enumerate(heights):
                clearance = heights[k + 1] - _BOARD_M - z if k + 1 < len(heights) else math.inf
                sid = self.id if k == len(heights) - 1 else f"{self.id}/shelf{k}"
                out.append(Surface(sid, center=center, half_extents=half - 0.02, height_m=z, clearance_m=clearance,
                                   **common))
            return out
        return [Surface(self.id, center=center, half_extents=half, height_m=0.0 if self.shape == "floor" else h,
                        clearance_m=math.inf, **common)]

    def mesh(self) -> Mesh:
        """Box geometry of this piece (empty for a floor area)."""
        sx, sy, h = self.size_m
        rgb = _FURNITURE_RGB.get(self.kind, (140, 120, 100))
        cx, cy = self.center
        yaw = self.yaw
        c, s = math.cos(yaw), math.sin(yaw)

        def at(lx: float, ly: float) -> tuple[float, float]:
            return cx + c * lx - s * ly, cy + s * lx + c * ly

        if self.shape == "floor":
            return Mesh.empty()
        if self.shape == "box":
            return box_mesh((cx, cy, h / 2), (sx, sy, h), yaw, 0, rgb)
        parts = []
        if self.shape == "table":
            parts.append(box_mesh((cx, cy, h - _BOARD_M / 2), (sx, sy, _BOARD_M), yaw, 0, rgb))
            for lx in (-sx / 2 + _LEG_M, sx / 2 - _LEG_M):
                for ly in (-sy / 2 + _LEG_M, sy / 2 - _LEG_M):
                    parts.append(box_mesh((*at(lx, ly), (h - _BOARD_M) / 2), (_LEG_M, _LEG_M, h - _BOARD_M), yaw, 0, rgb))
        elif self.shape == "shelf":
            for z in list(self.shelf_heights_m) + [h]:
                parts.append(box_mesh((cx, cy, z - _BOARD_M / 2), (sx, sy, _BOARD_M), yaw, 0, rgb))
            # side panels close the ends of the long axis; the long faces stay open
            if sx >= sy:
                for lx in (-sx / 2 + _BOARD_M / 2, sx / 2 - _BOARD_M / 2):
                    parts.append(box_mesh((*at(lx, 0.0), h / 2), (_BOARD_M, sy, h), yaw, 0, rgb))
            else:
                for ly in (-sy / 2 + _BOARD_M / 2, sy / 2 - _BOARD_M / 2):
                    parts.append(box_mesh((*at(0.0, ly), h / 2), (sx, _BOARD_M, h), yaw, 0, rgb))
        elif self.shape == "sofa":
            seat = min(_SOFA_SEAT_M, h)
            parts.append(box_mesh((*at(0.0, _SOFA_BACK_M / 2), seat / 2), (sx, sy - _SOFA_BACK_M, seat), yaw, 0, rgb))
            parts.append(box_mesh((*at(0.0, -sy / 2 + _SOFA_BACK_M / 2), h / 2), (sx, _SOFA_BACK_M, h), yaw, 0,
                                  tuple(0.8 * np.asarray(rgb))))
        return concatenate_meshes(parts)


@dataclass(frozen=True)
class ObjectSpec:
    """How many objects of a class the household holds and where they belong when tidy (furniture ids)."""

    cls: str
    count: int
    home: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class Household:
    """A parsed, validated household (build it with :func:`load_household`).

    Attributes
    ----------
    name : str
    rooms, walls, doorways, furniture, objects : tuples of the parsed records
    placement_rules : dict of str -> frozenset of str
        Furniture kind -> classes that may rest on it.
    entrance : ndarray, shape (2,)
        Where agents enter (a free point), metres.
    wall_height_m : float
    data : dict
        The JSON document it was read from (embedded in saved episodes).
    source : str
        The built-in name or the path it was read from.
    """

    name: str
    rooms: tuple[Room, ...]
    walls: tuple[Wall, ...]
    doorways: tuple[Doorway, ...]
    furniture: tuple[Furniture, ...]
    objects: tuple[ObjectSpec, ...]
    placement_rules: dict[str, frozenset[str]]
    entrance: np.ndarray
    wall_height_m: float
    data: dict = field(repr=False)
    source: str = ""

    # Derived --------------------------------------------------------------
    @cached_property
    def surfaces(self) -> tuple[Surface, ...]:
        """Every surface of every piece of furniture, in file order."""
        return tuple(s for f in self.furniture for s in f.surfaces())

    @cached_property
    def surface_by_id(self) -> dict[str, Surface]:
        return {s.id: s for s in self.surfaces}

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the rooms, metres."""
        r = np.array([room.rect for room in self.rooms])
        return float(r[:, 0].min()), float(r[:, 1].min()), float(r[:, 2].max()), float(r[:, 3].max())

    @property
    def n_objects(self) -> int:
        return sum(o.count for o in self.objects)

    def room_of(self, xy: np.ndarray) -> str | None:
        """Name of the room containing the point (x, y), or None."""
        for room in self.rooms:
            if room.contains(np.asarray(xy)[:2])[0]:
                return room.name
        return None

    def occupancy_grid(self, resolution: float = 0.05, furniture: bool = True, margin_m: float = 0.5,
                       min_height_m: float = 0.0) -> OccupancyGrid:
        """The floor plan as an :class:`OccupancyGrid` (map_server conventions).

        Parameters
        ----------
        resolution : float
            Cell size, metres.
        furniture : bool
            Mark furniture footprints (and floor areas) as obstacles too — the grid for walking.
            With ``False`` only walls are occupied.
        margin_m : float
            Free border around the house bounds.
        min_height_m : float
            Only furniture at least this tall is marked: ``min_height_m=1.5`` gives the grid that
            blocks *sight* at eye level (walls, shelves, tall cabinets), while low furniture blocks walking only.
        """
        from ..validation import check_positive

        resolution = check_positive(resolution, "resolution")
        x0, y0, x1, y1 = self.bounds
        ox, oy = x0 - margin_m, y0 - margin_m
        w = int(math.ceil((x1 - x0 + 2 * margin_m) / resolution))
        h = int(math.ceil((y1 - y0 + 2 * margin_m) / resolution))
        centres_x = ox + (np.arange(w) + 0.5) * resolution
        centres_y = oy + (np.arange(h) + 0.5) * resolution
        X, Y = np.meshgrid(centres_x, centres_y)
        occ = np.zeros((h, w), dtype=bool)
        for wall in self.walls:
            occ |= _near_segment(X, Y, wall.start, wall.end, wall.thickness_m / 2 + 1e-9)
        if furniture:
            for f in self.furniture:
                if f.size_m[2] >= min_height_m:
                    occ |= _in_polygon(X, Y, f.footprint())
        # outside every room and not a wall: outside the house, blocked for walking
        inside = np.zeros_like(occ)
        for room in self.rooms:
            rx0, ry0, rx1, ry1 = room.rect
            inside |= (X >= rx0) & (X <= rx1) & (Y >= ry0) & (Y <= ry1)
        occ |= ~inside & ~_outside_band(X, Y, self.bounds, margin_m)
        return OccupancyGrid(occ, resolution, (ox, oy, 0.0))

    @cached_property
    def walk_grid(self) -> OccupancyGrid:
        """The 5 cm walking grid (walls and furniture) inflated by a 0.25 m body radius (cached)."""
        return self.occupancy_grid(0.05).inflate(0.25)

    def static_mesh(self) -> Mesh:
        """Floor, ceiling, walls and furniture (no objects), instance 0 everywhere."""
        x0, y0, x1, y1 = self.bounds
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        sx, sy = x1 - x0 + 0.4, y1 - y0 + 0.4
        parts = [
            box_mesh((cx, cy, -0.05), (sx, sy, 0.1), 0.0, 0, FLOOR_RGB),
            box_mesh((cx, cy, self.wall_height_m + 0.05), (sx, sy, 0.1), 0.0, 0, CEILING_RGB),
        ]
        for wall in self.walls:
            (ax, ay), (bx, by) = wall.start, wall.end
            yaw = math.atan2(by - ay, bx - ax)
            parts.append(box_mesh(((ax + bx) / 2, (ay + by) / 2, wall.height_m / 2),
                                  (wall.length + wall.thickness_m, wall.thickness_m, wall.height_m), yaw, 0, WALL_RGB))
        parts.extend(f.mesh() for f in self.furniture)
        return concatenate_meshes(parts)

    @cached_property
    def viewpoints(self) -> dict[str, np.ndarray]:
        """Per furniture id, a free standing point in front of it (x, y) from which a person looks at it."""
        grid = self.walk_grid
        out: dict[str, np.ndarray] = {}
        for f in self.furniture:
            room = next(r for r in self.rooms if r.name == f.room)
            c = np.asarray(f.center)
            hx, hy = f.size_m[0] / 2, f.size_m[1] / 2
            cs, sn = math.cos(f.yaw), math.sin(f.yaw)
            cands = []
            for lx, ly, d in ((0, -1, hy), (0, 1, hy), (-1, 0, hx), (1, 0, hx)):
                for gap in (0.45, 0.6, 0.8):
                    off = np.array([lx * (d + gap), ly * (d + gap)])
                    cands.append(c + np.array([cs * off[0] - sn * off[1], sn * off[0] + cs * off[1]]))
            cands = np.array(cands)
            ok = ~grid.is_blocked(cands) & room.contains(cands, tol=-0.1)
            if not ok.any():
                continue
            good = cands[ok]
            out[f.id] = good[np.argmin(np.linalg.norm(good - room.center, axis=1))]
        return out


    def stop_points(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Where a person stops to look at a piece of furniture, and what they look at.

        Returns
        -------
        ids : list of str
            Furniture ids (those with a free standing point, :attr:`viewpoints`).
        xy : ndarray, shape (P, 2)
            The standing points, metres.
        look_at : ndarray, shape (P, 3)
            The furniture's centre at the mean height of its surfaces, metres.
        """
        vp = self.viewpoints
        ids = [f.id for f in self.furniture if f.id in vp]
        by_id = {f.id: f for f in self.furniture}
        look = []
        for fid in ids:
            f = by_id[fid]
            heights = [s.height_m for s in f.surfaces()] or [f.size_m[2]]
            look.append([f.center[0], f.center[1], float(np.mean(heights))])
        return ids, np.array([vp[i] for i in ids]).reshape(-1, 2), np.array(look, dtype=float).reshape(-1, 3)


def _near_segment(X: np.ndarray, Y: np.ndarray, a: tuple, b: tuple, radius: float) -> np.ndarray:
    """Cells whose centre lies within the wall box of segment a-b (square ends extended by ``radius``)."""
    ax, ay = a
    bx, by = b
    L = math.hypot(bx - ax, by - ay)
    ux, uy = (bx - ax) / L, (by - ay) / L
    dx, dy = X - ax, Y - ay
    along = dx * ux + dy * uy
    across = -dx * uy + dy * ux
    return (along >= -radius) & (along <= L + radius) & (np.abs(across) <= radius)


def _in_polygon(X: np.ndarray, Y: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Cells inside a convex polygon (counter-clockwise or clockwise corners)."""
    inside_pos = np.ones_like(X, dtype=bool)
    inside_neg = np.ones_like(X, dtype=bool)
    n = len(poly)
    for k in range(n):
        (ax, ay), (bx, by) = poly[k], poly[(k + 1) % n]
        cross = (bx - ax) * (Y - ay) - (by - ay) * (X - ax)
        inside_pos &= cross >= 0
        inside_neg &= cross <= 0
    return inside_pos | inside_neg


def _outside_band(X: np.ndarray, Y: np.ndarray, bounds: tuple, margin: float) -> np.ndarray:
    """The free border ring outside the house bounds (kept free so the map looks like a real one)."""
    x0, y0, x1, y1 = bounds
    return (X < x0 - 0.06) | (X > x1 + 0.06) | (Y < y0 - 0.06) | (Y > y1 + 0.06)


# Loading ---------------------------------------------------------------
def builtin_households() -> list[str]:
    """Names of the built-in layouts (``"default"`` first)."""
    names = sorted(
        p.name[: -len(".json")]
        for p in resources.files("tmm_prob.sim").joinpath("households").iterdir()
        if p.name.endswith(".json")
    )
    return sorted(names, key=lambda n: (n != "default", n))


def load_household(name_or_path: str | Path | Household) -> Household:
    """Load a built-in household by name or a user's household JSON by path.

    Parameters
    ----------
    name_or_path : str or Path or Household
        A built-in name (:func:`builtin_households`), or a path to a JSON file
        of the documented schema.  A :class:`Household` is returned unchanged.

    Raises
    ------
    FormatError
        Unknown name and no such file, a folder, a binary file, unreadable or too deeply nested JSON, or an
        invalid household (a one-line message naming the file and the field: overlapping walls, unknown
        class, surface outside the house, ...).
    """
    if isinstance(name_or_path, Household):
        return name_or_path
    if not isinstance(name_or_path, (str, Path)):
        raise InputTypeError(f"household must be a name or a path, got {type(name_or_path).__name__}")
    source = str(name_or_path)
    if isinstance(name_or_path, str) and name_or_path in builtin_households():
        data = json.loads(resources.files("tmm_prob.sim").joinpath(f"households/{name_or_path}.json").read_text())
        return parse_household(data, source=source)
    path = Path(name_or_path)
    if not path.exists() and not path.is_symlink():
        raise FormatError(
            f"unknown household {source!r}: not a built-in ({', '.join(builtin_households())}) and no such file"
        )
    data = read_json(path, "household file")
    return parse_household(data, source=source)


#: Largest coordinate (absolute value) a household may use, metres.
MAX_COORD_M = 1000.0
#: Largest extent of a household's rooms along x or y, metres (the walking grid is rasterised at 5 cm).
MAX_HOUSE_SIZE_M = 100.0


def _num(value: Any, where: str, lo: float | None = None, hi: float | None = None) -> float:
    """``value`` as a finite float (a JSON number, not a bool or a string), optionally within ``[lo, hi]``."""
    return file_number(value, where, lo, hi)


def _point(value: Any, where: str, n: int = 2, limit: float = MAX_COORD_M) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        raise FormatError(f"{where} must be a list of {n} numbers, got {describe(value)}")
    return tuple(_num(v, f"{where}[{k}]", -limit, limit) for k, v in enumerate(value))


_TYPE_NAMES = {str: "a string", list: "a list", dict: "a JSON object"}


def _get(d: Any, key: str, where: str, kind: type = object) -> Any:
    """``d[key]`` of a JSON object ``d`` found at ``where`` ("" at the top level), of JSON type ``kind``."""
    if not isinstance(d, dict):
        raise FormatError(f"{where or 'the document'} must be a JSON object, got {type(d).__name__}")
    name = f"{where}.{key}" if where else key
    if key not in d:
        raise FormatError(f"field {name!r} is missing")
    value = d[key]
    if kind is not object and not isinstance(value, kind):
        raise FormatError(f"field {name!r} must be {_TYPE_NAMES.get(kind, kind.__name__)}, got {type(value).__name__}")
    return value


def _opt(d: dict, key: str, where: str, kind: type, default: Any) -> Any:
    """``d.get(key, default)`` of JSON type ``kind`` (an optional field)."""
    return _get(d, key, where, kind) if key in d else default


def parse_household(data: Any, source: str = "<dict>") -> Household:
    """Validate a household document (the parsed JSON) and build the :class:`Household`.

    Raises
    ------
    FormatError
        A one-line message ``household '<source>': <what is wrong, naming the field>``
        (see :func:`load_household`).
    """
    try:
        return _parse_household(data, source)
    except FormatError as exc:
        raise FormatError(f"household {str(source)!r}: {exc}") from exc


def _parse_household(data: Any, source: str) -> Household:
    if not isinstance(data, dict):
        raise FormatError(f"the document must be a JSON object, got {type(data).__name__}")
    if data.get("schema") != "tmm_prob.household":
        raise FormatError(f"field 'schema' must be 'tmm_prob.household', got {describe(data.get('schema'))}")
    version = data.get("schema_version")
    if isinstance(version, bool) or version != HOUSEHOLD_SCHEMA_VERSION:
        raise FormatError(f"field 'schema_version' must be {HOUSEHOLD_SCHEMA_VERSION}, got {describe(version)}")
    known = set(object_classes())
    name = _get(data, "name", "", str)
    _opt(data, "description", "", str, "")
    height = _num(data.get("wall_height_m", 2.5), "wall_height_m")
    if not 2.0 <= height <= 3.5:
        raise FormatError(f"wall_height_m must be in [2.0, 3.5], got {height}")
    thickness = _num(data.get("wall_thickness_m", 0.1), "wall_thickness_m")
    if not 0.02 <= thickness <= 0.5:
        raise FormatError(f"wall_thickness_m must be in [0.02, 0.5], got {thickness}")

    rooms: list[Room] = []
    for k, r in enumerate(_get(data, "rooms", "", list)):
        w = f"rooms[{k}]"
        rname = _get(r, "name", w, str)
        rect = _point(_get(r, "rect", w), f"{w}.rect", 4)
        if not (rect[0] < rect[2] and rect[1] < rect[3]):
            raise FormatError(f"{w}.rect must be [xmin, ymin, xmax, ymax] with min < max, got {list(rect)}")
        rooms.append(Room(rname, _opt(r, "kind", w, str, rname), rect))
    if not rooms:
        raise FormatError("field 'rooms' is empty")
    room_names = [r.name for r in rooms]
    if len(set(room_names)) != len(room_names):
        raise FormatError(f"room names must be unique, got {describe(room_names, 200)}")
    r = np.array([room.rect for room in rooms])
    size = max(r[:, 2].max() - r[:, 0].min(), r[:, 3].max() - r[:, 1].min())
    if size > MAX_HOUSE_SIZE_M:
        raise FormatError(f"field 'rooms': the house spans {size:.1f} m, more than the {MAX_HOUSE_SIZE_M:.0f} m "
                          "a household may span")

    walls: list[Wall] = []
    for k, wd in enumerate(_get(data, "walls", "", list)):
        w = f"walls[{k}]"
        a = _point(_get(wd, "start", w), f"{w}.start")
        b = _point(_get(wd, "end", w), f"{w}.end")
        t = _num(wd.get("thickness_m", thickness), f"{w}.thickness_m", 0.02, 0.5)
        wall = Wall(a, b, t, height)
        if wall.length < 1e-6:
            raise FormatError(f"{w} has zero length (start == end == {list(a)})")
        walls.append(wall)
    _check_wall_overlaps(walls)

    rules_raw = _get(data, "placement_rules", "", dict)
    rules: dict[str, frozenset[str]] = {}
    for kind, classes in rules_raw.items():
        rules[kind] = frozenset(_check_classes(classes, f"placement_rules.{kind}", known))

    furniture: list[Furniture] = []
    ids: set[str] = set()
    for k, fd in enumerate(_get(data, "furniture", "", list)):
        w = f"furniture[{k}]"
        fid = _get(fd, "id", w, str)
        w = f"furniture {describe(fid)}"
        if fid in ids:
            raise FormatError(f"{w}: duplicate furniture id")
        ids.add(fid)
        kind = _get(fd, "kind", w, str)
        if kind not in rules:
            raise FormatError(f"{w}: kind {describe(kind)} has no entry in placement_rules "
                              f"({describe(sorted(rules), 200)})")
        shape = fd.get("shape", _DEFAULT_SHAPE.get(kind, "box"))
        if not isinstance(shape, str) or shape not in SHAPES:
            raise FormatError(f"{w}: shape must be one of {SHAPES}, got {describe(shape)}")
        room = _get(fd, "room", w, str)
        if room not in room_names:
            raise FormatError(f"{w}: unknown room {describe(room)} (rooms: {describe(room_names, 200)})")
        center = _point(_get(fd, "center", w), f"{w}.center")
        size = _point(_get(fd, "size_m", w), f"{w}.size_m", 3)
        if min(size[:2]) <= 0 or size[2] < 0:
            raise FormatError(f"{w}.size_m must be positive, got {list(size)}")
        if size[2] >= height:
            raise FormatError(f"{w}.size_m height {size[2]} reaches the ceiling ({height} m)")
        shelves = tuple(_num(v, f"{w}.shelf_heights_m[{j}]")
                        for j, v in enumerate(_opt(fd, "shelf_heights_m", w, list, [])))
        if any(not 0.0 < z < size[2] for z in shelves):
            raise FormatError(f"{w}.shelf_heights_m must lie strictly between 0 and the height {size[2]}, "
                              f"got {list(shelves)}")
        allowed = rules[kind]
        if "allowed_classes" in fd:
            allowed = frozenset(_check_classes(fd["allowed_classes"], f"{w}.allowed_classes", known))
        yaw = math.radians(_num(fd.get("yaw_deg", 0.0), f"{w}.yaw_deg"))
        f = Furniture(fid, kind, shape, room, center, size, yaw, shelves, allowed)
        _check_inside(f, rooms, room, w)
        furniture.append(f)

    objects: list[ObjectSpec] = []
    fur_by_id = {f.id: f for f in furniture}
    seen_cls: set[str] = set()
    for k, od in enumerate(_get(data, "objects", "", list)):
        w = f"objects[{k}]"
        cls = _get(od, "cls", w, str)
        if cls not in known:
            raise FormatError(f"{w}: unknown object class {describe(cls)} (not in the project's class list)")
        if cls in seen_cls:
            raise FormatError(f"{w}: class {cls!r} listed twice")
        seen_cls.add(cls)
        count = od.get("count", 1)
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 50:
            raise FormatError(f"{w}.count must be an integer in [1, 50], got {describe(count)}")
        home = od.get("home")
        if home is None:
            home = [f.id for f in furniture if cls in f.allowed]
        if not isinstance(home, list) or not home:
            raise FormatError(f"{w}.home must be a non-empty list of furniture ids, got {describe(home)}")
        for h in home:
            if not isinstance(h, str) or h not in fur_by_id:
                raise FormatError(f"{w}.home: unknown furniture {describe(h)}")
            if cls not in fur_by_id[h].allowed:
                raise FormatError(f"{w}.home: class {cls!r} may not rest on {h!r} (kind {fur_by_id[h].kind!r})")
        if not any(cls in f.allowed for f in furniture if f.id not in home):
            logger.debug("class %s has no surface outside its home", cls)
        objects.append(ObjectSpec(cls, count, tuple(home)))

    doorways: list[Doorway] = []
    for k, dd in enumerate(_opt(data, "doorways", "", list, [])):
        w = f"doorways[{k}]"
        pair = _get(dd, "rooms", w, list)
        if len(pair) != 2 or any(not isinstance(r, str) or r not in room_names for r in pair):
            raise FormatError(f"{w}.rooms must name two known rooms, got {describe(pair)}")
        doorways.append(Doorway((pair[0], pair[1]), _point(_get(dd, "center", w), f"{w}.center"),
                                _num(dd.get("width_m", 0.9), f"{w}.width_m", 0.0, MAX_HOUSE_SIZE_M)))

    entrance = np.asarray(_point(_get(data, "entrance", ""), "entrance"), dtype=float)
    hh = Household(name, tuple(rooms), tuple(walls), tuple(doorways), tuple(furniture), tuple(objects), rules,
                   entrance, height, data, source)
    _check_connectivity(hh)
    return hh


def _check_classes(classes: Any, where: str, known: set[str]) -> list[str]:
    if not isinstance(classes, list):
        raise FormatError(f"{where} must be a list of class names, got {describe(classes)}")
    for c in classes:
        if not isinstance(c, str) or c not in known:
            raise FormatError(f"{where}: unknown object class {describe(c)} (not in the project's class list)")
    return list(classes)


def _check_wall_overlaps(walls: list[Wall]) -> None:
    """Two walls overlap when they are collinear (within their thickness) and share more than a thickness of length."""
    for i in range(len(walls)):
        a0, a1 = np.asarray(walls[i].start), np.asarray(walls[i].end)
        u = (a1 - a0) / walls[i].length
        for j in range(i + 1, len(walls)):
            b0, b1 = np.asarray(walls[j].start), np.asarray(walls[j].end)
            v = (b1 - b0) / walls[j].length
            if abs(u[0] * v[1] - u[1] * v[0]) > 1e-6:
                continue  # not parallel: walls may meet or cross
            tol = 0.5 * (walls[i].thickness_m + walls[j].thickness_m)
            off = abs(-(b0 - a0)[0] * u[1] + (b0 - a0)[1] * u[0])
            if off >= tol:
                continue
            s0, s1 = sorted(((b0 - a0) @ u, (b1 - a0) @ u))
            overlap = min(walls[i].length, s1) - max(0.0, s0)
            if overlap > tol:
                raise FormatError(
                    f"walls[{i}] and walls[{j}] overlap over {overlap:.2f} m "
                    f"({list(walls[i].start)}-{list(walls[i].end)} and {list(walls[j].start)}-{list(walls[j].end)})"
                )


def _check_inside(f: Furniture, rooms: list[Room], room: str, where: str) -> None:
    corners = f.footprint()
    inside_any = np.zeros(4, dtype=bool)
    for r in rooms:
        inside_any |= r.contains(corners, tol=0.02)
    if not inside_any.all():
        bad = corners[~inside_any][0]
        raise FormatError(f"{where}: surface outside the house (corner ({bad[0]:.2f}, {bad[1]:.2f}) is in no room)")
    own = next(r for r in rooms if r.name == room)
    if not own.contains(corners, tol=0.02).all():
        raise FormatError(f"{where}: footprint is not inside its room {room!r}")


def _check_connectivity(hh: Household) -> None:
    from scipy import ndimage

    grid = hh.walk_grid
    free = ~grid.blocked
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
    cell = grid.world_to_cell(hh.entrance)
    if not grid.in_bounds(cell) or not free[cell[1], cell[0]]:
        raise FormatError(f"field 'entrance': entrance {hh.entrance.tolist()} is not free floor")
    lab = labels[cell[1], cell[0]]
    for room in hh.rooms:
        x0, y0, x1, y1 = room.rect
        ix0, iy0 = grid.world_to_cell([x0, y0])
        ix1, iy1 = grid.world_to_cell([x1, y1])
        if not (labels[iy0:iy1 + 1, ix0:ix1 + 1] == lab).any():
            raise FormatError(f"room {room.name!r} cannot be reached from the entrance")
    raw = hh.occupancy_grid(0.05, furniture=False)
    for d in hh.doorways:
        if raw.is_blocked(np.asarray(d.center))[()]:
            raise FormatError(f"doorway at {list(d.center)} is blocked by a wall")

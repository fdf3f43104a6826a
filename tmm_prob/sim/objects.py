"""Object instances on surfaces: tidy placement, relocation, and their meshes.

Each object is a box of its class's size (``tmm_prob/data/object_classes.json``)
resting on a surface: its location (the point every belief refers to) is
the centre of the box, ``surface height + size_z / 2`` above the floor.
Footprints on one surface never overlap, and objects on a shelf fit under the
board above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..belief import BeliefState, ObjectBelief
from ..errors import ValidationError
from .household import Household, Surface, object_models
from .mesh import Mesh, box_mesh, boxes_mesh

__all__ = ["SimObject", "ObjectLayout", "place_tidy"]

_GAP_M = 0.02  # free gap between footprints and to the surface edge


@dataclass
class SimObject:
    """One object instance.

    Attributes
    ----------
    id : str
        ``"<cls>_<k>"``.
    cls : str
    instance : int
        Value in the instance images (1-based).
    size_m : ndarray, shape (3,)
    yaw : float
        Radians.
    position : ndarray, shape (3,)
        Box centre, metres, world frame.
    surface : str or None
        Surface id it rests on; None while carried.
    """

    id: str
    cls: str
    instance: int
    size_m: np.ndarray
    yaw: float
    position: np.ndarray
    surface: str | None

    @property
    def radius(self) -> float:
        """Footprint circumradius, metres."""
        return 0.5 * float(math.hypot(self.size_m[0], self.size_m[1]))

    def mesh(self, rgb: np.ndarray) -> Mesh:
        return box_mesh(self.position, self.size_m, self.yaw, self.instance, rgb)


class ObjectLayout:
    """The objects of a household and where each rests (mutable: relocations change it).

    Parameters
    ----------
    household : Household
    objects : list of SimObject
    """

    def __init__(self, household: Household, objects: list[SimObject]) -> None:
        self.household = household
        self.objects = objects
        self.by_id = {o.id: o for o in objects}
        #: Objects the tidy placement had to put off their home surfaces (homes full).
        self.away_from_home: list[str] = []
        models = object_models()
        self._rgb = {c: np.asarray(m["rgb"], dtype=float) for c, m in models.items()}

    # Queries ---------------------------------------------------------------
    @property
    def ids(self) -> list[str]:
        return [o.id for o in self.objects]

    def belief(self, t: float | None = None) -> BeliefState:
        """The true state as a :class:`BeliefState` (no covariances)."""
        return BeliefState((ObjectBelief(o.id, o.cls, o.position.copy()) for o in self.objects), t=t)

    def positions(self) -> np.ndarray:
        """(N, 3) object centres in order."""
        return np.array([o.position for o in self.objects])

    def on_surface(self, surface_id: str) -> list[SimObject]:
        return [o for o in self.objects if o.surface == surface_id]

    def resting_mesh(self) -> Mesh:
        """Boxes of every object resting on a surface (carried ones excluded)."""
        objs = [o for o in self.objects if o.surface is not None]
        if not objs:
            return Mesh.empty()
        yaw = np.array([o.yaw for o in objs])
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.zeros((len(objs), 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
        return boxes_mesh(np.array([o.position for o in objs]), R, 0.5 * np.array([o.size_m for o in objs]),
                          np.array([o.instance for o in objs]), np.array([self._rgb[o.cls] for o in objs]))

    def object_mesh(self, obj: SimObject) -> Mesh:
        return obj.mesh(self._rgb[obj.cls])

    def copy(self) -> ObjectLayout:
        return ObjectLayout(
            self.household,
            [SimObject(o.id, o.cls, o.instance, o.size_m.copy(), o.yaw, o.position.copy(), o.surface)
             for o in self.objects],
        )

    # Placement ---------------------------------------------------------------
    def candidate_surfaces(self, obj: SimObject, exclude_furniture: str | None = None) -> list[Surface]:
        """Surfaces where ``obj``'s class may rest and that it fits under."""
        return [
            s for s in self.household.surfaces
            if obj.cls in s.allowed and s.furniture != exclude_furniture and obj.size_m[2] + _GAP_M <= s.clearance_m
            and min(s.half_extents) * 2 >= min(obj.size_m[:2]) + 2 * _GAP_M
        ]

    def find_spot(self, obj: SimObject, surface: Surface, rng: np.random.Generator, tries: int = 40
                  ) -> tuple[np.ndarray, float] | None:
        """A free centre (x, y, z) and yaw for ``obj`` on ``surface``, or None if it does not fit.

        Objects lie roughly aligned with the surface (a quarter turn plus a small random yaw).
        """
        others = [o for o in self.on_surface(surface.id) if o.id != obj.id]
        hx, hy = surface.half_extents
        for _ in range(tries):
            yaw = float(surface.yaw + rng.integers(4) * math.pi / 2 + rng.normal(0.0, 0.12))
            c, s = abs(math.cos(yaw - surface.yaw)), abs(math.sin(yaw - surface.yaw))
            ex = 0.5 * (c * obj.size_m[0] + s * obj.size_m[1]) + _GAP_M
            ey = 0.5 * (s * obj.size_m[0] + c * obj.size_m[1]) + _GAP_M
            if ex > hx or ey > hy:
                continue
            local = rng.uniform([-hx + ex, -hy + ey], [hx - ex, hy - ey])
            xy = surface.to_world(local)[0]
            if not any(_boxes_overlap(xy, yaw, obj, o) for o in others):
                return np.array([xy[0], xy[1], surface.height_m + obj.size_m[2] / 2]), yaw
        return None

    def place(self, obj: SimObject, surface: Surface, spot: tuple[np.ndarray, float]) -> None:
        """Put ``obj`` on ``surface`` at ``spot`` = (centre (3,), yaw) from :meth:`find_spot`."""
        obj.surface = surface.id
        obj.position = np.asarray(spot[0], dtype=float)
        obj.yaw = float(spot[1])

    def relocate(self, obj: SimObject, rng: np.random.Generator, exclude_furniture: str | None = None) -> Surface | None:
        """Move ``obj`` to a random other class-appropriate surface; returns it (None if nowhere fits)."""
        cands = self.candidate_surfaces(obj, exclude_furniture)
        order = rng.permutation(len(cands))
        for k in order:
            spot = self.find_spot(obj, cands[k], rng)
            if spot is not None:
                self.place(obj, cands[k], spot)
                return cands[k]
        return None


def _corners(xy: np.ndarray, size: np.ndarray, yaw: float, grow: float) -> np.ndarray:
    hx, hy = size[0] / 2 + grow, size[1] / 2 + grow
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + xy


def _boxes_overlap(xy: np.ndarray, yaw_a: float, a: SimObject, b: SimObject) -> bool:
    """Separating-axis test of two footprints (``a`` placed at ``xy`` with ``yaw_a``), each grown by half the gap."""
    if np.hypot(*(xy - b.position[:2])) > a.radius + b.radius + _GAP_M:
        return False
    ca = _corners(xy, a.size_m, yaw_a, _GAP_M / 2)
    cb = _corners(b.position[:2], b.size_m, b.yaw, _GAP_M / 2)
    for yaw in (yaw_a, b.yaw):
        for axis in (np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])):
            pa, pb = ca @ axis, cb @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def place_tidy(household: Household, rng: np.random.Generator) -> ObjectLayout:
    """The tidy state: every object on one of its home surfaces (random spot, random yaw).

    Objects are numbered per class in file order (``mug_0``, ``mug_1``, ...);
    instance values run from 1.  An object whose home surfaces are full goes to
    another surface that allows its class (same room first) and is listed in
    ``away_from_home``.

    Raises
    ------
    ValidationError
        If an object fits on no surface that allows its class.
    """
    models = object_models()
    objects: list[SimObject] = []
    for spec in household.objects:
        for k in range(spec.count):
            size = np.asarray(models[spec.cls]["size_m"], dtype=float)
            objects.append(SimObject(f"{spec.cls}_{k}", spec.cls, len(objects) + 1, size,
                                     float(rng.uniform(-math.pi, math.pi)), np.zeros(3), None))
    layout = ObjectLayout(household, objects)
    home_of = {spec.cls: spec.home for spec in household.objects}
    # large objects first so that they find room
    for obj in sorted(objects, key=lambda o: -o.size_m[0] * o.size_m[1]):
        homes = [s for s in household.surfaces if s.furniture in home_of[obj.cls] and obj.cls in s.allowed
                 and obj.size_m[2] + _GAP_M <= s.clearance_m]
        placed = False
        for k in rng.permutation(len(homes)):
            spot = layout.find_spot(obj, homes[k], rng)
            if spot is not None:
                layout.place(obj, homes[k], spot)
                placed = True
                break
        if not placed:
            # the homes are full: any surface where the class may rest, same room as a home first
            home_rooms = {s.room for s in homes}
            others = layout.candidate_surfaces(obj)
            others.sort(key=lambda s: s.room not in home_rooms)
            for surface in others:
                spot = layout.find_spot(obj, surface, rng)
                if spot is not None:
                    layout.place(obj, surface, spot)
                    layout.away_from_home.append(obj.id)
                    placed = True
                    break
        if not placed:
            raise ValidationError(f"household {household.name!r}: object {obj.id!r} fits on no surface that allows "
                                  f"class {obj.cls!r}")
    return layout

"""Households as data: the built-in layouts meet the issue's requirements; invalid files give clear errors."""

from __future__ import annotations

import copy
import json
from collections import Counter

import numpy as np
import pytest

from tmm_prob.errors import FormatError
from tmm_prob.sim import builtin_households, load_household, object_classes
from tmm_prob.world.occupancy import load_map, save_map

REQUIRED_KINDS = {"kitchen", "living_room", "bedroom", "bathroom"}
REQUIRED_SURFACES = {"counter", "table", "shelf", "sofa", "bed", "sink", "cabinet"}


def test_class_list_matches_shared_data():
    import importlib.resources
    shipped = json.loads(importlib.resources.files("tmm_prob").joinpath("data/object_classes.json").read_text())
    assert shipped["classes"] == object_classes()
    assert len(object_classes()) == 43 and "mug" in object_classes()
    assert set(shipped["sim_models"]) == set(object_classes())


@pytest.mark.parametrize("name", ["default", "bungalow", "loft"])
def test_builtin_layout_requirements(name):
    hh = load_household(name)
    assert {r.kind for r in hh.rooms} >= REQUIRED_KINDS
    assert len(hh.doorways) >= len(hh.rooms) - 1
    assert 2.4 <= hh.wall_height_m <= 2.6
    assert {f.kind for f in hh.furniture} >= REQUIRED_SURFACES
    assert hh.n_objects >= 60
    counts = Counter({o.cls: o.count for o in hh.objects})
    assert sum(1 for c in counts.values() if 2 <= c <= 4) >= 5
    assert set(counts) <= set(object_classes())
    # every piece of furniture can be looked at from a free standing point
    assert set(hh.viewpoints) == {f.id for f in hh.furniture}


def test_three_distinct_builtins():
    names = builtin_households()
    assert names[0] == "default" and len(names) >= 3
    extents = {load_household(n).bounds for n in names}
    assert len(extents) == len(names)


def test_occupancy_grid_walls_and_furniture(tmp_path):
    hh = load_household("default")
    walls = hh.occupancy_grid(0.05, furniture=False)
    full = hh.occupancy_grid(0.05)
    wall = hh.walls[0]
    mid = 0.5 * (np.asarray(wall.start) + np.asarray(wall.end))
    assert walls.is_blocked(mid)[()] and full.is_blocked(mid)[()]
    bed = next(f for f in hh.furniture if f.kind == "bed")
    assert full.is_blocked(np.asarray(bed.center))[()] and not walls.is_blocked(np.asarray(bed.center))[()]
    for d in hh.doorways:  # doorways are open
        assert not walls.is_blocked(np.asarray(d.center))[()]
    assert not full.is_blocked(hh.entrance)[()]
    # map_server round trip
    back = load_map(save_map(full, tmp_path / "map.yaml"))
    assert np.array_equal(back.occupied, full.occupied) and back.origin == full.origin


def _write(tmp_path, data):
    p = tmp_path / "house.json"
    p.write_text(json.dumps(data))
    return p


@pytest.fixture
def default_doc():
    return copy.deepcopy(load_household("default").data)


def test_user_file_loads(tmp_path, default_doc):
    default_doc["name"] = "mine"
    hh = load_household(_write(tmp_path, default_doc))
    assert hh.name == "mine" and hh.n_objects == load_household("default").n_objects


def test_overlapping_walls_rejected(tmp_path, default_doc):
    w = default_doc["walls"][0]
    default_doc["walls"].append({"start": [w["start"][0] + 1.0, w["start"][1]], "end": [w["end"][0] - 1.0, w["end"][1]]})
    with pytest.raises(FormatError, match=r"walls\[0\] and walls\[\d+\] overlap"):
        load_household(_write(tmp_path, default_doc))


def test_unknown_class_rejected(tmp_path, default_doc):
    default_doc["objects"].append({"cls": "unicorn", "count": 1, "home": ["kitchen_counter"]})
    with pytest.raises(FormatError, match="unknown object class 'unicorn'"):
        load_household(_write(tmp_path, default_doc))
    doc = copy.deepcopy(load_household("default").data)
    doc["placement_rules"]["counter"].append("spaceship")
    with pytest.raises(FormatError, match="placement_rules.counter: unknown object class 'spaceship'"):
        load_household(_write(tmp_path, doc))


def test_surface_outside_house_rejected(tmp_path, default_doc):
    default_doc["furniture"][0]["center"] = [25.0, 30.0]
    with pytest.raises(FormatError, match="surface outside the house"):
        load_household(_write(tmp_path, default_doc))


def test_other_bad_inputs(tmp_path, default_doc):
    with pytest.raises(FormatError, match="unknown household 'no_such_house'"):
        load_household("no_such_house")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(FormatError, match="not valid JSON"):
        load_household(bad)
    doc = copy.deepcopy(default_doc)
    doc["schema_version"] = 99
    with pytest.raises(FormatError, match="schema_version"):
        load_household(_write(tmp_path, doc))
    doc = copy.deepcopy(default_doc)
    doc["objects"][0]["home"] = ["bathroom_floor"]  # apples may not rest on the floor
    with pytest.raises(FormatError, match="may not rest on 'bathroom_floor'"):
        load_household(_write(tmp_path, doc))
    doc = copy.deepcopy(default_doc)
    doc["walls"].append({"start": [2.0, 4.0], "end": [2.9, 4.0]})  # closes the hall-living room door
    with pytest.raises(FormatError, match=r"doorway at \[2.45, 4(.0)?\] is blocked by a wall"):
        load_household(_write(tmp_path, doc))
    doc = copy.deepcopy(default_doc)
    doc["walls"].append({"start": [7.0, 5.2], "end": [7.9, 5.2]})  # closes the only bathroom door
    with pytest.raises(FormatError, match="room 'bathroom' cannot be reached from the entrance"):
        load_household(_write(tmp_path, doc))

"""A corpus of malformed inputs: every file reader answers each with a one-line FormatError naming the field.

Readers covered: beliefs (:func:`load_belief`), households (:func:`load_household`), map_server maps
(:func:`load_map`) and activity maps (:func:`load_activity_map`); and the ``tmm-prob belief`` command,
which turns the error into one line on stderr and exit code 1.
"""

from __future__ import annotations

import copy
import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml

from tmm_prob.assist.activities import load_activity_map
from tmm_prob.belief import BeliefState, GaussianComponent, ObjectBelief, load_belief, save_belief
from tmm_prob.cli import main
from tmm_prob.errors import FormatError
from tmm_prob.sim.household import load_household
from tmm_prob.world.occupancy import OccupancyGrid, load_map, save_map

BIG_INT = "1" * 5000  # more digits than Python converts to or from a string by default
BINARY = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe\xfd" + bytes(range(256))
DEEP_JSON = "[" * 100_000 + "]" * 100_000


# Valid documents ------------------------------------------------------------
def belief_doc() -> dict:
    comps = (GaussianComponent(0.4, [0, 0, 0], np.eye(3) * 0.01), GaussianComponent(0.6, [1, 2, 0.5], None))
    b = BeliefState(
        [
            ObjectBelief("mug_0", "mug", [1.0, 2.0, 0.9], np.diag([0.01, 0.02, 0.03]), "tracked", 3.5, 4),
            ObjectBelief("book_0", "book", [1.0, 2.0, 0.5], np.eye(3) * 0.02, p_seen=0.6, components=comps),
        ],
        t=12.5,
    )
    return b.to_dict()


def household_doc() -> dict:
    return json.loads(resources.files("tmm_prob.sim").joinpath("households/default.json").read_text())


def activity_doc() -> dict:
    return json.loads(resources.files("tmm_prob").joinpath("data/activities.json").read_text())


def map_doc() -> dict:
    return {"image": "m.pgm", "mode": "trinary", "resolution": 0.05, "origin": [0.0, 0.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196}


def write(path: Path, content: str | bytes | dict) -> Path:
    if isinstance(content, dict):
        content = json.dumps(content)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def write_map(folder: Path, meta: dict | str) -> Path:
    """A map YAML with a 4 x 5 image beside it."""
    import cv2

    img = np.full((4, 5), 254, np.uint8)
    img[1, 2] = 0
    cv2.imwrite(str(folder / "m.pgm"), img)
    text = meta if isinstance(meta, str) else yaml.safe_dump(meta)
    return write(folder / "m.yaml", text)


# Every reader: files that are not documents at all ---------------------------
READERS = {
    "belief": (load_belief, belief_doc),
    "household": (load_household, household_doc),
    "activity map": (load_activity_map, activity_doc),
}

FILE_CASES = {
    "binary": BINARY,
    "latin-1": "caf\u00e9".encode("latin-1"),
    "empty": "",
    "whitespace": "  \n\t",
    "truncated": None,  # the valid document cut in half
    "deep": DEEP_JSON,
    "deep object": '{"a":' * 100_000 + "1" + "}" * 100_000,
    "big int": "[" + BIG_INT + "]",
    "top-level list": "[]",
    "top-level number": "3",
    "top-level null": "null",
    "top-level string": '"belief"',
    "NaN document": "NaN",
}


@pytest.mark.parametrize("case", FILE_CASES)
@pytest.mark.parametrize("reader", READERS)
def test_json_readers_refuse_non_documents(tmp_path, reader, case):
    load, doc = READERS[reader]
    content = FILE_CASES[case]
    if content is None:
        text = json.dumps(doc())
        content = text[: len(text) // 2]
    path = write(tmp_path / "f.json", content)
    with pytest.raises(FormatError, match="f.json"):
        load(path)


@pytest.mark.parametrize("reader", READERS)
def test_json_readers_refuse_a_directory_and_a_missing_file(tmp_path, reader):
    load, _ = READERS[reader]
    (tmp_path / "d.json").mkdir()
    with pytest.raises(FormatError, match="directory"):
        load(tmp_path / "d.json")
    with pytest.raises(FormatError, match="nothere.json"):
        load(tmp_path / "nothere.json")


# Beliefs ---------------------------------------------------------------------
def _set(*keys_value):
    *keys, value = keys_value

    def mutate(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value

    return mutate


def _del(*keys):
    def mutate(d):
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]

    return mutate


BELIEF_CASES = {
    # every required field missing in turn
    "no schema_version": (_del("schema_version"), "schema_version"),
    "no objects": (_del("objects"), "objects"),
    "no id": (_del("objects", 0, "id"), "'id'"),
    "no cls": (_del("objects", 0, "cls"), "'cls'"),
    "no mean": (_del("objects", 0, "mean"), "'mean'"),
    "no component weight": (_del("objects", 1, "components", 0, "weight"), "'weight'"),
    "no component mean": (_del("objects", 1, "components", 1, "mean"), "'mean'"),
    # wrong types at every level
    "schema": (_set("schema", "tmm_prob.household"), "'schema'"),
    "schema_version string": (_set("schema_version", "1"), "schema_version"),
    "schema_version bool": (_set("schema_version", True), "schema_version"),
    "schema_version 2": (_set("schema_version", 2), "schema_version"),
    "objects dict": (_set("objects", {}), "objects"),
    "object list": (_set("objects", 0, [1, 2, 3]), r"objects\[0\]"),
    "object null": (_set("objects", 0, None), r"objects\[0\]"),
    "id int": (_set("objects", 0, "id", 3), "'id'"),
    "id empty": (_set("objects", 0, "id", ""), "'id'"),
    "id list": (_set("objects", 0, "id", ["mug"]), "'id'"),
    "cls dict": (_set("objects", 0, "cls", {}), "'cls'"),
    "mean string": (_set("objects", 0, "mean", "abc"), "'mean'"),
    "mean of strings": (_set("objects", 0, "mean", ["1", "2", "3"]), r"'mean\[0\]'"),
    "mean of bools": (_set("objects", 0, "mean", [True, False, True]), r"'mean\[0\]'"),
    "mean short": (_set("objects", 0, "mean", [1.0, 2.0]), "'mean'"),
    "mean nested": (_set("objects", 0, "mean", [[1.0, 2.0, 3.0]]), "'mean"),
    "mean dict": (_set("objects", 0, "mean", {"x": 1}), "'mean'"),
    "mean NaN": (_set("objects", 0, "mean", [float("nan"), 0.0, 0.0]), r"'mean\[0\]'.*finite"),
    "mean inf": (_set("objects", 0, "mean", [0.0, float("inf"), 0.0]), r"'mean\[1\]'.*finite"),
    "mean huge int": (_set("objects", 0, "mean", [0, 0, 10**400]), r"'mean\[2\]'.*too large"),
    "cov not PSD": (_set("objects", 0, "cov", [[1, 0, 0], [0, -1, 0], [0, 0, 1]]), "positive definite"),
    "cov asymmetric": (_set("objects", 0, "cov", [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]), "positive definite"),
    "cov singular": (_set("objects", 0, "cov", [[1, 1, 0], [1, 1, 0], [0, 0, 1]]), "positive definite"),
    "cov 2x2": (_set("objects", 0, "cov", [[1, 0], [0, 1]]), "'cov'"),
    "cov ragged": (_set("objects", 0, "cov", [[1, 0, 0], [0, 1], [0, 0, 1]]), r"'cov\[1\]'"),
    "cov flat": (_set("objects", 0, "cov", [1, 0, 0, 0, 1, 0, 0, 0, 1]), "'cov'"),
    "cov NaN": (_set("objects", 0, "cov", [[float("nan"), 0, 0], [0, 1, 0], [0, 0, 1]]), r"'cov\[0\]\[0\]'"),
    "cov huge": (_set("objects", 0, "cov", [[1e300, 0, 0], [0, 1e300, 0], [0, 0, 1e300]]), "cov"),
    "cov string": (_set("objects", 0, "cov", "eye"), "'cov'"),
    "status int": (_set("objects", 0, "status", 3), "'status'"),
    "status unknown": (_set("objects", 0, "status", "lost"), "'status'"),
    "status list": (_set("objects", 0, "status", ["tracked"]), "'status'"),
    "n_obs bool": (_set("objects", 0, "n_obs", True), "'n_obs'"),
    "n_obs float": (_set("objects", 0, "n_obs", 1.5), "'n_obs'"),
    "n_obs negative": (_set("objects", 0, "n_obs", -1), "'n_obs'"),
    "n_obs huge": (_set("objects", 0, "n_obs", 2**70), "'n_obs'"),
    "last_seen string": (_set("objects", 0, "last_seen", "yesterday"), "'last_seen'"),
    "last_seen NaN": (_set("objects", 0, "last_seen", float("nan")), "'last_seen'"),
    "p_seen too large": (_set("objects", 1, "p_seen", 1.5), "'p_seen'"),
    "p_seen string": (_set("objects", 1, "p_seen", "0.5"), "'p_seen'"),
    "components dict": (_set("objects", 1, "components", {"weight": 1}), "'components'"),
    "components number": (_set("objects", 1, "components", 3), "'components'"),
    "component list": (_set("objects", 1, "components", 0, [0.4, [0, 0, 0]]), r"'components\[0\]'"),
    "component weight bool": (_set("objects", 1, "components", 0, "weight", True), "weight"),
    "component weight huge": (_set("objects", 1, "components", 0, "weight", 10**400), "weight"),
    "component cov not PSD": (_set("objects", 1, "components", 0, "cov", [[-1, 0, 0], [0, 1, 0], [0, 0, 1]]),
                              r"components\[0\]"),
    "weights do not sum to 1": (_set("objects", 1, "components", 0, "weight", 0.1), "sum to 1"),
    "duplicate id": (lambda d: d["objects"].append(copy.deepcopy(d["objects"][0])), "duplicate"),
    "t string": (_set("t", "yesterday"), "'t'"),
    "t bool": (_set("t", True), "'t'"),
    "t NaN": (_set("t", float("nan")), "'t'"),
    "t huge int": (_set("t", 10**400), "'t'"),
}


@pytest.mark.parametrize("case", BELIEF_CASES)
def test_malformed_belief_names_the_field(tmp_path, case):
    mutate, match = BELIEF_CASES[case]
    d = belief_doc()
    mutate(d)
    path = write(tmp_path / "b.json", d)
    with pytest.raises(FormatError, match=match) as info:
        load_belief(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message


def test_belief_inf_literal_and_long_integer(tmp_path):
    text = json.dumps(belief_doc())
    with pytest.raises(FormatError, match=r"'mean\[0\]'.*finite"):
        load_belief(write(tmp_path / "b.json", text.replace("[1.0, 2.0, 0.9]", "[1e400, 2.0, 0.9]")))
    with pytest.raises(FormatError, match="b.json"):
        load_belief(write(tmp_path / "b.json", text.replace("12.5", BIG_INT)))


def test_valid_belief_still_loads_and_save_is_atomic(tmp_path):
    b = BeliefState.from_dict(belief_doc())
    path = save_belief(b, tmp_path / "b.json")
    assert load_belief(path).ids == ["mug_0", "book_0"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json"]  # no temporary file left behind


# Households --------------------------------------------------------------------
HOUSEHOLD_CASES = {
    "no name": (_del("name"), "'name'"),
    "no rooms": (_del("rooms"), "'rooms'"),
    "no walls": (_del("walls"), "'walls'"),
    "no placement_rules": (_del("placement_rules"), "'placement_rules'"),
    "no furniture": (_del("furniture"), "'furniture'"),
    "no objects": (_del("objects"), "'objects'"),
    "no entrance": (_del("entrance"), "'entrance'"),
    "no room name": (_del("rooms", 0, "name"), r"rooms\[0\]\.name"),
    "no room rect": (_del("rooms", 0, "rect"), r"rooms\[0\]\.rect"),
    "no wall start": (_del("walls", 0, "start"), r"walls\[0\]\.start"),
    "no furniture id": (_del("furniture", 0, "id"), r"furniture\[0\]\.id"),
    "no furniture kind": (_del("furniture", 0, "kind"), "kind"),
    "no furniture room": (_del("furniture", 0, "room"), "room"),
    "no furniture center": (_del("furniture", 0, "center"), "center"),
    "no furniture size": (_del("furniture", 0, "size_m"), "size_m"),
    "no object cls": (_del("objects", 0, "cls"), r"objects\[0\]\.cls"),
    "schema_version bool": (_set("schema_version", True), "schema_version"),
    "name int": (_set("name", 7), "'name'"),
    "description int": (_set("description", 5), "description"),
    "wall_height bool": (_set("wall_height_m", True), "wall_height_m"),
    "wall_height string": (_set("wall_height_m", "2.5"), "wall_height_m"),
    "rooms dict": (_set("rooms", {}), "'rooms'"),
    "room list": (_set("rooms", 0, ["living_room"]), r"rooms\[0\]"),
    "room kind list": (_set("rooms", 0, "kind", ["a"]), r"rooms\[0\]\.kind"),
    "rect strings": (_set("rooms", 0, "rect", ["0", "0", "5", "4"]), r"rooms\[0\]\.rect\[0\]"),
    "rect bools": (_set("rooms", 0, "rect", [False, False, True, True]), r"rooms\[0\]\.rect\[0\]"),
    "rect NaN": (_set("rooms", 0, "rect", [0, 0, float("nan"), 4]), r"rooms\[0\]\.rect\[2\]"),
    "rect inf": (_set("rooms", 0, "rect", [0, 0, float("inf"), 4]), r"rooms\[0\]\.rect\[2\]"),
    "rect huge int": (_set("rooms", 0, "rect", [0, 0, 10**400, 4]), r"rooms\[0\]\.rect\[2\]"),
    "rect far away": (_set("rooms", 0, "rect", [0, 0, 1e12, 4]), r"rooms\[0\]\.rect\[2\]"),
    "house too large": (_set("rooms", 0, "rect", [0, 0, 900, 4]), "spans"),
    "rect tuple of 3": (_set("rooms", 0, "rect", [0, 0, 5]), r"rooms\[0\]\.rect"),
    "walls number": (_set("walls", 3), "'walls'"),
    "wall string": (_set("walls", 0, "wall"), r"walls\[0\]"),
    "wall thickness string": (_set("walls", 0, "thickness_m", "thick"), r"walls\[0\]\.thickness_m"),
    "wall thickness negative": (_set("walls", 0, "thickness_m", -0.1), r"walls\[0\]\.thickness_m"),
    "placement_rules list": (_set("placement_rules", []), "placement_rules"),
    "rule of dicts": (_set("placement_rules", "counter", [{}]), "placement_rules.counter"),
    "rule string": (_set("placement_rules", "counter", "mug"), "placement_rules.counter"),
    "furniture id list": (_set("furniture", 0, "id", ["a"]), r"furniture\[0\]\.id"),
    "furniture shape list": (_set("furniture", 0, "shape", ["box"]), "shape"),
    "shelf heights number": (_set("furniture", 0, "shelf_heights_m", 3), "shelf_heights_m"),
    "shelf heights strings": (_set("furniture", 0, "shelf_heights_m", ["0.3"]), "shelf_heights_m"),
    "allowed classes nested": (_set("furniture", 0, "allowed_classes", [["mug"]]), "allowed_classes"),
    "yaw string": (_set("furniture", 0, "yaw_deg", "90"), "yaw_deg"),
    "object count bool": (_set("objects", 0, "count", True), "count"),
    "object count huge": (_set("objects", 0, "count", 10**400), "count"),
    "object home nested": (_set("objects", 0, "home", [["kitchen_counter"]]), "home"),
    "object home dict": (_set("objects", 0, "home", {"kitchen_counter": 1}), "home"),
    "doorways dict": (_set("doorways", {}), "doorways"),
    "doorway rooms nested": (_set("doorways", 0, "rooms", [["hall"], ["living_room"]]), r"doorways\[0\]\.rooms"),
    "doorway width string": (_set("doorways", 0, "width_m", "wide"), r"doorways\[0\]\.width_m"),
    "entrance string": (_set("entrance", "door"), "entrance"),
    "entrance NaN": (_set("entrance", [float("nan"), 1.0]), "entrance"),
}


@pytest.mark.parametrize("case", HOUSEHOLD_CASES)
def test_malformed_household_names_the_field(tmp_path, case):
    mutate, match = HOUSEHOLD_CASES[case]
    d = household_doc()
    mutate(d)
    path = write(tmp_path / "h.json", d)
    with pytest.raises(FormatError, match=match) as info:
        load_household(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message


def test_household_long_integer(tmp_path):
    text = json.dumps(household_doc()).replace('"wall_height_m": 2.5', f'"wall_height_m": {BIG_INT}')
    assert BIG_INT in text
    with pytest.raises(FormatError, match="h.json"):
        load_household(write(tmp_path / "h.json", text))


# Maps --------------------------------------------------------------------------
MAP_TEXT_CASES = {
    "binary": (BINARY, "m.yaml"),
    "empty": ("", "mapping"),
    "syntax error": ("image: [m.pgm\nresolution: 0.05\n", "not valid YAML"),
    "tab indentation": ("image: m.pgm\n\tresolution: 0.05\n", "not valid YAML"),
    "list": ("- 1\n- 2\n", "mapping"),
    "scalar": ("hello\n", "mapping"),
    "deep": ("[" * 100_000 + "]" * 100_000, "m.yaml"),
    "bad date": ("image: m.pgm\nresolution: 2001-13-45\norigin: [0, 0, 0]\n", "m.yaml"),
    "long integer": (f"image: m.pgm\nresolution: {BIG_INT}\norigin: [0, 0, 0]\n", "m.yaml"),
    "unhashable key": ("? [a, b]\n: 1\n", "m.yaml"),
    "bad binary tag": ("image: !!binary '%%%'\n", "m.yaml"),
    "recursive alias": ("image: m.pgm\nresolution: 0.05\norigin: &o [0, 0, *o]\n", "origin"),
}


@pytest.mark.parametrize("case", MAP_TEXT_CASES)
def test_map_yaml_that_is_not_a_map(tmp_path, case):
    content, match = MAP_TEXT_CASES[case]
    write_map(tmp_path, "")
    path = write(tmp_path / "m.yaml", content)
    with pytest.raises(FormatError, match=match):
        load_map(path)


MAP_FIELD_CASES = {
    "no image": ({"image": None}, "'image'"),
    "no resolution": ({"resolution": None}, "'resolution'"),
    "no origin": ({"origin": None}, "'origin'"),
    "resolution string": ({"resolution": "0.05"}, "'resolution'"),
    "resolution bool": ({"resolution": True}, "'resolution'"),
    "resolution NaN": ({"resolution": float("nan")}, "'resolution'"),
    "resolution inf": ({"resolution": float("inf")}, "'resolution'"),
    "resolution negative": ({"resolution": -0.05}, "'resolution'"),
    "resolution list": ({"resolution": [0.05]}, "'resolution'"),
    "origin string": ({"origin": "0 0 0"}, "'origin'"),
    "origin short": ({"origin": [0, 0]}, "'origin'"),
    "origin of strings": ({"origin": [0, "a", 0]}, "'origin'"),
    "origin NaN": ({"origin": [float("nan"), 0, 0]}, "'origin'"),
    "origin dict": ({"origin": {"x": 0}}, "'origin'"),
    "negate 2": ({"negate": 2}, "'negate'"),
    "negate string": ({"negate": "no"}, "'negate'"),
    "negate float": ({"negate": 0.5}, "'negate'"),
    "occupied_thresh string": ({"occupied_thresh": "high"}, "'occupied_thresh'"),
    "free above occupied": ({"free_thresh": 0.9}, "free_thresh"),
    "mode int": ({"mode": 3}, "'mode'"),
    "mode list": ({"mode": ["raw"]}, "'mode'"),
    "mode unknown": ({"mode": "weird"}, "'mode'"),
    "image int": ({"image": 5}, "'image'"),
    "image empty": ({"image": ""}, "'image'"),
    "image list": ({"image": ["m.pgm"]}, "'image'"),
    "image with NUL": ({"image": "m\0.pgm"}, "'image'"),
    "image missing": ({"image": "nothere.pgm"}, "'image'"),
    "image is the folder": ({"image": "."}, "'image'"),
    "image is the YAML": ({"image": "m.yaml"}, "'image'"),
    "image outside by ..": ({"image": "../outside.pgm"}, "'image'.*outside"),
    "image absolute outside": ({"image": "/etc/hostname"}, "'image'.*outside"),
}


@pytest.mark.parametrize("case", MAP_FIELD_CASES)
def test_malformed_map_names_the_field(tmp_path, case):
    change, match = MAP_FIELD_CASES[case]
    folder = tmp_path / "map"
    folder.mkdir()
    meta = map_doc()
    for k, v in change.items():
        if v is None:
            meta.pop(k)
        else:
            meta[k] = v
    path = write_map(folder, meta)
    with pytest.raises(FormatError, match=match) as info:
        load_map(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("content", [b"", b"P5\n4 5\n255\n", BINARY, b"not an image at all\n"], ids=["empty", "truncated pgm", "binary", "text"])
def test_map_image_that_is_not_an_image(tmp_path, content):
    path = write_map(tmp_path, map_doc())
    (tmp_path / "m.pgm").write_bytes(content)
    with pytest.raises(FormatError, match=r"map image .*m\.pgm.*field 'image'"):
        load_map(path)


def _map_and_outside_image(tmp_path):
    folder = tmp_path / "maps"
    folder.mkdir()
    grid = OccupancyGrid(np.eye(4, 6, dtype=bool), 0.1, (1.0, 2.0, 0.0))
    save_map(grid, tmp_path / "elsewhere.yaml")  # writes tmp_path/elsewhere.pgm
    return folder, grid


def test_map_image_outside_the_folder_is_refused_unless_allowed(tmp_path):
    folder, grid = _map_and_outside_image(tmp_path)
    meta = dict(map_doc(), image="../elsewhere.pgm")
    path = write(folder / "m.yaml", yaml.safe_dump(meta))
    with pytest.raises(FormatError, match=r"field 'image' .*elsewhere\.pgm.* outside .*allow_outside_image"):
        load_map(path)
    g = load_map(path, allow_outside_image=True)
    np.testing.assert_array_equal(g.occupied, grid.occupied)


def test_map_image_symlink_out_of_the_folder_is_refused_unless_allowed(tmp_path):
    folder, grid = _map_and_outside_image(tmp_path)
    (folder / "m.pgm").symlink_to(tmp_path / "elsewhere.pgm")
    path = write(folder / "m.yaml", yaml.safe_dump(map_doc()))
    with pytest.raises(FormatError, match="outside"):
        load_map(path)
    np.testing.assert_array_equal(load_map(path, allow_outside_image=True).occupied, grid.occupied)
    # a symlink that stays inside the folder is fine
    (folder / "m.pgm").unlink()
    save_map(grid, folder / "real.yaml")
    (folder / "m.pgm").symlink_to(folder / "real.pgm")
    np.testing.assert_array_equal(load_map(path).occupied, grid.occupied)


def test_map_symlink_loop_and_directory(tmp_path):
    path = write_map(tmp_path, dict(map_doc(), image="loop.pgm"))
    (tmp_path / "loop.pgm").symlink_to(tmp_path / "loop.pgm")
    with pytest.raises(FormatError, match="'image'"):
        load_map(path)
    (tmp_path / "d.yaml").mkdir()
    with pytest.raises(FormatError, match="directory"):
        load_map(tmp_path / "d.yaml")
    with pytest.raises(FormatError, match="nothere.yaml"):
        load_map(tmp_path / "nothere.yaml")


def test_save_map_is_atomic_and_loads_back(tmp_path):
    grid = OccupancyGrid(np.eye(4, 6, dtype=bool), 0.1, (1.0, 2.0, 0.0))
    path = save_map(grid, tmp_path / "map.yaml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.pgm", "map.yaml"]
    np.testing.assert_array_equal(load_map(path).occupied, grid.occupied)


# Activity maps -------------------------------------------------------------------
ACTIVITY_CASES = {
    "no object_classes": (_del("object_classes"), "'object_classes'"),
    "no activities": (_del("activities"), "'activities'"),
    "object_classes string": (_set("object_classes", "mug"), "'object_classes'"),
    "object_classes dict": (_set("object_classes", {"mug": 1}), "'object_classes'"),
    "object_classes ints": (_set("object_classes", [1, 2]), "'object_classes'"),
    "object_classes empty name": (_set("object_classes", 0, ""), "'object_classes'"),
    "object_classes duplicate": (lambda d: d["object_classes"].append("mug"), "'object_classes'.*twice"),
    "activities list": (_set("activities", []), "'activities'"),
    "activity string": (_set("activities", "washing the dishes", "mug"), "washing the dishes"),
    "activity nested": (_set("activities", "washing the dishes", [["mug"]]), "washing the dishes"),
    "activity unknown class": (_set("activities", "washing the dishes", ["unicorn"]), "unicorn"),
    "display_names list": (_set("display_names", [["mug", "cup"]]), "'display_names'"),
    "display_name int": (_set("display_names", "mug", 3), "'display_names'"),
    "paper_reference list": (_set("paper_reference", []), "'paper_reference'"),
}


@pytest.mark.parametrize("case", ACTIVITY_CASES)
def test_malformed_activity_map_names_the_field(tmp_path, case):
    mutate, match = ACTIVITY_CASES[case]
    d = activity_doc()
    if "washing the dishes" not in d["activities"]:
        d["activities"]["washing the dishes"] = ["mug"]
    mutate(d)
    path = write(tmp_path / "a.json", d)
    with pytest.raises(FormatError, match=match) as info:
        load_activity_map(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


# The command line ------------------------------------------------------------------
@pytest.mark.parametrize("content", [BINARY, DEEP_JSON, "[" + BIG_INT + "]", None],
                         ids=["binary", "deep", "long integer", "directory"])
def test_cli_belief_bad_file_is_one_line_and_exit_1(tmp_path, capsys, content):
    path = tmp_path / "b.json"
    if content is None:
        path.mkdir()
    else:
        write(path, content)
    assert main(["belief", str(path)]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tmm-prob belief: error:") and "b.json" in lines[0]


def test_cli_belief_bad_field_is_one_line(tmp_path, capsys):
    d = belief_doc()
    d["objects"][0]["cov"] = [[1, 0, 0], [0, -1, 0], [0, 0, 1]]
    path = write(tmp_path / "b.json", d)
    assert main(["belief", str(path), "--object", "mug_0"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "cov" in err

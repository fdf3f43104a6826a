"""Fuzzing the file readers: a mutated valid file is either read or refused with a FormatError, nothing else.

Each reader starts from a valid file (a saved belief, the built-in default household, a saved map YAML,
the shipped activity map) and hypothesis applies random mutations: byte flips, deletions, insertions,
duplications and truncation of the text; and structured mutations of the parsed document (a random node
replaced by a random JSON value, a random key deleted).  Any exception other than
:class:`~tmm_prob.errors.FormatError` (a KeyError, TypeError, OverflowError, RecursionError, a cv2 or
yaml error, ...) fails the test.
"""

from __future__ import annotations

import atexit
import copy
import json
import math
import shutil
import tempfile
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tmm_prob.assist.activities import load_activity_map
from tmm_prob.belief import BeliefState, GaussianComponent, ObjectBelief, load_belief, save_belief
from tmm_prob.errors import FormatError
from tmm_prob.sim.household import load_household
from tmm_prob.world.occupancy import OccupancyGrid, load_map, save_map

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# A household that survives the mutation is checked in full (walls rasterised, rooms connected): ~0.1 s.
SLOW = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])

_WORK = Path(tempfile.mkdtemp(prefix="tmm_prob_fuzz_"))
atexit.register(shutil.rmtree, _WORK, True)


# The valid starting files -------------------------------------------------------
def _belief_text() -> str:
    comps = (GaussianComponent(0.3, [0, 0, 0], np.eye(3) * 0.01), GaussianComponent(0.7, [1, 2, 0.5], None))
    b = BeliefState(
        [
            ObjectBelief("mug_0", "mug", [1.0, 2.0, 0.9], np.diag([0.01, 0.02, 0.03]), "tracked", 3.5, 4),
            ObjectBelief("plate_0", "plate", [0.0, 0.0, 0.0], None, "missing", None, 0),
            ObjectBelief("book_0", "book", [1.0, 2.0, 0.5], np.eye(3) * 0.02, p_seen=0.7, components=comps),
        ],
        t=12.5,
    )
    return save_belief(b, _WORK / "valid_belief.json").read_text()


def _map_folder() -> Path:
    folder = _WORK / "map"
    folder.mkdir(exist_ok=True)
    occ = np.zeros((6, 8), bool)
    occ[2, :] = True
    unknown = np.zeros_like(occ)
    unknown[4:, 5:] = True
    save_map(OccupancyGrid(occ, 0.1, (-1.5, 2.0, 0.0), unknown), folder / "map.yaml")
    return folder


BELIEF_TEXT = _belief_text()
HOUSEHOLD_TEXT = resources.files("tmm_prob.sim").joinpath("households/default.json").read_text()
ACTIVITY_TEXT = resources.files("tmm_prob").joinpath("data/activities.json").read_text()
MAP_FOLDER = _map_folder()
MAP_TEXT = (MAP_FOLDER / "map.yaml").read_text()


def _read_or_refuse(reader: Callable[[Path], Any], path: Path) -> None:
    """The contract under test: the reader returns, or raises FormatError (anything else propagates)."""
    try:
        reader(path)
    except FormatError as exc:
        message = str(exc)
        assert message and "\n" not in message, f"the message must be one line: {message!r}"


# Byte mutations -------------------------------------------------------------------
_byte_op = st.tuples(
    st.sampled_from(["flip", "set", "delete", "insert", "duplicate", "truncate"]),
    st.integers(0, 2**31),
    st.integers(1, 64),
    st.binary(min_size=1, max_size=16) | st.sampled_from([b"{", b"}", b"[", b"]", b",", b":", b'"', b"\\", b"-",
                                                             b"1e999", b"NaN", b"\xff", b"\x00", b"\n\t", b"!!"]),
)


def _mutate_bytes(data: bytes, ops: list) -> bytes:
    b = bytearray(data)
    for kind, pos, length, chunk in ops:
        i = pos % (len(b) + 1)
        if kind == "flip" and b:
            i = min(i, len(b) - 1)
            b[i] ^= 1 << (length % 8)
        elif kind == "set" and b:
            b[min(i, len(b) - 1)] = chunk[0]
        elif kind == "delete":
            del b[i : i + length]
        elif kind == "insert":
            b[i:i] = chunk
        elif kind == "duplicate":
            b[i:i] = b[i : i + length]
        elif kind == "truncate":
            del b[i:]
    return bytes(b)


def _write_bytes(name: str, data: bytes, folder: Path = _WORK) -> Path:
    path = folder / name
    path.write_bytes(data)
    return path


# Structured mutations ---------------------------------------------------------------
_json_scalar = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.sampled_from([0, 1, -1, 2, 10**30, -(10**400), 10**400, 2**63])
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1e308, math.nan, math.inf])
    | st.text(max_size=12)
    | st.sampled_from(["", "mug", "tracked", "kitchen", "kitchen_counter", "counter", "m.pgm", "map.pgm",
                       "../map.pgm", "/", "trinary", "raw", "tmm_prob.belief", "tmm_prob.household"])
)
json_values = st.recursive(
    _json_scalar,
    lambda children: st.lists(children, max_size=5)
    | st.dictionaries(st.text(max_size=6) | st.sampled_from(["id", "cls", "mean", "cov", "rect", "name"]),
                      children, max_size=4),
    max_leaves=12,
)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every node of a JSON document as a key path (the root is ``()``)."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.extend(_paths(v, prefix + (k,)))
    elif isinstance(doc, list):
        for k, v in enumerate(doc):
            out.extend(_paths(v, prefix + (k,)))
    return out


def _mutate_doc(data: st.DataObject, doc: Any, n_ops: int) -> Any:
    doc = copy.deepcopy(doc)
    for _ in range(n_ops):
        paths = _paths(doc)
        path = data.draw(st.sampled_from(paths), label="node")
        op = data.draw(st.sampled_from(["replace", "delete", "replace", "copy"]), label="op")
        if not path:
            if op in ("replace", "copy"):
                doc = data.draw(json_values, label="root")
            continue
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        if op == "delete":
            del parent[key]
        elif op == "copy":  # graft another node of the document here (a valid value in the wrong place)
            other = data.draw(st.sampled_from(paths), label="source")
            node = doc
            for k in other:
                node = node[k]
            parent[key] = copy.deepcopy(node)
        else:
            parent[key] = data.draw(json_values, label="value")
    return doc


# Beliefs ------------------------------------------------------------------------------
@FAST
@given(ops=st.lists(_byte_op, min_size=1, max_size=4))
def test_fuzz_belief_bytes(ops):
    _read_or_refuse(load_belief, _write_bytes("belief.json", _mutate_bytes(BELIEF_TEXT.encode(), ops)))


@FAST
@given(data=st.data(), n_ops=st.integers(1, 3))
def test_fuzz_belief_structure(data, n_ops):
    doc = _mutate_doc(data, json.loads(BELIEF_TEXT), n_ops)
    _read_or_refuse(load_belief, _write_bytes("belief.json", json.dumps(doc).encode()))


# Households -----------------------------------------------------------------------------
@SLOW
@given(ops=st.lists(_byte_op, min_size=1, max_size=4))
def test_fuzz_household_bytes(ops):
    _read_or_refuse(load_household, _write_bytes("household.json", _mutate_bytes(HOUSEHOLD_TEXT.encode(), ops)))


@SLOW
@given(data=st.data(), n_ops=st.integers(1, 3))
def test_fuzz_household_structure(data, n_ops):
    doc = _mutate_doc(data, json.loads(HOUSEHOLD_TEXT), n_ops)
    _read_or_refuse(load_household, _write_bytes("household.json", json.dumps(doc).encode()))


# Maps ----------------------------------------------------------------------------------------
@FAST
@given(ops=st.lists(_byte_op, min_size=1, max_size=4))
def test_fuzz_map_yaml_bytes(ops):
    path = _write_bytes("fuzzed.yaml", _mutate_bytes(MAP_TEXT.encode(), ops), MAP_FOLDER)
    _read_or_refuse(load_map, path)


@FAST
@given(data=st.data(), n_ops=st.integers(1, 3))
def test_fuzz_map_yaml_structure(data, n_ops):
    doc = _mutate_doc(data, yaml.safe_load(MAP_TEXT), n_ops)
    path = _write_bytes("fuzzed.yaml", yaml.safe_dump(doc).encode(), MAP_FOLDER)
    _read_or_refuse(load_map, path)


# Activity maps --------------------------------------------------------------------------------
@FAST
@given(ops=st.lists(_byte_op, min_size=1, max_size=4))
def test_fuzz_activity_map_bytes(ops):
    _read_or_refuse(load_activity_map, _write_bytes("activities.json", _mutate_bytes(ACTIVITY_TEXT.encode(), ops)))


@FAST
@given(data=st.data(), n_ops=st.integers(1, 3))
def test_fuzz_activity_map_structure(data, n_ops):
    doc = _mutate_doc(data, json.loads(ACTIVITY_TEXT), n_ops)
    _read_or_refuse(load_activity_map, _write_bytes("activities.json", json.dumps(doc).encode()))


# The starting files themselves are valid (else the fuzzing above would test nothing).
@pytest.mark.parametrize(
    "reader, path",
    [
        (load_belief, _WORK / "valid_belief.json"),
        (load_map, MAP_FOLDER / "map.yaml"),
    ],
)
def test_fuzz_seeds_are_valid(reader, path):
    reader(path)


def test_fuzz_seed_texts_are_valid():
    for name, text, reader in [("household.json", HOUSEHOLD_TEXT, load_household),
                               ("activities.json", ACTIVITY_TEXT, load_activity_map)]:
        reader(_write_bytes("seed_" + name, text.encode()))

"""The simulator in a child process: the same steps as in-process, errors raised in the parent, a clean stop."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from tmm_prob.errors import FormatError, ValidationError
from tmm_prob.sim import iter_episode
from tmm_prob.sim.process import ProcessEpisodeStream, read_message, write_message


def _assert_same(a, b, path="step"):
    """Field by field, arrays bit for bit (dtype and shape too), beliefs through their full dicts."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), path
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True), path
    elif hasattr(a, "ids") and hasattr(a, "to_dict"):  # BeliefState
        assert a.to_dict() == b.to_dict(), path
    elif hasattr(a, "__dataclass_fields__"):
        assert type(a) is type(b), path
        for name in a.__dataclass_fields__:
            _assert_same(getattr(a, name), getattr(b, name), f"{path}.{name}")
    else:
        assert a == b, (path, a, b)


@pytest.fixture(scope="module")
def cleanup_pair():
    """CleanUp seed 6 over 10 s: the person carries an object and puts it down (one relocation at 8.4 s)."""
    local = iter_episode("CleanUp", 6, duration_s=10.0)
    a = list(local)
    remote = ProcessEpisodeStream("CleanUp", 6, duration_s=10.0)
    b = list(remote)
    return local, a, remote, b


def test_the_child_streams_the_steps_of_the_in_process_simulator_bit_for_bit(cleanup_pair):
    local, a, remote, b = cleanup_pair
    assert len(a) == len(b) == 100
    for k, (x, y) in enumerate(zip(a, b)):
        _assert_same(x, y, f"step {k}")
    assert [e.to_dict() for e in local.events] == [e.to_dict() for e in remote.events] and len(remote.events) == 1
    assert remote.stats == local.stats and remote.stats["steps"] == 100
    assert remote.config == local.config and remote.n_steps == local.n_steps
    assert remote.initial_person_belief.to_dict() == local.initial_person_belief.to_dict()
    # a belief that did not change is the previous step's object, as in-process
    assert sum(x.person_belief is y.person_belief for x, y in zip(b, b[1:])) == \
        sum(x.person_belief is y.person_belief for x, y in zip(a, a[1:])) > 0


def test_only_the_robots_frames_when_asked_and_the_rest_unchanged(cleanup_pair):
    _, a, _, _ = cleanup_pair
    b = list(ProcessEpisodeStream("CleanUp", 6, duration_s=2.0, agents=("robot",)))
    assert len(b) == 20 and all(s.person_frame is None for s in b)
    for x, y in zip(a, b):
        _assert_same(x.robot_frame, y.robot_frame)
        assert x.visible_to_person == y.visible_to_person
        assert x.person_belief.to_dict() == y.person_belief.to_dict()


def test_bad_arguments_are_refused_before_a_process_starts():
    with pytest.raises(ValidationError, match="scenario"):
        ProcessEpisodeStream("Nope", 0)
    with pytest.raises(ValidationError, match="agents"):
        ProcessEpisodeStream("ParentsAreOut", 0, agents=("dog",))
    with pytest.raises(ValidationError, match="buffer_steps"):
        ProcessEpisodeStream("ParentsAreOut", 0, buffer_steps=0)
    s = ProcessEpisodeStream("ParentsAreOut", 0, duration_s=0.2)
    assert len(list(s)) == 2
    with pytest.raises(RuntimeError, match="only once"):
        iter(s)


def test_leaving_the_loop_early_ends_the_child_at_once():
    it = iter(ProcessEpisodeStream("ParentsAreOut", 0, duration_s=60.0))
    next(it)
    t0 = time.perf_counter()
    it.close()  # the generator's finally: kills the child, joins the reader
    assert time.perf_counter() - t0 < 5.0
    never = ProcessEpisodeStream("ParentsAreOut", 0, duration_s=60.0)  # the child starts at construction
    never.close()
    assert never._proc.poll() is not None


def test_an_error_in_the_child_is_a_message_not_garbage():
    """A malformed request makes the child write an error message (its traceback goes to standard error)."""
    proc = subprocess.run([sys.executable, "-m", "tmm_prob.sim.process"], input=json.dumps({"scenario": "x"}).encode(),
                          capture_output=True, timeout=120)
    meta, arrays = read_message(io.BytesIO(proc.stdout))
    assert meta["kind"] == "error" and meta["type"] == "KeyError" and arrays == {}
    assert b"KeyError" in proc.stderr


def test_messages_round_trip_and_refuse_object_arrays_and_truncation():
    buf = io.BytesIO()
    arrays = {"depth": np.arange(12, dtype=np.float32).reshape(3, 4), "rgb": np.zeros((2, 2, 3), np.uint8),
              "T": np.eye(4)[:, ::-1]}  # not contiguous: sent as its values
    write_message(buf, {"kind": "step", "t": 0.1 + 0.2}, arrays)
    raw = buf.getvalue()
    meta, got = read_message(io.BytesIO(raw))
    assert meta == {"kind": "step", "t": 0.1 + 0.2}  # the float exactly
    for k, v in arrays.items():
        assert got[k].dtype == v.dtype and np.array_equal(got[k], v)
    assert read_message(io.BytesIO(b"")) is None
    with pytest.raises(FormatError, match="ended inside"):
        read_message(io.BytesIO(raw[:-5]))
    bad = io.BytesIO()
    head = json.dumps({"kind": "step", "arrays": [["x", "|O", [1]]]}).encode()
    bad.write(len(head).to_bytes(8, "little") + head + b"\0" * 8)
    with pytest.raises(FormatError, match="dtype"):
        read_message(io.BytesIO(bad.getvalue()))


def test_beliefs_travel_exactly_with_none_fields_and_mixtures():
    from tmm_prob.belief import BeliefState, GaussianComponent, ObjectBelief
    from tmm_prob.sim.process import _belief, _belief_parts

    plain = BeliefState([
        ObjectBelief("a", "mug", np.array([0.1, 0.2, 0.3]), np.eye(3) * 0.01, "missing", 1.25, 3, 0.7),
        ObjectBelief("b", "cup", np.array([1 / 3, 2.0, 0.0])),
    ], t=2.5)
    mixed = BeliefState([ObjectBelief("c", "mug", np.zeros(3), np.eye(3), components=(
        GaussianComponent(0.25, np.zeros(3), np.eye(3)), GaussianComponent(0.75, np.ones(3), np.eye(3))))])
    for b in (plain, mixed):
        meta, arrays = {}, {}
        _belief_parts("x", b, meta, arrays)
        buf = io.BytesIO()
        write_message(buf, meta, arrays)
        m, a = read_message(io.BytesIO(buf.getvalue()))
        got = _belief("x", m, a)
        assert got.to_dict() == b.to_dict() and got.t == b.t
    assert got["c"].components[1].weight == 0.75

import json

import numpy as np
import pytest

from tmm_prob.belief import (
    SCHEMA_VERSION,
    BeliefState,
    GaussianComponent,
    ObjectBelief,
    load_belief,
    save_belief,
)
from tmm_prob.errors import FormatError, InputTypeError, ValidationError

from .conftest import make_belief


def test_by_class_positions_and_order():
    b = make_belief(["mug", "plate", "mug", "book"], positions=np.arange(12.0).reshape(4, 3))
    assert b.ids == ["mug_0", "plate_0", "mug_1", "book_0"]
    assert b.classes == ["mug", "plate", "book"]
    groups = b.by_class()
    assert [o.id for o in groups["mug"]] == ["mug_0", "mug_1"]
    np.testing.assert_array_equal(b.positions(["mug_1", "plate_0"]), [[6, 7, 8], [3, 4, 5]])
    assert b.positions().shape == (4, 3)
    assert np.isnan(b.covariances()).all()


def test_copy_is_deep():
    b = make_belief(["mug"], covs=0.1)
    c = b.copy()
    c["mug_0"].mean[0] += 1.0
    c["mug_0"].cov[0, 0] += 1.0
    assert b["mug_0"].mean[0] != c["mug_0"].mean[0]
    assert b["mug_0"].cov[0, 0] == pytest.approx(0.01)


def test_json_round_trip(tmp_path):
    comps = (GaussianComponent(0.3, [0, 0, 0], np.eye(3) * 0.01), GaussianComponent(0.7, [1, 2, 0.5], np.eye(3) * 0.02))
    objs = [
        ObjectBelief("mug_0", "mug", [1.0, 2.0, 0.9], np.diag([0.01, 0.02, 0.03]), "tracked", 3.5, 4),
        ObjectBelief("plate_0", "plate", [0.0, 0.0, 0.0], None, "missing", None, 0),
        ObjectBelief("book_0", "book", [1.0, 2.0, 0.5], np.eye(3) * 0.02, p_seen=0.7, components=comps),
    ]
    b = BeliefState(objs, t=12.5)
    path = save_belief(b, tmp_path / "b.json")
    assert json.loads(path.read_text())["schema_version"] == SCHEMA_VERSION
    c = load_belief(path)
    assert c.ids == b.ids and c.t == 12.5
    for o in b.objects():
        p = c[o.id]
        np.testing.assert_array_equal(p.mean, o.mean)
        assert (p.cov is None) == (o.cov is None)
        if o.cov is not None:
            np.testing.assert_allclose(p.cov, o.cov)
        assert (p.status, p.last_seen, p.n_obs, p.p_seen) == (o.status, o.last_seen, o.n_obs, o.p_seen)
    assert [x.weight for x in c["book_0"].components] == [0.3, 0.7]


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d.pop("schema_version"), "schema_version"),
        (lambda d: d.update(schema_version=99), "schema_version"),
        (lambda d: d.update(objects={}), "objects"),
        (lambda d: d["objects"][0].pop("cls"), "cls"),
        (lambda d: d["objects"][0].update(mean=[1.0, "x", 2.0]), "mean"),
        (lambda d: d["objects"][0].update(mean=[1.0, 2.0]), "mean"),
        (lambda d: d["objects"][0].update(cov=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), "cov"),
        (lambda d: d["objects"][0].update(status="lost"), "status"),
        (lambda d: d["objects"][0].update(n_obs=-2), "n_obs"),
        (lambda d: d["objects"].append(dict(d["objects"][0])), "duplicate"),
        (lambda d: d.update(t="yesterday"), "'t'"),
    ],
)
def test_malformed_file_names_the_field(tmp_path, mutate, field):
    d = make_belief(["mug", "plate"], covs=0.1).to_dict()
    mutate(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(FormatError, match=field):
        load_belief(path)


def test_not_json(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(FormatError, match="not valid JSON"):
        load_belief(path)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(mean=[np.nan, 0, 0]), ValidationError, "mean of object 'a' must be finite"),
        (dict(mean=[np.inf, 0, 0]), ValidationError, "finite"),
        (dict(mean=[0, 0]), ValidationError, r"shape \(3\)"),
        (dict(mean=[0, 0, 0], cov=np.eye(2)), ValidationError, r"cov of object 'a' must have shape \(3, 3\)"),
        (dict(mean=[0, 0, 0], cov=-np.eye(3)), ValidationError, "positive definite"),
        (dict(mean=[0, 0, 0], status="gone"), ValidationError, "status"),
        (dict(mean=[0, 0, 0], p_seen=1.5), ValidationError, "p_seen"),
        (dict(mean="abc"), InputTypeError, "numeric"),
    ],
)
def test_object_validation(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        ObjectBelief("a", "mug", **kwargs)


def test_duplicate_ids_rejected():
    with pytest.raises(ValidationError, match="duplicate object id 'a'"):
        BeliefState([ObjectBelief("a", "mug", [0, 0, 0]), ObjectBelief("a", "cup", [1, 0, 0])])


def test_mixture_weights_must_sum_to_one():
    with pytest.raises(ValidationError, match="sum to 1"):
        ObjectBelief("a", "mug", [0, 0, 0], components=(GaussianComponent(0.5, [0, 0, 0]),))


def test_from_arrays_checks_lengths():
    with pytest.raises(ValidationError, match="positions must have shape"):
        BeliefState.from_arrays(["a", "b"], ["mug", "mug"], np.zeros((3, 3)))
    b = BeliefState.from_arrays(["a", "b"], ["mug", "cup"], np.ones((2, 3)), np.stack([np.eye(3)] * 2))
    assert b["b"].cls == "cup" and b["a"].cov is not None


def test_missing_key_message():
    b = make_belief(["mug"])
    with pytest.raises(KeyError, match="no object with id 'plate_0'"):
        b["plate_0"]


def test_copy_of_a_mixture_is_deep():
    comps = (GaussianComponent(0.4, [0, 0, 0], np.eye(3) * 0.01), GaussianComponent(0.6, [1, 0, 0], np.eye(3) * 0.02))
    o = ObjectBelief("a", "mug", [1, 0, 0], np.eye(3) * 0.02, p_seen=0.6, components=comps)
    c = o.copy()
    c.components[0].mean[0] = 9.0
    c.components[1].cov[0, 0] = 9.0
    assert o.components[0].mean[0] == 0.0 and o.components[1].cov[0, 0] == 0.02
    assert c.p_seen == 0.6 and c.components[1].weight == 0.6

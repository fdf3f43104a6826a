import numpy as np

from tmm_prob.association import BIG_COST, gated_assignment, min_cost_assignment


def test_min_cost_assignment_rectangular_and_empty():
    rows, cols = min_cost_assignment(np.array([[1.0, 5.0, 0.5], [2.0, 0.1, 9.0]]))
    assert rows.tolist() == [0, 1] and cols.tolist() == [2, 1]
    r, c = min_cost_assignment(np.zeros((0, 3)))
    assert r.size == c.size == 0


def test_gated_assignment_match_relocation_false_positive():
    inf = np.inf
    # det 0 matches object 0; det 1 is gated out of everything but object 1 is missing (cheap relocation);
    # det 2 is gated out and relocating either object there costs more than a false positive
    match = np.array([[1.0, inf], [inf, inf], [inf, inf]])
    reloc = np.array([[50.0, 3.0], [50.0, 3.0], [50.0, 30.0]])
    out = gated_assignment(match, reloc, false_positive_cost=10.0)
    assert [(a.detection, a.kind, a.target) for a in out] == [
        (0, "match", 0),
        (1, "relocation", 1),
        (2, "false_positive", None),
    ]


def test_shared_relocation_cost_and_shape_check():
    out = gated_assignment(np.array([[np.inf, np.inf]]), np.array([4.0, 3.0]), false_positive_cost=10.0)
    assert (out[0].kind, out[0].target) == ("relocation", 1)
    import pytest

    with pytest.raises(ValueError, match="relocation_cost must have shape"):
        gated_assignment(np.zeros((2, 2)), np.zeros(3), 1.0)


def test_gated_assignment_one_object_one_detection():
    # two detections compete for one object: the cheaper match wins, the other is a false positive
    out = gated_assignment(np.array([[2.0], [1.0]]), None, false_positive_cost=5.0)
    assert [(a.kind, a.target) for a in out] == [("false_positive", None), ("match", 0)]
    assert out[1].cost == 1.0


def test_gated_assignment_never_uses_big_cost():
    out = gated_assignment(np.full((2, 2), BIG_COST * 10), np.full(2, np.inf), false_positive_cost=np.array([1.0, 2.0]))
    assert [a.kind for a in out] == ["false_positive", "false_positive"]
    assert gated_assignment(np.zeros((0, 3)), None, 1.0) == []

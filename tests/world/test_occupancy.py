import numpy as np
import pytest

from tmm_prob.errors import FormatError, ValidationError
from tmm_prob.world.occupancy import OccupancyGrid, load_map, save_map


def make_grid(origin=(0.0, 0.0, 0.0)):
    occ = np.zeros((40, 60), dtype=bool)  # 2 m x 3 m at 5 cm
    occ[:, 30] = True  # a wall at x = 1.5 .. 1.55
    occ[10:20, 30] = False  # a doorway at y = 0.5 .. 1.0
    return OccupancyGrid(occ, 0.05, origin)


def test_world_cell_round_trip():
    g = make_grid(origin=(-1.0, 2.0, 0.0))
    cells = np.array([[0, 0], [59, 39], [10, 25]])
    xy = g.cell_to_world(cells)
    np.testing.assert_allclose(xy[0], [-0.975, 2.025])
    np.testing.assert_array_equal(g.world_to_cell(xy), cells)
    assert g.extent == pytest.approx((-1.0, 2.0, 2.0, 4.0))


def test_world_cell_with_rotated_origin():
    g = OccupancyGrid(np.zeros((10, 10), bool), 0.1, (1.0, 1.0, np.pi / 2))
    # cell (ix=2, iy=0) lies along the grid's x axis, which points to world +y
    np.testing.assert_allclose(g.cell_to_world([2, 0]), [1.0 - 0.05, 1.0 + 0.25])
    np.testing.assert_array_equal(g.world_to_cell(g.cell_to_world([[3, 7]])), [[3, 7]])


def brute_force_blocked(g, a, b):
    """Reference: dense sampling of one segment at a time."""
    out = []
    for p, q in zip(a, b):
        s = np.linspace(0, 1, 2000)[1:-1, None]
        pts = p + s * (q - p)
        cells = g.world_to_cell(pts)
        c0, c1 = g.world_to_cell(p), g.world_to_cell(q)
        keep = ~(np.all(cells == c0, axis=1) | np.all(cells == c1, axis=1))
        out.append(bool(g.is_blocked(pts[keep]).any()))
    return np.array(out)


def test_segments_blocked_matches_reference():
    g = make_grid()
    rng = np.random.default_rng(0)
    a = rng.uniform([0.05, 0.05], [2.95, 1.95], size=(300, 2))
    b = rng.uniform([0.05, 0.05], [2.95, 1.95], size=(300, 2))
    got = g.segments_blocked(a, b, chunk=64)
    ref = brute_force_blocked(g, a, b)
    # half-cell sampling can differ from dense sampling only on segments grazing a cell corner
    assert np.mean(got == ref) > 0.97
    assert got.any() and (~got).any()


def test_segments_blocked_simple_cases():
    g = make_grid()
    blocked = g.segments_blocked([[0.5, 1.5], [0.5, 0.75], [0.5, 1.5]], [[2.5, 1.5], [2.5, 0.75], [0.5, 1.8]])
    np.testing.assert_array_equal(blocked, [True, False, False])
    # leaving the map blocks
    assert g.segments_blocked([[0.5, 0.5]], [[0.5, 5.0]])[0]
    assert g.segments_blocked(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)
    with pytest.raises(ValidationError, match="start and end"):
        g.segments_blocked(np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(ValidationError, match="finite"):
        g.segments_blocked([[np.nan, 0]], [[1, 1]])


def test_inflate():
    g = make_grid()
    inf = g.inflate(0.1)
    assert inf.occupied.sum() > g.occupied.sum()
    assert inf.occupied[:, 28:33].any() and not inf.occupied[:, 0:20].any()
    assert g.inflate(0.0) is g


@pytest.mark.parametrize("fmt", ["pgm", "png"])
def test_map_server_round_trip(tmp_path, fmt):
    occ = np.zeros((20, 30), bool)
    occ[5, :] = True
    unknown = np.zeros_like(occ)
    unknown[15:, 20:] = True
    g = OccupancyGrid(occ, 0.1, (-1.5, 2.0, 0.0), unknown)
    path = save_map(g, tmp_path / "map.yaml", image_format=fmt)
    h = load_map(path)
    np.testing.assert_array_equal(h.occupied, g.occupied)
    np.testing.assert_array_equal(h.unknown, g.unknown)
    assert h.resolution == pytest.approx(0.1) and h.origin == pytest.approx(g.origin)


def _write_map(tmp_path, img, **meta):
    import cv2
    import yaml

    cv2.imwrite(str(tmp_path / "m.pgm"), img)
    d = {"image": "m.pgm", "resolution": 0.05, "origin": [0.0, 0.0, 0.0], "negate": 0,
         "occupied_thresh": 0.65, "free_thresh": 0.196}
    d.update(meta)
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(d))
    return tmp_path / "m.yaml"


def test_map_server_thresholds_negate_and_row_order(tmp_path):
    img = np.array([[0, 254, 128], [254, 254, 254]], dtype=np.uint8)  # top row = north
    g = load_map(_write_map(tmp_path, img))
    # row 0 of the image is the northern row, iy = 1
    assert g.occupied[1, 0] and not g.occupied[1, 1] and not g.occupied[0].any()
    assert g.unknown[1, 2]  # p = 0.498: between the thresholds
    g2 = load_map(_write_map(tmp_path, img, negate=1))
    # negated: p = value / 255, so 254 is occupied and 0 is free
    assert g2.occupied[0].all() and not g2.occupied[1, 0]


@pytest.mark.parametrize(
    "meta, match",
    [
        ({"resolution": -1}, "resolution"),
        ({"origin": [0, 0]}, "origin"),
        ({"negate": 3}, "negate"),
        ({"free_thresh": 0.9}, "free_thresh"),
        ({"image": "nothere.pgm"}, "cannot read map image"),
        ({"mode": "weird"}, "mode"),
    ],
)
def test_map_server_bad_fields(tmp_path, meta, match):
    path = _write_map(tmp_path, np.zeros((3, 3), np.uint8), **meta)
    with pytest.raises(FormatError, match=match):
        load_map(path)


def test_map_missing_field(tmp_path):
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\n")
    with pytest.raises(FormatError, match="'origin'"):
        load_map(tmp_path / "m.yaml")


def test_grid_validation():
    with pytest.raises(ValidationError, match="resolution"):
        OccupancyGrid(np.zeros((3, 3), bool), 0.0)
    with pytest.raises(ValidationError, match="2-D"):
        OccupancyGrid(np.zeros(3, bool), 0.1)
    with pytest.raises(ValidationError, match="unknown must have shape"):
        OccupancyGrid(np.zeros((3, 3), bool), 0.1, unknown=np.zeros((2, 2), bool))

"""Bounded memory on long streams: what the estimators and the human inferences keep does not grow with the run.

The README promises that memory and per-frame time "depend on the window, not on the run" (the factor
graph closes its ISAM2 window every ``window_frames`` frames or ``max_window_factors`` factors), and the
human inference keeps bounded histories: at most ``max_history_samples`` trajectory samples, the
robot's views of the last ``RobotViewMemory.horizon_s`` seconds and ``TrackParams.max_history`` track
states.  ``benchmarks/bench_factor_graph.py`` checks the RSS of one estimator over an hour;
``benchmarks/bench_long_run.py`` the whole pipeline.  This test checks the same promise on data
structures, deterministically: a seeded 400 s stream (robot frames at 1 Hz from a synthetic camera,
objects relocated every 30 s, a person seen every 2 s with a longer gap every 40 s) through both
robot estimators and both human inferences, with every bound checked at every frame and the whole
retained state (the bytes of every array and container reachable from each pipeline) compared between
the middle and the end of the stream.
"""

from __future__ import annotations

import sys
import types
from collections import deque

import numpy as np
import pytest

from tmm_prob.belief import BeliefState, ObjectBelief
from tmm_prob.estimators.deterministic import DeterministicEstimator
from tmm_prob.estimators.synthetic import SyntheticCamera, SyntheticSensorParams, look_at
from tmm_prob.human.deterministic import DeterministicHumanBelief
from tmm_prob.human.inference import HumanBeliefInference, HumanInferenceParams
from tmm_prob.human.prism import PrismParams
from tmm_prob.human.tracking import TrackParams

from .human.conftest import sighting, two_rooms

pytest.importorskip("gtsam")
from tmm_prob.estimators.factor_graph import FactorGraphEstimator, FactorGraphParams

DURATION_S = 400.0
RATE_HZ = 1.0
CLASSES = ["mug", "mug", "book", "plate", "bowl", "cup", "knife", "towel"]
WAYPOINTS = np.array([[1.0, 1.0], [3.0, 3.0], [5.0, 2.0], [7.0, 1.0], [6.5, 3.2], [2.0, 2.0]])
# small bounds, so that the stream reaches every one of them well before its middle
PARAMS = HumanInferenceParams(max_history_samples=300, track=TrackParams(max_history=40), gaze_hypotheses=8,
                              prism=PrismParams(n_paths=2, max_places=8))
ROBOT_PARAMS = FactorGraphParams(detection_area50_px=0.0, window_frames=10, retro_memory_size=5)
SIZE_EVERY = 4  # frames between two measures of the retained bytes (the walk costs ~20 ms)


def retained_bytes(root) -> int:
    """Bytes of every array (``nbytes`` of the owning array, once) and Python object reachable from ``root``.

    Follows instance ``__dict__``s, dicts, lists, tuples, sets and deques; does not enter classes,
    modules or functions.  Objects of compiled extensions (GTSAM's ISAM2) count their wrapper only:
    their size is checked through ``graph_size()``.
    """
    seen: set[int] = set()
    stack = [root]
    total = 0
    skip = (type, types.ModuleType, types.FunctionType, types.BuiltinFunctionType, types.MethodType)
    while stack:
        o = stack.pop()
        if id(o) in seen or isinstance(o, skip):
            continue
        seen.add(id(o))
        if isinstance(o, np.ndarray):
            if isinstance(o.base, np.ndarray):  # a view: count the array that owns the memory
                stack.append(o.base)
                continue
            total += o.nbytes
            if o.dtype == object:
                stack.extend(o.ravel().tolist())
            continue
        total += sys.getsizeof(o)
        if isinstance(o, dict):
            stack.extend(o.keys())
            stack.extend(o.values())
        elif isinstance(o, (list, tuple, set, frozenset, deque)):
            stack.extend(o)
        d = getattr(o, "__dict__", None)
        if isinstance(d, dict):
            stack.append(d)
        for name in getattr(type(o), "__slots__", ()):
            if hasattr(o, name):
                stack.append(getattr(o, name))
    return total


def _person(t: float):
    """A person walking round the waypoints, 6 s per leg; (floor xy, yaw)."""
    seg = (t / 6.0) % len(WAYPOINTS)
    i, f = int(seg), seg % 1.0
    a, b = WAYPOINTS[i], WAYPOINTS[(i + 1) % len(WAYPOINTS)]
    d = b - a
    return a + f * d, float(np.arctan2(d[1], d[0]))


def _bounds_hold(name, h, robot):
    """Every bounded structure of one human pipeline and its robot estimator is within its bound now."""
    n_obj = len(CLASSES)
    if isinstance(h, HumanBeliefInference):
        assert h._hist_n == sum(len(part[0]) for part in h._hist)
        assert h._hist_n <= PARAMS.max_history_samples or len(h._hist) == 1, (name, h._hist_n)
        views = list(h.views._views)
        assert not views or views[-1][0] - views[0][0] <= h.views.horizon_s, name
        assert len(h.views) <= h.views.horizon_s * RATE_HZ + 1, (name, len(h.views))
        factors, landmarks = h.estimator.graph_size()  # the person's own factor graph
        assert factors < h.estimator.params.max_window_factors and landmarks <= n_obj, name
    for q in (h.track._hist_t, h.track._hist_x, h.track._hist_P, h.track._hist_F, h.track._hist_Q):
        assert len(q) <= PARAMS.track.max_history, name
    if isinstance(robot, FactorGraphEstimator):
        factors, landmarks = robot.graph_size()
        assert factors < ROBOT_PARAMS.max_window_factors and landmarks <= n_obj
        assert robot._window.frames < ROBOT_PARAMS.window_frames
        for items in robot._unexplained.values():
            assert len(items) <= ROBOT_PARAMS.retro_memory_size + 2 * len(CLASSES)  # pruned each frame


@pytest.fixture(scope="module")
def stream():
    """Run the stream once; the retained bytes of each pipeline every ``SIZE_EVERY`` frames, and the pipelines."""
    flat = two_rooms()
    rng = np.random.default_rng(0)
    truth = np.column_stack([rng.uniform(0.5, 7.5, 8), rng.uniform(0.5, 3.5, 8), rng.uniform(0.4, 1.0, 8)])
    init = BeliefState([ObjectBelief(f"{c}_{k}", c, p, np.eye(3) * 0.03**2)
                        for k, (c, p) in enumerate(zip(CLASSES, truth))], t=0.0)
    fg, det = FactorGraphEstimator(ROBOT_PARAMS), DeterministicEstimator()
    fg.initialize(init)
    det.initialize(init)
    pipelines = {"probabilistic": (HumanBeliefInference(fg, flat, PARAMS), fg),
                 "deterministic": (DeterministicHumanBelief(det, flat, PARAMS), det)}
    for h, _ in pipelines.values():
        h.initialize(init)
    cam = SyntheticCamera(SyntheticSensorParams(false_positives_per_frame=0.3), CLASSES, np.random.default_rng(1))
    sizes = {name: [] for name in pipelines}
    n = int(DURATION_S * RATE_HZ)
    for k in range(n):
        t = (k + 1) / RATE_HZ
        if k and k % 30 == 0:  # someone moves an object
            truth[(k // 30) % len(CLASSES)] = [rng.uniform(0.5, 7.5), rng.uniform(0.5, 3.5), rng.uniform(0.4, 1.0)]
        a = 0.1 * k
        T = look_at(np.array([4.0 + 3.0 * np.cos(a), 2.0 + 1.5 * np.sin(a), 1.3]), np.array([4.0, 2.0, 0.7]))
        obs, sv = cam.observe(truth, T, t)
        for name, (h, robot) in pipelines.items():
            h.observe_robot(robot.update(obs, t, sv), sv)
        if k % 2 == 0 and t % 40.0 > 10.0:  # a sighting every 2 s, none for 10 s every 40 s
            xy, yaw = _person(t)
            for h, _ in pipelines.values():
                h.on_sighting(sighting(t, xy, yaw))
        for name, (h, robot) in pipelines.items():
            _bounds_hold(name, h, robot)
            if k % SIZE_EVERY == 0:
                sizes[name].append(retained_bytes(h))
    return sizes, pipelines


def test_every_bounded_history_reached_its_bound(stream):
    """The stream is long enough to fill the histories: otherwise the bounds below are not exercised."""
    _, pipelines = stream
    h, fg = pipelines["probabilistic"]
    assert h._hist_n > 0.8 * PARAMS.max_history_samples
    assert len(h.views) >= h.views.horizon_s * RATE_HZ
    assert len(h.track._hist_t) == PARAMS.track.max_history
    assert fg.stats["windows_closed"] >= DURATION_S * RATE_HZ / ROBOT_PARAMS.window_frames - 1
    assert fg.stats["relocations"] + fg.stats["retro_relocations"] > 0 and fg.stats["false_positives"] > 0
    assert h.stats["sighting_accepted"] > 100 and h.stats["prism_gaps"] > 0 and h.stats["moves_detected"] > 0


@pytest.mark.parametrize("name", ["probabilistic", "deterministic"])
def test_retained_state_does_not_grow_with_the_stream(stream, name):
    """Once the histories are full (by the middle of the stream), what is kept stays within 10 % of the
    middle's largest size, and grows by less than 1 kB per minute from the middle to the end."""
    sizes = np.array(stream[0][name], dtype=float)
    half = len(sizes) // 2
    first, second = sizes[:half], sizes[half:]
    assert second.max() <= 1.10 * first[half // 2:].max(), (first[half // 2:].max(), second.max())
    minutes = np.arange(len(second)) * SIZE_EVERY / RATE_HZ / 60.0
    slope = np.polyfit(minutes, second, 1)[0]  # bytes per minute
    assert slope < 1024.0, slope


def test_retained_bytes_sees_growth():
    """The measure itself: a list that keeps arrays grows it; dropping them shrinks it back."""

    class Holder:
        def __init__(self):
            self.items = []
            self.view = None

    h = Holder()
    base = retained_bytes(h)
    h.items.extend(np.zeros(1000) for _ in range(10))
    assert retained_bytes(h) >= base + 10 * 8000
    big = np.zeros(10_000)
    h.view = big[:10]  # a view keeps its owner alive: counted in full, once
    h.items.append(big[10:20])
    assert retained_bytes(h) >= base + 10 * 8000 + 80_000
    assert retained_bytes(h) < base + 10 * 8000 + 2 * 80_000
    h.items.clear()
    h.view = None
    assert retained_bytes(h) < base + 1000

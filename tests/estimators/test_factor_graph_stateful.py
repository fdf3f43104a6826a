"""Stateful property test of the factor-graph estimator: any interleaving of good frames, relocations,
out-of-order frames and bad input leaves a finite belief with symmetric PSD covariances.

``FactorGraphEstimator.update`` documents bad detections as skipped and counted (never raised on), a
bad ``t`` as skipping the frame and a bad sensor view as disabling negative information; the rules
below check exactly that, and the invariants check the belief after every step.  The last tests take
edge inputs of the same documented kinds one at a time and name the counter each is skipped under.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from tmm_prob.estimators import FactorGraphEstimator, FactorGraphParams
from tmm_prob.estimators.synthetic import SyntheticCamera, SyntheticSensorParams, look_at
from tmm_prob.observation import Observation, SensorView

from ..conftest import make_belief

CLASSES = ["mug", "mug", "plate", "plate", "book", "bowl"]
POSITIONS = np.array([[1.0, 1.0, 0.8], [4.5, 1.2, 0.8], [2.0, 3.5, 0.75], [5.0, 4.0, 0.9], [3.0, 2.5, 0.4],
                      [1.5, 4.2, 1.0]])
ROOM_LO, ROOM_HI = np.array([0.3, 0.3, 0.3]), np.array([5.7, 4.7, 1.2])
VIEWPOINTS = [np.array(p) for p in ([0.2, 0.2, 1.4], [5.8, 0.2, 1.4], [5.8, 4.8, 1.4], [0.2, 4.8, 1.4],
                                    [3.0, 0.2, 1.6])]
CENTRE = np.array([3.0, 2.5, 0.7])
SKIP_KEYS_PER_DETECTION = ("skipped_not_observation", "skipped_nan", "skipped_unknown_class", "skipped_bad_cov",
                           "skipped_bad_range", "skipped_bad_pose", "skipped_bad_pose_cov", "skipped_bad_n_points")


def _skipped(stats) -> int:
    return sum(int(stats[k]) for k in SKIP_KEYS_PER_DETECTION)


def _camera_obs(cls: str, x_world: np.ndarray, T: np.ndarray, **overrides) -> Observation:
    """A clean camera observation of a world point seen from ``T``; ``overrides`` replace fields (to break one)."""
    pc = T[:3, :3].T @ (np.asarray(x_world, float) - T[:3, 3])
    fields = {"cls": cls, "mean": np.asarray(x_world, float), "cov": np.eye(3) * 1e-4, "point_cam": pc,
              "cov_cam": np.eye(3) * 1e-4, "T_world_cam": T.copy(), "pose_cov": np.eye(6) * 1e-6, "n_points": 400}
    fields.update(overrides)
    return Observation(**fields)


def _non_rigid(T: np.ndarray) -> np.ndarray:
    bad = T.copy()
    bad[:3, :3] *= 2.0
    return bad


NAN_OR_INF = st.sampled_from([np.nan, np.inf, -np.inf])
# (name, factory(T, x_world, bad_value) -> bad entry); every one must be skipped and counted once
BAD_KINDS = {
    "non-finite mean": lambda T, x, v: Observation("mug", np.array([v, x[1], x[2]]), np.eye(3) * 1e-4),
    "mean of shape (2,)": lambda T, x, v: Observation("mug", x[:2].copy(), np.eye(3) * 1e-4),
    "mean of shape (4,)": lambda T, x, v: Observation("mug", np.append(x, 1.0), np.eye(3) * 1e-4),
    "mean too large for a float": lambda T, x, v: Observation("mug", [10**400, x[1], x[2]], np.eye(3) * 1e-4),
    "non-finite point_cam": lambda T, x, v: _camera_obs("mug", x, T, point_cam=np.array([0.0, v, 2.0])),
    "point_cam of shape (2,)": lambda T, x, v: _camera_obs("mug", x, T, point_cam=np.array([0.0, 2.0])),
    "point_cam behind the camera": lambda T, x, v: _camera_obs("mug", x, T, point_cam=np.array([0.0, 0.1, -2.0])),
    "point_cam at the camera": lambda T, x, v: _camera_obs("mug", x, T, point_cam=np.zeros(3)),
    "point_cam a string": lambda T, x, v: _camera_obs("mug", x, T, point_cam="x"),
    "indefinite cov": lambda T, x, v: Observation("plate", x, np.diag([1e-4, -1e-4, 1e-4])),
    "asymmetric cov": lambda T, x, v: Observation("plate", x, np.array([[1e-4, 1.0, 0], [0, 1e-4, 0], [0, 0, 1e-4]])),
    "singular cov": lambda T, x, v: Observation("plate", x, np.zeros((3, 3))),
    "non-finite cov": lambda T, x, v: Observation("plate", x, np.diag([v, 1e-4, 1e-4])),
    "cov of shape (3,)": lambda T, x, v: Observation("plate", x, np.ones(3) * 1e-4),
    "cov None": lambda T, x, v: Observation("plate", x, None),
    "cov a string": lambda T, x, v: Observation("plate", x, "1e-4 I"),
    "cov of shape (2, 2)": lambda T, x, v: Observation("plate", x, np.eye(2) * 1e-4),
    "cov of shape (4, 4)": lambda T, x, v: Observation("plate", x, np.eye(4) * 1e-4),
    "indefinite cov_cam": lambda T, x, v: _camera_obs("plate", x, T, cov_cam=-np.eye(3) * 1e-4),
    "cov_cam of shape (2, 2)": lambda T, x, v: _camera_obs("plate", x, T, cov_cam=np.eye(2) * 1e-4),
    "non-finite cov_cam": lambda T, x, v: _camera_obs("plate", x, T, cov_cam=np.diag([1e-4, v, 1e-4])),
    "cov_cam a string": lambda T, x, v: _camera_obs("plate", x, T, cov_cam="x"),
    "non-rigid pose": lambda T, x, v: _camera_obs("book", x, T, T_world_cam=_non_rigid(T)),
    "non-finite pose": lambda T, x, v: _camera_obs("book", x, T, T_world_cam=np.full((4, 4), v)),
    "pose of shape (3, 3)": lambda T, x, v: _camera_obs("book", x, T, T_world_cam=np.eye(3)),
    "indefinite pose_cov": lambda T, x, v: _camera_obs("book", x, T, pose_cov=-np.eye(6)),
    "pose_cov of shape (3, 3)": lambda T, x, v: _camera_obs("book", x, T, pose_cov=np.eye(3)),
    "non-finite n_points": lambda T, x, v: _camera_obs("bowl", x, T, n_points=v),
    "negative n_points": lambda T, x, v: _camera_obs("bowl", x, T, n_points=-1),
    "unknown class": lambda T, x, v: Observation("giraffe", x, np.eye(3) * 1e-4),
    "class None": lambda T, x, v: Observation(None, x, np.eye(3) * 1e-4),
    "class a list": lambda T, x, v: Observation(["mug"], x, np.eye(3) * 1e-4),
    "not an Observation (None)": lambda T, x, v: None,
    "not an Observation (str)": lambda T, x, v: "mug at the sink",
    "not an Observation (dict)": lambda T, x, v: {"cls": "mug", "mean": x, "cov": np.eye(3)},
}
BAD_TIMES = [float("nan"), float("inf"), -float("inf"), None, "soon"]


def _bad_sensor(sv: SensorView, kind: str):
    if kind == "depth of the wrong shape":
        return SensorView(sv.camera, sv.T_world_cam, sv.pose_cov, sv.depth[:10], sv.max_range_m)
    if kind == "non-rigid pose":
        return SensorView(sv.camera, _non_rigid(sv.T_world_cam), sv.pose_cov, sv.depth, sv.max_range_m)
    if kind == "non-finite pose":
        return SensorView(sv.camera, np.full((4, 4), np.nan), sv.pose_cov, sv.depth, sv.max_range_m)
    if kind == "non-finite range":
        return SensorView(sv.camera, sv.T_world_cam, sv.pose_cov, sv.depth, float("nan"))
    if kind == "negative range":
        return SensorView(sv.camera, sv.T_world_cam, sv.pose_cov, sv.depth, -1.0)
    if kind == "non-numeric range":
        return SensorView(sv.camera, sv.T_world_cam, sv.pose_cov, sv.depth, "far")
    if kind == "non-numeric pose":
        return SensorView(sv.camera, "identity", sv.pose_cov, sv.depth, sv.max_range_m)
    if kind == "camera None":
        return SensorView(None, sv.T_world_cam, sv.pose_cov, sv.depth, sv.max_range_m)
    return "not a sensor view"


class FactorGraphMachine(RuleBasedStateMachine):
    """A room of six objects watched from a few viewpoints; objects may be moved between frames."""

    @initialize(seed=st.integers(0, 2**16))
    def setup(self, seed):
        self.truth = POSITIONS.copy()
        self.est = FactorGraphEstimator(FactorGraphParams(detection_area50_px=0.0, window_frames=4))
        self.est.initialize(make_belief(CLASSES, positions=self.truth, covs=0.05))
        self.ids = list(self.est.belief().ids)
        self.cam = SyntheticCamera(SyntheticSensorParams(), CLASSES, np.random.default_rng(seed))
        self.t = 0.0  # the clock of the stream
        self.t_max = None  # the latest time fed to the estimator

    def _frame(self, view, seed, t):
        self.cam.rng = np.random.default_rng(seed)
        T = look_at(VIEWPOINTS[view], CENTRE + np.random.default_rng(seed).normal(0, 0.5, 3) * [1, 1, 0.2])
        return self.cam.observe(self.truth, T, t)

    def _advance(self, dt):
        self.t += dt
        return self._fed(self.t)

    def _fed(self, t):
        self.t_max = t if self.t_max is None else max(self.t_max, t)
        return t

    def _check_good(self, r, n):
        assert len(r.assignments) == n
        kinds = [k for _, k in r.assignments]
        assert "skipped" not in kinds, r.assignments  # clean input is never skipped
        assert set(kinds) <= {"match", "relocation", "false_positive"}
        assert all((oid is None) == (k == "false_positive") for oid, k in r.assignments)

    # ------------------------------------------------------------------ good input
    @rule(view=st.integers(0, len(VIEWPOINTS) - 1), seed=st.integers(0, 2**16), dt=st.floats(0.05, 2.0),
          with_sensor=st.booleans())
    def camera_frame(self, view, seed, dt, with_sensor):
        t = self._advance(dt)
        obs, sv = self._frame(view, seed, t)
        self._check_good(self.est.update(obs, t, sv if with_sensor else None), len(obs))

    @rule(which=st.lists(st.integers(0, len(CLASSES) - 1), max_size=4, unique=True), seed=st.integers(0, 2**16),
          dt=st.floats(0.05, 2.0))
    def world_frame(self, which, seed, dt):
        rng = np.random.default_rng(seed)
        t = self._advance(dt)
        obs = [Observation(CLASSES[k], self.truth[k] + rng.normal(0, 0.01, 3), np.eye(3) * 1e-4, t=t) for k in which]
        self._check_good(self.est.update(obs, t), len(obs))

    @rule(k=st.integers(0, len(CLASSES) - 1),
          to=st.tuples(*(st.floats(float(lo), float(hi)) for lo, hi in zip(ROOM_LO, ROOM_HI))))
    def move_object(self, k, to):
        """The person moves an object: later frames see it at its new place (or miss it at the old one)."""
        self.truth[k] = np.array(to)

    @rule(k=st.integers(0, len(CLASSES) - 1), n=st.integers(1, 4), dt=st.floats(0.05, 1.0))
    def seen_at_the_moved_location(self, k, n, dt):
        for _ in range(n):
            t = self._advance(dt)
            self._check_good(self.est.update([Observation(CLASSES[k], self.truth[k].copy(), np.eye(3) * 1e-4)], t), 1)

    @rule(view=st.integers(0, len(VIEWPOINTS) - 1), seed=st.integers(0, 2**16), back=st.floats(0.01, 30.0))
    def out_of_order_frame(self, view, seed, back):
        """A frame stamped before the latest one is fused (no error); the belief's time does not go back."""
        t = self._fed(self.t - back)
        obs, sv = self._frame(view, seed, t)
        self._check_good(self.est.update(obs, t, sv), len(obs))
        assert self.est.belief().t == pytest.approx(self.t_max)

    # ------------------------------------------------------------------ bad input
    @rule(kinds=st.lists(st.sampled_from(sorted(BAD_KINDS)), min_size=1, max_size=5), v=NAN_OR_INF,
          view=st.integers(0, len(VIEWPOINTS) - 1), seed=st.integers(0, 2**16), dt=st.floats(0.05, 2.0),
          data=st.data())
    def frame_with_bad_detections(self, kinds, v, view, seed, dt, data):
        t = self._advance(dt)
        good, sv = self._frame(view, seed, t)
        T = np.asarray(sv.T_world_cam)
        bad = [BAD_KINDS[name](T, self.truth[k % len(CLASSES)].copy(), v) for k, name in enumerate(kinds)]
        order = data.draw(st.permutations(range(len(good) + len(bad))), label="order")
        frame = [(good + bad)[i] for i in order]
        is_bad = [i >= len(good) for i in order]
        before = _skipped(self.est.stats)
        r = self.est.update(frame, t, sv)  # documented: skipped and counted, never raised on
        assert _skipped(self.est.stats) - before == len(bad)
        for (oid, kind), b in zip(r.assignments, is_bad):
            if b:
                assert (oid, kind) == (None, "skipped")
            else:
                assert kind in {"match", "relocation", "false_positive"}

    @rule(t_bad=st.sampled_from(BAD_TIMES), view=st.integers(0, len(VIEWPOINTS) - 1), seed=st.integers(0, 2**16))
    def frame_with_bad_time(self, t_bad, view, seed):
        obs, sv = self._frame(view, seed, self.t)
        before = self.est.belief()
        n_bad_time = self.est.stats["skipped_bad_time"]
        r = self.est.update(obs, t_bad, sv)  # documented: a bad t skips the whole frame
        assert r.assignments == [(None, "skipped")] * len(obs)
        assert self.est.stats["skipped_bad_time"] == n_bad_time + 1
        after = self.est.belief()
        for oid in self.ids:
            np.testing.assert_array_equal(after[oid].mean, before[oid].mean)
            np.testing.assert_array_equal(after[oid].cov, before[oid].cov)

    @rule(kind=st.sampled_from(["depth of the wrong shape", "non-rigid pose", "non-finite pose", "non-finite range",
                                "negative range", "non-numeric range", "non-numeric pose", "camera None",
                                "not a sensor view"]),
          view=st.integers(0, len(VIEWPOINTS) - 1), seed=st.integers(0, 2**16), dt=st.floats(0.05, 2.0))
    def frame_with_bad_sensor(self, kind, view, seed, dt):
        t = self._advance(dt)
        obs, sv = self._frame(view, seed, t)
        n = self.est.stats["skipped_bad_sensor"]
        missed = self.est.stats["missed_detections"]
        self._check_good(self.est.update(obs, t, _bad_sensor(sv, kind)), len(obs))  # documented: no negative info
        assert self.est.stats["skipped_bad_sensor"] == n + 1
        assert self.est.stats["missed_detections"] == missed

    @precondition(lambda self: self.est.stats["frames"] > 0)
    @rule()
    def empty_frame(self):
        t = self._advance(0.1)
        assert self.est.update([], t).assignments == []

    # ------------------------------------------------------------------ invariants
    @invariant()
    def belief_is_finite_with_symmetric_psd_covariances(self):
        b = self.est.belief()
        assert list(b.ids) == self.ids
        for o in b.objects():
            assert o.mean.shape == (3,) and np.all(np.isfinite(o.mean)), (o.id, o.mean)
            C = o.cov
            assert C.shape == (3, 3) and np.all(np.isfinite(C)), (o.id, C)
            np.testing.assert_allclose(C, C.T, rtol=1e-9, atol=1e-15)
            assert np.linalg.eigvalsh(C).min() >= -1e-9, (o.id, np.linalg.eigvalsh(C))
            assert o.status in {"tracked", "missing"}
            p = self.est.existence(o.id)
            assert 0.0 <= p <= 1.0

    @invariant()
    def window_stays_within_its_bounds(self):
        factors, landmarks = self.est.graph_size()  # a window that reaches its bound is closed in the same update
        assert landmarks <= len(CLASSES) and factors < self.est.params.max_window_factors


# Seeded (derandomize) so that the suite is repeatable; no shrinking, which takes minutes with these steps
# (a failing run of at most 15 steps is printed in full and reads well enough).
FactorGraphMachine.TestCase.settings = settings(
    max_examples=30, stateful_step_count=15, deadline=None, derandomize=True,
    phases=[Phase.explicit, Phase.reuse, Phase.generate], suppress_health_check=[HealthCheck.too_slow],
)
TestFactorGraphStateful = FactorGraphMachine.TestCase


# ---------------------------------------------------------------- edge inputs, one at a time
def _estimator():
    est = FactorGraphEstimator(FactorGraphParams(detection_area50_px=0.0))
    est.initialize(make_belief(CLASSES, positions=POSITIONS, covs=0.05))
    return est


_T0 = look_at(VIEWPOINTS[0], CENTRE)
#: name -> (observation, the counter it is skipped under)
EDGE_INPUTS = {
    # a covariance that does not convert to numbers is not symmetric positive definite
    "cov a string": (Observation("mug", POSITIONS[0].copy(), "1e-4 I"), "skipped_bad_cov"),
    "cov an object": (Observation("mug", POSITIONS[0].copy(), object()), "skipped_bad_cov"),
    "cov_cam a string": (_camera_obs("mug", POSITIONS[0], _T0, cov_cam="x"), "skipped_bad_cov"),
    "cov_cam an object": (_camera_obs("mug", POSITIONS[0], _T0, cov_cam=object()), "skipped_bad_cov"),
    "point_cam a string": (_camera_obs("mug", POSITIONS[0], _T0, point_cam="x"), "skipped_nan"),
    "point_cam an object": (_camera_obs("mug", POSITIONS[0], _T0, point_cam=object()), "skipped_nan"),
    # a square positive-definite covariance of another size than (3, 3)
    "cov of shape (2, 2)": (Observation("plate", POSITIONS[2].copy(), np.eye(2) * 1e-4), "skipped_bad_cov"),
    "cov of shape (4, 4)": (Observation("plate", POSITIONS[2].copy(), np.eye(4) * 1e-4), "skipped_bad_cov"),
    "cov of shape (1, 1)": (Observation("plate", POSITIONS[2].copy(), np.eye(1) * 1e-4), "skipped_bad_cov"),
    "cov_cam of shape (4, 4)": (_camera_obs("mug", POSITIONS[0], _T0, cov_cam=np.eye(4) * 1e-4), "skipped_bad_cov"),
    # an unhashable class is an unknown class
    "class a list": (Observation(["mug"], POSITIONS[0].copy(), np.eye(3) * 1e-4), "skipped_unknown_class"),
    "class an array": (Observation(np.array(["mug"]), POSITIONS[0].copy(), np.eye(3) * 1e-4),
                       "skipped_unknown_class"),
    # n_points feeds the learned image area of the object: a non-finite one would make it NaN
    "n_points inf": (_camera_obs("mug", POSITIONS[0], _T0, n_points=float("inf")), "skipped_bad_n_points"),
    "n_points nan": (_camera_obs("mug", POSITIONS[0], _T0, n_points=float("nan")), "skipped_bad_n_points"),
    "n_points negative": (_camera_obs("mug", POSITIONS[0], _T0, n_points=-5), "skipped_bad_n_points"),
    "n_points a string": (_camera_obs("mug", POSITIONS[0], _T0, n_points="400"), "skipped_bad_n_points"),
    "n_points None": (_camera_obs("mug", POSITIONS[0], _T0, n_points=None), "skipped_bad_n_points"),
    "n_points so large the area overflows": (_camera_obs("plate", POSITIONS[3], _T0, n_points=1.7e308),
                                             "skipped_bad_n_points"),  # 6.1 m deep: n z² overflows
    # numbers too large for a float
    "mean too large for a float": (Observation("mug", [10**400, 1.0, 0.8], np.eye(3) * 1e-4), "skipped_nan"),
    "cov too large for a float": (Observation("mug", POSITIONS[0].copy(), [[10**400, 0, 0], [0, 1, 0], [0, 0, 1]]),
                                  "skipped_bad_cov"),
    "pose too large for a float": (_camera_obs("mug", POSITIONS[0], _T0, T_world_cam=[[10**400] * 4] * 4),
                                   "skipped_bad_pose"),
}


@pytest.mark.parametrize("obs, key", list(EDGE_INPUTS.values()), ids=list(EDGE_INPUTS))
def test_edge_inputs_are_skipped_and_counted(obs, key):
    """What the docs promise for these inputs: skipped, counted once under ``key``, the map untouched."""
    est = _estimator()
    before = est.belief()
    r = est.update([obs], 1.0)
    assert r.assignments == [(None, "skipped")]
    assert _skipped(est.stats) == 1 and est.stats[key] == 1
    after = est.belief()
    for oid in after:
        np.testing.assert_array_equal(after[oid].mean, before[oid].mean)


@pytest.mark.parametrize("scale", [1e100, 1e200, 1e300])
def test_a_huge_but_valid_covariance_is_used_not_raised_on(scale):
    """Symmetric positive definite, only large: a detection that carries almost no information, not bad input."""
    est = _estimator()
    r = est.update([Observation("mug", POSITIONS[0].copy(), np.eye(3) * scale)], 1.0)
    assert r.assignments[0][1] in {"match", "false_positive"} and _skipped(est.stats) == 0
    for o in est.belief().objects():
        assert np.all(np.isfinite(o.mean)) and np.all(np.isfinite(o.cov))


@pytest.mark.parametrize("kind", ["camera None", "non-numeric pose", "non-numeric range"])
def test_unusable_sensor_view_is_counted_and_the_frame_still_used(kind):
    est = _estimator()
    good, sv = SyntheticCamera(SyntheticSensorParams(), CLASSES, np.random.default_rng(3)).observe(POSITIONS, _T0, 1.0)
    assert good
    r = est.update(good, 1.0, _bad_sensor(sv, kind))
    assert est.stats["skipped_bad_sensor"] == 1 and est.stats["missed_detections"] == 0
    assert _skipped(est.stats) == 0 and "skipped" not in [k for _, k in r.assignments]

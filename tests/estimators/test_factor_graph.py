"""The GTSAM factor-graph estimator: reference solutions, association, negative information, bad input, growth."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from tmm_prob.belief import BeliefState, ObjectBelief
from tmm_prob.errors import InputTypeError, NotInitializedError, ValidationError
from tmm_prob.estimators import Estimator, FactorGraphEstimator, FactorGraphParams
from tmm_prob.estimators.synthetic import SyntheticCamera, SyntheticSensorParams, look_at
from tmm_prob.observation import Observation, SensorView
from tmm_prob.world.geometry import CameraIntrinsics

from ..conftest import make_belief


def world_obs(cls, xyz, sigma=0.01):
    return Observation(cls, np.asarray(xyz, float), np.eye(3) * sigma**2)


def camera_obs(cls, point_cam, T=None, sigma=0.01, pose_cov=None):
    T = np.eye(4) if T is None else T
    pc = np.asarray(point_cam, float)
    mean = T[:3, :3] @ pc + T[:3, 3]
    return Observation(cls, mean, np.eye(3) * sigma**2, point_cam=pc, cov_cam=np.eye(3) * sigma**2,
                       T_world_cam=T, pose_cov=np.eye(6) * 1e-6 if pose_cov is None else pose_cov)


def small_estimator(**kw):
    kw.setdefault("detection_area50_px", 0.0)  # a constant recall (0.9) unless a test asks otherwise
    b = make_belief(["mug", "mug", "plate"], positions=[[0.0, 0.0, 2.0], [2.0, 0.0, 2.0], [5.0, 5.0, 1.0]], covs=0.05)
    est = FactorGraphEstimator(FactorGraphParams(**kw))
    est.initialize(b)
    return est


# ---------------------------------------------------------------- protocol and validation
def test_satisfies_protocol_and_requires_initialize():
    est = FactorGraphEstimator()
    assert isinstance(est, Estimator)
    with pytest.raises(NotInitializedError, match="initialize"):
        est.belief()
    with pytest.raises(NotInitializedError):
        est.update([], 0.0)
    with pytest.raises(NotInitializedError):
        est.covariance("mug_0")


def test_params_and_inputs_are_validated():
    with pytest.raises(ValidationError, match="bearing_sigma_rad"):
        FactorGraphParams(bearing_sigma_rad=0.0)
    with pytest.raises(ValidationError, match="gate_probability"):
        FactorGraphParams(gate_probability=1.0)
    with pytest.raises(ValidationError, match="window_frames"):
        FactorGraphParams(window_frames=0)
    with pytest.raises(InputTypeError, match="params"):
        FactorGraphEstimator({"bearing_sigma_rad": 0.1})
    with pytest.raises(InputTypeError, match="BeliefState"):
        FactorGraphEstimator().initialize([1, 2])
    est = small_estimator()
    with pytest.raises(InputTypeError, match="sequence of Observation"):
        est.update(world_obs("mug", [0, 0, 2]), 1.0)
    with pytest.raises(KeyError, match="nope"):
        est.covariance("nope")


# ---------------------------------------------------------------- reference solutions
def test_world_observations_reproduce_the_kalman_update_exactly():
    """Prior N(m0, S0) and world observations N(z_k, R_k): the posterior is the information-form sum."""
    m0 = np.array([1.0, 2.0, 0.5])
    S0 = np.diag([0.04, 0.09, 0.01])
    est = FactorGraphEstimator(FactorGraphParams(observation_bias_sigma_m=0.0, window_frames=3))
    est.initialize(BeliefState([ObjectBelief("cup_0", "cup", m0, S0)]))
    rng = np.random.default_rng(3)
    info, vec = np.linalg.inv(S0), np.linalg.inv(S0) @ m0
    for k in range(7):  # crosses two window boundaries: world observations add no poses, so use max factors too
        z = m0 + rng.normal(0, 0.05, 3)
        A = rng.normal(size=(3, 3))
        R = A @ A.T * 1e-3 + np.eye(3) * 1e-3
        r = est.update([Observation("cup", z, R)], t=float(k))  # sensor=None: no negative information
        assert r.assignments == [("cup_0", "match")]
        info += np.linalg.inv(R)
        vec += np.linalg.inv(R) @ z
    P = np.linalg.inv(info)
    np.testing.assert_allclose(est.covariance("cup_0"), P, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(est.belief()["cup_0"].mean, P @ vec, atol=1e-8)


def test_bearing_range_stream_matches_a_batch_solve_of_the_whole_graph():
    """One landmark over 45 frames (three windows): windowing is exact here, so it must equal the batch answer."""
    rng = np.random.default_rng(7)
    truth = np.array([3.0, 1.0, 0.8])
    params = FactorGraphParams(observation_bias_sigma_m=0.0, use_observation_covariance=False, window_frames=20,
                               bearing_sigma_rad=0.01, range_sigma_m=0.02, range_sigma_per_m2=0.005)
    m0, S0 = truth + np.array([0.05, -0.04, 0.02]), np.eye(3) * 0.05**2
    est = FactorGraphEstimator(params)
    est.initialize(BeliefState([ObjectBelief("box_0", "box", m0, S0)]))
    cam = SyntheticCamera(SyntheticSensorParams(detection_probability=1.0), ["box"], rng)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    L = gtsam.symbol_shorthand.L(0)
    graph.add(gtsam.PriorFactorPoint3(L, m0, gtsam.noiseModel.Gaussian.Covariance(S0)))
    values.insert(L, m0)
    for k in range(45):
        a = 0.05 * k
        T = look_at(np.array([3.0 - 2.5 * np.cos(a), 1.0 - 2.5 * np.sin(a), 1.4]), truth)
        obs, sv = cam.observe(truth[None], T, 0.1 * k)
        assert len(obs) == 1
        est.update(obs, 0.1 * k, sv)
        o = obs[0]
        X = gtsam.symbol_shorthand.X(k)
        r = float(np.linalg.norm(o.point_cam))
        graph.add(gtsam.PriorFactorPose3(X, gtsam.Pose3(o.T_world_cam), gtsam.noiseModel.Gaussian.Covariance(o.pose_cov)))
        graph.add(gtsam.BearingRangeFactor3D(X, L, gtsam.Unit3(o.point_cam), r, gtsam.noiseModel.Diagonal.Sigmas(
            [0.01, 0.01, 0.02 + 0.005 * r * r])))
        values.insert(X, gtsam.Pose3(o.T_world_cam))
    assert est.stats["windows_closed"] == 2
    sol = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    P_ref = gtsam.Marginals(graph, sol).marginalCovariance(L)
    np.testing.assert_allclose(est.belief()["box_0"].mean, sol.atPoint3(L), atol=2e-4)
    np.testing.assert_allclose(est.covariance("box_0"), P_ref, rtol=0.02, atol=1e-8)
    # and it is a sensible estimate: within 4 sigma of the truth
    d = est.belief()["box_0"].mean - truth
    assert d @ np.linalg.solve(P_ref, d) < 25


def test_bias_model_floors_the_covariance():
    """With the per-segment offset, many observations cannot shrink the covariance below (S0^-1 + B^-1)^-1."""
    S0 = np.eye(3) * 0.05**2
    b = 0.02
    est = FactorGraphEstimator(FactorGraphParams(observation_bias_sigma_m=b))
    est.initialize(BeliefState([ObjectBelief("cup_0", "cup", np.zeros(3), S0)]))
    for k in range(200):
        est.update([world_obs("cup", [0.0, 0.0, 0.0], sigma=0.005)], float(k))
    floor = np.linalg.inv(np.linalg.inv(S0) + np.eye(3) / b**2)
    cov = est.covariance("cup_0")
    assert np.all(np.linalg.eigvalsh(cov - floor) > -1e-12)
    assert np.linalg.eigvalsh(cov).max() < floor[0, 0] * 1.05


# ---------------------------------------------------------------- association
def test_per_class_match_prefers_likelihood_and_reports_false_positives():
    est = small_estimator(observation_bias_sigma_m=0.0)
    r = est.update([world_obs("mug", [2.03, 0, 2]), world_obs("mug", [0.02, 0, 2]), world_obs("plate", [0, 9, 0])], 1.0)
    assert r.assignments == [("mug_1", "match"), ("mug_0", "match"), (None, "false_positive")]
    assert est.stats["matches"] == 2 and est.stats["false_positives"] == 1
    b = est.belief()
    assert b["mug_0"].n_obs == 1 and b["mug_0"].last_seen == 1.0 and b["plate_0"].n_obs == 0


def test_far_detection_of_a_tracked_object_is_a_false_positive_not_a_relocation():
    est = small_estimator()
    r = est.update([world_obs("plate", [0.0, 3.0, 1.0])], 1.0)
    assert r.assignments == [(None, "false_positive")] and r.relocated == []
    np.testing.assert_allclose(est.belief()["plate_0"].mean, [5.0, 5.0, 1.0])


def _front_camera():
    """A camera at the origin looking along world +z (identity OpenCV pose) and a flat depth image at 8 m."""
    cam = CameraIntrinsics.from_fov(320, 240, 60.0)
    depth = np.full((240, 320), 8.0)
    return cam, depth


def test_negative_information_marks_missing_then_relocation_takes_the_far_detection():
    est = small_estimator()  # mugs at (0,0,2) and (2,0,2) (mug_1 is out of view), plate at (5,5,1)
    cam, depth = _front_camera()
    sv = SensorView(cam, np.eye(4), None, depth, 6.0)
    became = []
    for k in range(8):  # mug_0 in view, unoccluded, never detected
        r = est.update([], float(k), sv)
        became += r.missing
    assert became == ["mug_0"]
    b = est.belief()
    assert b["mug_0"].status == "missing" and b["mug_1"].status == "tracked" and b["plate_0"].status == "tracked"
    assert np.linalg.eigvalsh(b["mug_0"].cov).min() >= 0.9  # inflated by missing_sigma_m = 1 m
    assert est.existence("mug_0") < 0.2 < est.existence("mug_1")
    # a mug far from both: the missing one takes it through its relocation column; the id persists
    r = est.update([world_obs("mug", [-3.0, 4.0, 1.0])], 10.0)
    assert r.assignments == [("mug_0", "relocation")] and r.relocated == ["mug_0"]
    assert est.segments("mug_0") == 2 and est.belief()["mug_0"].status == "tracked"
    np.testing.assert_allclose(est.belief()["mug_0"].mean, [-3.0, 4.0, 1.0], atol=0.01)


def test_occluded_or_out_of_range_objects_get_no_negative_information():
    cam, depth = _front_camera()
    occluded = depth.copy()
    occluded[:, :] = 1.0  # a wall 1 m in front of the camera hides mug_0 (2 m away)
    for sv in (SensorView(cam, np.eye(4), None, occluded, 6.0), SensorView(cam, np.eye(4), None, depth, 1.5),
               None):
        est = small_estimator()
        for k in range(10):
            assert est.update([], float(k), sv).missing == []
        assert est.belief()["mug_0"].status == "tracked"
        assert est.stats["missed_detections"] == 0


def test_invalid_depth_counts_as_unknown_not_as_free():
    cam, depth = _front_camera()
    est = small_estimator()
    sv = SensorView(cam, np.eye(4), None, np.zeros_like(depth), 6.0)  # no returns anywhere
    for k in range(10):
        est.update([], float(k), sv)
    assert est.belief()["mug_0"].status == "tracked"


def test_missing_object_seen_again_at_its_old_place_is_matched_and_tracked_again():
    est = small_estimator()
    cam, depth = _front_camera()
    sv = SensorView(cam, np.eye(4), None, depth, 6.0)
    for k in range(8):
        est.update([], float(k), sv)
    assert est.belief()["mug_0"].status == "missing"
    r = est.update([camera_obs("mug", [0.01, 0.0, 2.0])], 9.0, sv)
    assert r.assignments == [("mug_0", "match")]
    assert est.belief()["mug_0"].status == "tracked" and est.segments("mug_0") == 1
    assert np.linalg.eigvalsh(est.covariance("mug_0")).max() < 0.01
    for k in range(3):  # persistence recovers with further detections
        est.update([camera_obs("mug", [0.01, 0.0, 2.0])], 10.0 + k, sv)
    assert est.existence("mug_0") > 0.9 and est.belief()["mug_0"].status == "tracked"


# ---------------------------------------------------------------- bad input
def _bad_observations():
    good_T = np.eye(4)
    bad_T = np.eye(4)
    bad_T[:3, :3] *= 2.0

    def broken(**fields):
        obs = camera_obs("mug", [0.0, 0.0, 2.0])
        for name, value in fields.items():
            setattr(obs, name, value)
        return obs

    return {
        "skipped_nan": [world_obs("mug", [np.nan, 0, 2]), broken(point_cam=np.array([np.nan, 0.0, 2.0])),
                        broken(point_cam="x")],
        "skipped_bad_range": [camera_obs("mug", [0.0, 0.0, 0.0]), camera_obs("mug", [0.0, 0.1, -2.0])],
        "skipped_unknown_class": [world_obs("giraffe", [0, 0, 2]), world_obs(["mug"], [0, 0, 2])],
        "skipped_bad_cov": [Observation("mug", np.array([0.0, 0.0, 2.0]), np.diag([1e-4, -1e-4, 1e-4])),
                            Observation("mug", np.array([0.0, 0.0, 2.0]), np.array([[1e-4, 1, 0], [0, 1e-4, 0],
                                                                                     [0, 0, 1e-4]])),
                            Observation("mug", np.array([0.0, 0.0, 2.0]), np.eye(2) * 1e-4),
                            Observation("mug", np.array([0.0, 0.0, 2.0]), "1e-4 I"),
                            broken(cov_cam="x")],
        "skipped_bad_pose": [camera_obs("mug", [0.0, 0.0, 2.0], T=bad_T)],
        "skipped_bad_pose_cov": [camera_obs("mug", [0.0, 0.0, 2.0], T=good_T, pose_cov=-np.eye(6))],
        "skipped_bad_n_points": [broken(n_points=float("inf")), broken(n_points=-1)],
        "skipped_not_observation": ["not an observation"],
    }


@pytest.mark.parametrize("reason", list(_bad_observations()))
def test_bad_detection_is_skipped_counted_and_leaves_the_graph_intact(reason):
    bad = _bad_observations()[reason]
    good = [camera_obs("mug", [0.02, 0.0, 2.0]), world_obs("plate", [5.0, 5.01, 1.0])]
    est, twin = small_estimator(), small_estimator()
    r = est.update([bad[0], good[0], *bad[1:], good[1]], 1.0)
    twin.update(good, 1.0)
    assert est.stats[reason] == len(bad)
    kinds = [k for _, k in r.assignments]
    assert kinds.count("skipped") == len(bad) and kinds.count("match") == 2
    for _ in range(2):  # later frames are unaffected too
        est.update(good, 2.0)
        twin.update(good, 2.0)
    b, bt = est.belief(), twin.belief()
    for oid in b:
        np.testing.assert_allclose(b[oid].mean, bt[oid].mean, atol=1e-12)
        np.testing.assert_allclose(b[oid].cov, bt[oid].cov, atol=1e-14)


def test_bad_time_skips_the_frame_and_bad_sensor_disables_negative_information():
    est = small_estimator()
    r = est.update([world_obs("mug", [0, 0, 2])], float("nan"))
    assert r.assignments == [(None, "skipped")] and est.stats["skipped_bad_time"] == 1
    cam, depth = _front_camera()
    bad = SensorView(cam, np.eye(4), None, depth[:10], 6.0)  # depth of the wrong shape
    for k in range(10):
        est.update([], float(k), bad)
    assert est.stats["skipped_bad_sensor"] == 10 and est.belief()["mug_0"].status == "tracked"


@pytest.mark.parametrize("field, value", [("camera", None), ("T_world_cam", "identity"), ("max_range_m", "far"),
                                          ("max_range_m", None), ("depth", "flat")])
def test_unusable_sensor_view_is_ignored_and_counted_and_the_detections_still_used(field, value):
    cam, depth = _front_camera()
    bad = SensorView(cam, np.eye(4), None, depth, 6.0)
    setattr(bad, field, value)
    est = small_estimator()
    for k in range(10):  # mug_0 in view and never detected: a usable view would make it missing
        r = est.update([world_obs("plate", [5.0, 5.0, 1.0])], float(k), bad)
        assert r.assignments == [("plate_0", "match")]
    assert est.stats["skipped_bad_sensor"] == 10 and est.stats["missed_detections"] == 0
    assert est.belief()["mug_0"].status == "tracked"


def test_a_detection_with_infinite_n_points_leaves_negative_information_on():
    """The learned image area is a running mean of log(n_points z²): one infinite term would make it NaN for good,
    and an object with a NaN expected area never gets negative information again."""
    cam, depth = _front_camera()
    sv = SensorView(cam, np.eye(4), None, depth, 6.0)
    est = small_estimator()
    bad, good = camera_obs("mug", [0.0, 0.0, 2.0]), camera_obs("mug", [0.0, 0.0, 2.0])
    bad.n_points, good.n_points = float("inf"), 400
    assert est.update([bad], 0.0, sv).assignments == [(None, "skipped")]
    assert est.update([good], 1.0, sv).assignments == [("mug_0", "match")]
    became = [oid for k in range(2, 12) for oid in est.update([], float(k), sv).missing]
    assert became == ["mug_0"] and est.stats["skipped_bad_n_points"] == 1


# ---------------------------------------------------------------- streams
def _room(rng, n=24, n_classes=8):
    classes = [f"c{k % n_classes}" for k in range(n)]
    ids = [f"o{k}" for k in range(n)]
    pos = rng.uniform([0.5, 0.5, 0.4], [6.5, 5.5, 1.2], (n, 3))
    return ids, classes, pos


def _walk(est, cam, pos, n_frames, rng, t0=0.0, callback=None):
    for f in range(n_frames):
        a = 0.025 * f
        P = np.array([3.5 + 2.8 * np.cos(a), 3.0 + 2.3 * np.sin(a), 1.3])
        T = look_at(P, np.array([3.5, 3.0, 0.8]) + rng.normal(0, 0.8, 3) * [1, 1, 0.2])
        obs, sv = cam.observe(pos, T, t0 + 0.1 * f)
        est.update(obs, t0 + 0.1 * f, sv)
        if callback is not None:
            callback(f)


def test_static_walkthrough_smcc_never_rises_more_than_5cm():
    from tmm_prob.metrics import smcc_per_object

    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        ids, classes, pos = _room(rng)
        truth = BeliefState.from_arrays(ids, classes, pos)
        init = BeliefState.from_arrays(ids, classes, pos + rng.normal(0, 0.03, pos.shape),
                                       np.tile(np.eye(3) * 0.03**2, (len(ids), 1, 1)))
        sp = SyntheticSensorParams(bias_sigma_m=0.02, false_positives_per_frame=0.3, detection_probability=0.85)
        cam = SyntheticCamera(sp, classes, rng, ids)
        est = FactorGraphEstimator()
        est.initialize(init)
        s0 = smcc_per_object(est.belief(), truth)
        worst = [s0]
        _walk(est, cam, pos, 250, rng, callback=lambda f: worst.append(smcc_per_object(est.belief(), truth))
              if f % 10 == 0 else None)
        assert max(worst) - s0 <= 0.05, (seed, s0, max(worst))
        assert worst[-1] < s0  # and the map got better
        assert est.stats["false_positives"] > 0


def test_calibration_on_synthetic_streams():
    """Pooled over seeds, the 95 % ellipses hold 90-99 % of the true positions when the model matches."""
    from tmm_prob.metrics import coverage

    inside = []
    for seed in range(4):
        rng = np.random.default_rng(100 + seed)
        ids, classes, pos = _room(rng, n=30)
        init = BeliefState.from_arrays(ids, classes, pos + rng.normal(0, 0.05, pos.shape),
                                       np.tile(np.eye(3) * 0.05**2, (len(ids), 1, 1)))
        cam = SyntheticCamera(SyntheticSensorParams(bias_sigma_m=0.02), classes, rng, ids)
        est = FactorGraphEstimator(FactorGraphParams(observation_bias_sigma_m=0.02))  # the model matches the data
        est.initialize(init)
        _walk(est, cam, pos, 150, rng)
        truth = BeliefState.from_arrays(ids, classes, pos)
        inside.append(coverage(est.belief(), truth, statuses=("tracked",)) * len(ids))
    frac = sum(inside) / (4 * 30)
    assert 0.90 <= frac <= 0.99, frac


def test_same_seed_same_result_and_bounded_graph():
    def run():
        rng = np.random.default_rng(5)
        ids, classes, pos = _room(rng, n=40)
        cam = SyntheticCamera(SyntheticSensorParams(false_positives_per_frame=0.5), classes, rng, ids)
        est = FactorGraphEstimator(FactorGraphParams(window_frames=15))
        est.initialize(BeliefState.from_arrays(ids, classes, pos))
        sizes = []
        _walk(est, cam, pos, 150, rng, callback=lambda f: sizes.append(est.graph_size()[0]))
        return est, sizes

    a, sizes = run()
    b, _ = run()
    np.testing.assert_array_equal(a.belief().positions(), b.belief().positions())
    assert a.stats == b.stats
    # the window holds at most 15 frames of factors: bounded, and emptied again and again
    assert max(sizes) < 15 * (1 + 2 * 20)
    assert sizes.count(0) >= 150 // 15 - 1
    # marginals are queried for association candidates only (a few per detection), never for every object
    assert a.stats["marginal_queries"] <= 2 * a.stats["matches"] + 40


def test_world_only_stream_with_no_sensor_runs_and_never_applies_negative_information():
    rng = np.random.default_rng(2)
    ids, classes, pos = _room(rng, n=10)
    est = FactorGraphEstimator(FactorGraphParams(observation_bias_sigma_m=0.0))
    est.initialize(BeliefState.from_arrays(ids, classes, pos, np.tile(np.eye(3) * 0.1**2, (10, 1, 1))))
    for k in range(30):
        obs = [Observation(c, p + rng.normal(0, 0.02, 3), np.eye(3) * 0.02**2) for c, p in zip(classes, pos)]
        r = est.update(obs, float(k))
        assert all(kind == "match" for _, kind in r.assignments)
    b = est.belief()
    assert np.abs(b.positions() - pos).max() < 0.03
    assert est.stats["missed_detections"] == 0 and all(o.status == "tracked" for o in b.objects())
    np.testing.assert_allclose(est.covariance("o3"), b["o3"].cov)


# ---------------------------------------------------------------- relocation with negative information
def test_relocation_trials_resolve_the_moved_instance():
    """Acceptance 2: >= 95 % over 50 randomised trials (3 same-class instances); the baseline lands near chance."""
    from tmm_prob.estimators import DeterministicEstimator
    from tmm_prob.estimators.synthetic import relocation_trial

    fg = [relocation_trial(FactorGraphEstimator, np.random.default_rng(s), "old_first")["resolved"] for s in range(50)]
    det = [relocation_trial(DeterministicEstimator, np.random.default_rng(s), "old_first")["resolved"]
           for s in range(50)]
    assert np.mean(fg) >= 0.95, np.mean(fg)
    assert np.mean(det) < 0.7, np.mean(det)


def test_reverse_order_is_re_resolved_after_the_fact():
    """New place seen first (a false positive then), old place seen empty afterwards: the id is re-resolved."""
    from tmm_prob.estimators.synthetic import relocation_trial

    def matched():  # the synthetic camera's recall is a constant 0.9: the estimator is told so
        return FactorGraphEstimator(FactorGraphParams(detection_area50_px=0.0))

    on = [relocation_trial(matched, np.random.default_rng(s), "new_first")["resolved"] for s in range(20)]
    off = [relocation_trial(lambda: FactorGraphEstimator(FactorGraphParams(retro_min_support=0)),
                            np.random.default_rng(s), "new_first")["resolved"] for s in range(5)]
    assert np.mean(on) >= 0.9, np.mean(on)
    assert not any(off)  # without re-resolution the early detections stay false positives


def test_retro_relocation_needs_consistent_support():
    """A single stray false positive is not enough to move a missing object."""
    est = small_estimator()
    est.update([world_obs("mug", [-3.0, 4.0, 1.0])], 0.5)  # one stray detection: a false positive
    cam, depth = _front_camera()
    sv = SensorView(cam, np.eye(4), None, depth, 6.0)
    for k in range(8):
        r = est.update([], 1.0 + k, sv)
        assert r.relocated == []
    assert est.belief()["mug_0"].status == "missing" and est.stats["retro_relocations"] == 0
    # two consistent ones are
    est2 = small_estimator()
    for k in range(2):
        est2.update([world_obs("mug", [-3.0, 4.0 + 0.005 * k, 1.0])], 0.5 + 0.1 * k)
    relocated = []
    for k in range(8):
        relocated += est2.update([], 1.0 + k, sv).relocated
    assert relocated == ["mug_0"] and est2.stats["retro_relocations"] == 1
    b = est2.belief()["mug_0"]
    assert b.status == "tracked" and np.linalg.norm(b.mean - [-3.0, 4.0025, 1.0]) < 0.01


def test_small_or_far_objects_get_no_negative_information():
    """Expected image area below min_expected_pixels (a never-seen object with the default area, 2 m away)."""
    cam = CameraIntrinsics.from_fov(64, 48, 60.0)  # f = 55 px: a 0.005 m² object at 2 m covers ~4 px
    est = small_estimator()
    sv = SensorView(cam, np.eye(4), None, np.full((48, 64), 8.0), 6.0)
    for k in range(10):
        est.update([], float(k), sv)
    assert est.stats["missed_detections"] == 0 and est.belief()["mug_0"].status == "tracked"
    est2 = small_estimator(min_expected_pixels=1.0)
    for k in range(10):
        est2.update([], float(k), sv)
    assert est2.belief()["mug_0"].status == "missing"


def test_a_solver_failure_drops_the_frame_and_keeps_the_map():
    """Fault injection: ISAM2.update raising (as on an indeterminant system) is counted and recovered from."""
    est = small_estimator()
    est.update([world_obs("mug", [0.01, 0.0, 2.0])], 1.0)
    before = est.belief()

    class FailingOnce:
        def __init__(self, isam):
            self.isam = isam

        def update(self, *args):
            raise RuntimeError("Indeterminant linear system detected (injected)")

        def __getattr__(self, name):
            return getattr(self.isam, name)

    est._window.isam = FailingOnce(est._window.isam)
    est.update([world_obs("mug", [0.5, 0.0, 2.0], sigma=0.3)], 2.0)
    assert est.stats["solver_failures"] == 1
    after = est.belief()
    np.testing.assert_allclose(after.positions(), before.positions(), atol=1e-12)
    r = est.update([world_obs("mug", [0.01, 0.0, 2.0])], 3.0)  # a fresh window works again
    assert r.assignments == [("mug_0", "match")] and est.stats["solver_failures"] == 1


def test_recall_falls_with_the_expected_image_area():
    """With the paper_like recall curve a ~100 px object needs many more empty views than a large one."""
    cam, depth = _front_camera()  # a never-seen mug 2 m away is expected to cover ~96 px (default area)
    sv = SensorView(cam, np.eye(4), None, depth, 6.0)
    est = small_estimator(detection_area50_px=150.0)
    for k in range(8):
        est.update([], float(k), sv)
    p8 = est.existence("mug_0")
    assert est.belief()["mug_0"].status == "tracked" and p8 > 0.5
    for k in range(8, 40):
        est.update([], float(k), sv)
    assert est.belief()["mug_0"].status == "missing"
    const = small_estimator()
    for k in range(8):
        const.update([], float(k), sv)
    assert const.existence("mug_0") < p8


def test_a_detection_on_an_object_of_another_class_never_relocates():
    """A 'mug' seen exactly where the plate is looks like a misclassified plate, not the missing mug."""
    est = small_estimator()
    cam, depth = _front_camera()
    sv = SensorView(cam, np.eye(4), None, depth, 6.0)
    for k in range(8):
        est.update([], float(k), sv)
    assert est.belief()["mug_0"].status == "missing"
    r = est.update([world_obs("mug", [5.0, 5.0, 1.0])], 9.0)  # on plate_0
    assert r.assignments == [(None, "false_positive")] and r.relocated == []
    r = est.update([world_obs("mug", [5.0, 3.5, 1.0])], 10.0)  # 1.5 m from it: a relocation
    assert r.assignments == [("mug_0", "relocation")]


def test_belief_is_cached_between_updates_and_returned_as_copies():
    from tmm_prob.estimators.factor_graph import FactorGraphEstimator
    from tmm_prob.observation import Observation

    from ..conftest import make_belief

    est = FactorGraphEstimator()
    est.initialize(make_belief(["mug", "plate"], positions=[[0, 0, 0], [2, 0, 0]], covs=0.05))
    a = est.belief()
    a["mug_0"].mean[0] = 99.0  # a caller's copy: must not leak into the estimator
    b = est.belief()
    assert b["mug_0"].mean[0] == 0.0
    est.update([Observation("mug", np.array([0.05, 0.0, 0.0]), np.eye(3) * 1e-4)], t=1.0)
    c = est.belief()
    assert c["mug_0"].mean[0] > 0.0 and c["mug_0"].n_obs == 1
    np.testing.assert_array_equal(c.positions(), est.belief().positions())


def _bias_model_reference(est, oid):
    """One object's reported Gaussian written out from the estimator's state (the bias model, per object)."""
    k = est._ids.index(oid)
    S0, m0, mu, P = est._S0[k], est._m0[k], est._mu_q[k], est._P_q[k]
    B = np.eye(3) * est.params.observation_bias_sigma_m**2
    K = S0 @ np.linalg.inv(S0 + B)
    cov = S0 - K @ S0 + K @ P @ K.T
    cov = 0.5 * (cov + cov.T)
    if est._missing[k]:
        cov = cov + np.eye(3) * est.params.missing_sigma_m**2
    return m0 + K @ (mu - m0), cov


def test_batched_belief_equals_the_per_object_bias_model_and_validates():
    """``belief()`` builds every object's Gaussian in one batch and without re-validation: the result equals
    the bias model written out per object (``K = S0 (S0 + B)^-1``), a missing object's inflated, and every
    object passes the validating constructor unchanged."""
    rng = np.random.default_rng(7)
    ids, classes, pos = _room(rng, n=20)
    init = BeliefState.from_arrays(ids, classes, pos, np.tile(np.eye(3) * 0.04**2, (len(ids), 1, 1)))
    cam = SyntheticCamera(SyntheticSensorParams(bias_sigma_m=0.02, detection_probability=0.8), classes, rng, ids)
    walked = FactorGraphEstimator(FactorGraphParams(observation_bias_sigma_m=0.05))
    walked.initialize(init)
    _walk(walked, cam, pos, 120, rng)
    missing = small_estimator()  # mug_0 in view and never detected becomes missing
    front, depth = _front_camera()
    for k in range(8):
        missing.update([], float(k), SensorView(front, np.eye(4), None, depth, 6.0))
    assert missing.belief()["mug_0"].status == "missing"
    for est in (walked, missing):
        b = est.belief()
        for o in b.objects():
            mean, cov = _bias_model_reference(est, o.id)
            np.testing.assert_allclose(o.mean, mean, atol=1e-12)
            np.testing.assert_allclose(o.cov, cov, atol=1e-14)
            again = ObjectBelief(o.id, o.cls, o.mean, o.cov, o.status, o.last_seen, o.n_obs)
            assert np.array_equal(again.mean, o.mean) and np.array_equal(again.cov, o.cov)
            assert (again.status, again.last_seen, again.n_obs) == (o.status, o.last_seen, o.n_obs)
        assert b[o.id] is not est.belief()[o.id]  # callers get copies

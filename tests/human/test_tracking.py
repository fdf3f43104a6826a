"""PersonTrack: constant-velocity Kalman filter, gating, RTS smoothing and bad-input handling."""

from __future__ import annotations

import numpy as np
import pytest

from tmm_prob.errors import InputTypeError, NotInitializedError, ValidationError
from tmm_prob.human.tracking import PersonTrack, TrackParams
from tmm_prob.observation import PersonSighting

from .conftest import sighting


def _walk(rng, n=40, dt=0.5, v=(1.0, 0.3), sigma=0.15):
    t = np.arange(n) * dt
    truth = np.array([1.0, 1.0]) + np.outer(t, v)
    meas = truth + rng.normal(0.0, sigma, truth.shape)
    return t, truth, meas


def test_constant_velocity_is_recovered_and_smoothing_helps():
    rng = np.random.default_rng(3)
    t, truth, meas = _walk(rng)
    trk = PersonTrack()
    for k in range(len(t)):
        assert trk.update(sighting(t[k], meas[k], sigma_m=0.15)) in ("initialised", "accepted")
    assert trk.stats["accepted"] == len(t) - 1
    final = trk.state()
    err = final.velocity - [1.0, 0.3]
    assert err @ np.linalg.solve(final.cov[2:, 2:], err) < 13.8  # chi2(2) 99.9 %
    mean_v = np.mean([s.velocity for s in trk.smoothed()[5:-5]], axis=0)
    np.testing.assert_allclose(mean_v, [1.0, 0.3], atol=0.1)
    filt = np.array([s.position for s in trk.filtered()])
    smooth = np.array([s.position for s in trk.smoothed()])
    rms_meas = np.sqrt(np.mean(np.sum((meas - truth) ** 2, axis=1)))
    rms_filt = np.sqrt(np.mean(np.sum((filt - truth) ** 2, axis=1)))
    rms_smooth = np.sqrt(np.mean(np.sum((smooth - truth) ** 2, axis=1)))
    assert rms_smooth < rms_filt < rms_meas
    # the smoothed covariance is never larger than the filtered one
    for f, s in zip(trk.filtered(), trk.smoothed()):
        assert np.trace(s.cov) <= np.trace(f.cov) + 1e-12


def test_prediction_grows_uncertainty_with_the_gap():
    trk = PersonTrack()
    trk.update(sighting(0.0, (1, 1)))
    trk.update(sighting(1.0, (2, 1)))
    p1 = np.trace(trk.state(2.0).position_cov)
    p5 = np.trace(trk.state(6.0).position_cov)
    assert p5 > 10 * p1
    np.testing.assert_allclose(trk.state(2.0).position, [3.0, 1.0], atol=0.3)


def test_implausible_jump_is_gated_and_counted():
    trk = PersonTrack()
    for k in range(5):
        trk.update(sighting(k * 0.2, (1 + 0.2 * k, 1)))
    before = trk.state().position.copy()
    assert trk.update(sighting(1.2, (7.0, 3.0))) == "gated"
    assert trk.stats["gated_mahalanobis"] + trk.stats["gated_speed"] == 1
    np.testing.assert_array_equal(trk.state().position, before)
    assert trk.last_sighting.t == pytest.approx(0.8)


def test_repeated_rejections_restart_the_track():
    trk = PersonTrack(TrackParams(max_consecutive_gated=2))
    for k in range(4):
        trk.update(sighting(k * 0.2, (1, 1)))
    assert trk.update(sighting(1.0, (7, 3))) == "gated"
    assert trk.update(sighting(1.2, (7, 3))) == "reset"
    assert trk.stats["track_reset"] == 1
    np.testing.assert_allclose(trk.state().position, [7, 3])
    assert len(trk.smoothed()) == 1


def test_nan_gaze_is_replaced_by_the_direction_of_motion():
    trk = PersonTrack()
    for k in range(6):
        trk.update(sighting(k * 0.5, (1 + 0.6 * k, 1), yaw=np.pi / 2))
    bad = sighting(3.0, (4.6, 1))
    bad.gaze = np.array([np.nan, 0.0, 0.0])
    assert trk.update(bad) == "accepted"
    assert trk.stats["repaired_gaze"] == 1
    s = trk.last_sighting
    assert abs(s.heading) < 0.2  # moving along +x
    assert s.gaze_sigma_rad == pytest.approx(TrackParams().nan_gaze_sigma_rad)


def test_nan_gaze_without_any_history_becomes_unknown():
    trk = PersonTrack()
    bad = sighting(0.0, (1, 1))
    bad.gaze = np.full(3, np.nan)
    trk.update(bad)
    assert trk.last_sighting.gaze_sigma_rad == pytest.approx(np.pi)


def test_nan_position_and_wrong_type_are_skipped():
    trk = PersonTrack()
    bad = sighting(0.0, (1, 1))
    bad.position = np.array([np.nan, 1.0, 1.0])
    assert trk.update(bad) == "skipped"
    assert trk.update("not a sighting") == "skipped"
    assert trk.stats["skipped_nan"] == 1 and trk.stats["skipped_not_sighting"] == 1
    assert not trk.initialised
    with pytest.raises(NotInitializedError):
        trk.state()


def test_older_sighting_is_skipped_with_a_count():
    trk = PersonTrack()
    trk.update(sighting(1.0, (1, 1)))
    trk.update(sighting(2.0, (1.5, 1)))
    assert trk.update(sighting(1.5, (1.2, 1))) == "skipped"
    assert trk.stats["skipped_out_of_order"] == 1
    assert trk.state().t == 2.0


def test_sighting_in_a_wall_is_snapped_and_far_off_map_is_skipped(flat):
    trk = PersonTrack(grid=flat)
    assert trk.update(sighting(0.0, (4.0, 0.8))) == "initialised"  # inside the wall at x = 4 m
    assert trk.stats["snapped_position"] == 1
    pos = trk.last_sighting.position
    assert not flat.is_blocked(pos[:2]) and abs(pos[0] - 4.0) < 0.2
    assert trk.update(sighting(0.5, (30.0, 2.0))) == "skipped"
    assert trk.stats["skipped_off_map"] == 1


def test_invalid_covariance_is_repaired():
    trk = PersonTrack()
    s = sighting(0.0, (1, 1))
    s.position_cov = -np.eye(3)
    trk.update(s)
    assert trk.stats["repaired_cov"] == 1
    np.testing.assert_allclose(np.diag(trk.state().position_cov), [0.3**2] * 2)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"gate_prob": 1.0}, "gate_prob"), ({"accel_noise_m2_s3": -1}, "accel_noise_m2_s3"),
     ({"max_history": 0}, "max_history")],
)
def test_params_are_validated(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        TrackParams(**kwargs)


def test_constructor_types():
    with pytest.raises(InputTypeError, match="params"):
        PersonTrack(params={"gate_prob": 0.9})
    with pytest.raises(InputTypeError, match="grid"):
        PersonTrack(grid=np.zeros((3, 3)))


def test_same_sightings_same_track():
    rng = np.random.default_rng(5)
    t, _, meas = _walk(rng, n=10)
    a, b = PersonTrack(), PersonTrack()
    for k in range(len(t)):
        a.update(sighting(t[k], meas[k]))
        b.update(PersonSighting(t[k], np.r_[meas[k], 1.0], np.eye(3) * 0.05**2, np.array([1.0, 0, 0])))
    np.testing.assert_array_equal(a.state().position, b.state().position)


def test_position_only_sightings_are_counted_apart_and_not_warned(caplog):
    trk = PersonTrack()
    for k in range(4):
        trk.update(sighting(k * 0.5, (1 + 0.6 * k, 1), yaw=0.0))
    s = sighting(2.0, (3.4, 1))
    s.gaze = np.full(3, np.nan)
    s.gaze_sigma_rad = float("inf")
    with caplog.at_level("WARNING", logger="tmm_prob.human.tracking"):
        assert trk.update(s) == "accepted"
    assert trk.stats["position_only_gaze"] == 1 and trk.stats["repaired_gaze"] == 0
    assert not [r for r in caplog.records if "gaze" in r.getMessage()]

"""Perception on the household simulator's renders (tmm_prob.sim): the issue's acceptance checks."""

import dataclasses

import numpy as np
import pytest
from scipy import stats

from tmm_prob.perception import (
    GroundTruthParams,
    GroundTruthPerception,
    NoiseModelParams,
    NoiseModelPerception,
    torso_gaze,
)
from tmm_prob.perception.person import TORSO

sim = pytest.importorskip("tmm_prob.sim")


@pytest.fixture(scope="module")
def episode():
    # exact localisation, so that the frame's pose is the true one and surfaces can be compared directly
    params = sim.SimParams(localisation_sigma_m=0.0, localisation_sigma_rad=0.0)
    return sim.simulate("ParentsAreOut", seed=0, duration_s=30.0, rate_hz=2.0, params=params)


def _angle_deg(a, b):
    return float(np.degrees(abs(np.angle(np.exp(1j * (a - b))))))


def _visible_surface_mean(frame, T_true, value):
    rows, cols = np.nonzero(frame.instance == value)
    pts = frame.camera.backproject(cols + 0.5, rows + 0.5, frame.depth[rows, cols].astype(float))
    return pts @ T_true[:3, :3].T + T_true[:3, 3]


@pytest.mark.parametrize("backend", ["ground_truth", "paper_like"])
def test_object_centroid_within_2cm_of_visible_surface(episode, backend):
    if backend == "ground_truth":  # with class size priors (half the diagonal of each object model)
        radius = {c: 0.5 * float(np.linalg.norm(m["size_m"])) for c, m in sim.object_models().items()}
        perception = GroundTruthPerception(GroundTruthParams(class_radius_m=radius))
    else:  # mask bleed, erosion and depth noise: the rejection and averaging must still land on the surface
        params = NoiseModelParams.preset("paper_like", detect_prob_max=1.0, detect_area50_px=0.0,
                                         false_positives_per_frame=0.0)
        perception = NoiseModelPerception(params, rng=0)
    dist, d2 = [], []
    for step in episode.steps:
        frame = step.robot_frame
        np.testing.assert_allclose(frame.T_world_cam, step.robot_T_world_cam)
        truth = {o.id: o.mean for o in step.true_state.objects()}
        value_of = {oid: v for v, (oid, _) in frame.instance_labels.items()}
        obs, _ = perception.perceive(frame)
        for o in obs:
            if backend == "paper_like" and o.point_cam[2] > 4.0:
                continue  # Kinect-class depth noise (11 cm at 7.7 m) alone exceeds 2 cm beyond ~4 m
            surface = _visible_surface_mean(frame, step.robot_T_world_cam, value_of[o.source_id])
            dist.append(np.linalg.norm(o.mean - surface.mean(axis=0)))
            e = truth[o.source_id] - o.mean
            d2.append(float(e @ np.linalg.solve(o.cov, e)))
    assert len(dist) > 20
    dist = np.array(dist)
    assert np.all(dist < 0.02), np.sort(dist)[-5:]
    # the partial-view bias (surface centroid vs object centre) is covered by the covariance
    assert np.mean(np.array(d2) < stats.chi2.ppf(0.99, 3)) > (0.95 if backend == "ground_truth" else 0.85)


def test_gaze_within_10_degrees_of_true_heading(episode):
    perception = GroundTruthPerception()
    errors, position_errors = [], []
    for step in episode.steps:
        # the plane through the true 3-D hips and shoulders faces the body heading
        n = torso_gaze(step.person_keypoints)
        assert _angle_deg(np.arctan2(n[1], n[0]), step.person_pose.yaw) < 10.0
        _, sightings = perception.perceive(step.robot_frame)
        assert len(sightings) <= 1
        for s in sightings:
            position_errors.append(np.linalg.norm(s.position[:2] - [step.person_pose.x, step.person_pose.y]))
            if np.all(np.isfinite(s.keypoints[list(TORSO)]), axis=1).sum() >= 3:
                errors.append(_angle_deg(s.heading, step.person_pose.yaw))
    # lifted from the depth image: a limb in front of a hip or shoulder (within the occlusion
    # tolerance) occasionally pulls a joint onto the arm's surface, hence the rare larger error
    errors = np.array(errors)
    assert len(errors) >= 8
    assert np.mean(errors < 10.0) >= 0.9 and np.median(errors) < 5.0 and np.max(errors) < 25.0, np.sort(errors)[-3:]
    assert np.median(position_errors) < 0.08 and np.max(position_errors) < 0.25


def test_keypoints_are_projected_with_the_true_pose(episode):
    """A localisation error moves what perception locates, not where the detector sees the keypoints."""
    rng = np.random.default_rng(0)
    perception = GroundTruthPerception()
    errors, position_errors = [], []
    for step in episode.steps:
        frame = step.robot_frame
        T = frame.T_world_cam.copy()
        w = rng.normal(0.0, 0.01, 3)
        angle = np.linalg.norm(w)
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / max(angle, 1e-12)
        T[:3, :3] = T[:3, :3] @ (np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K)
        T[:3, 3] += T[:3, :3] @ rng.normal(0.0, 0.02, 3)
        noisy = dataclasses.replace(frame, T_world_cam=T, T_world_cam_true=step.robot_T_world_cam)
        _, sightings = perception.perceive(noisy)
        for s in sightings:
            position_errors.append(np.linalg.norm(s.position[:2] - [step.person_pose.x, step.person_pose.y]))
            if np.all(np.isfinite(s.keypoints[list(TORSO)]), axis=1).sum() >= 3:
                errors.append(_angle_deg(s.heading, step.person_pose.yaw))
    errors = np.array(errors)
    assert len(errors) >= 8 and np.mean(errors < 10.0) >= 0.9 and np.median(errors) < 5.0
    assert np.median(position_errors) < 0.1


def test_noise_model_rates_on_simulator_frames(episode):
    params = NoiseModelParams.preset("hard", min_pixels=20)
    perception = NoiseModelPerception(params, rng=3)
    candidates, drawn, fps, n_frames = [], 0, 0, 0
    for _ in range(2):
        for step in episode.steps:
            obs, _ = perception.perceive(step.robot_frame)
            rep = perception.last_report
            candidates.extend(rep.candidates)
            drawn += rep.false_positives_drawn
            fps += sum(o.source_id is None for o in obs)
            n_frames += 1
    p = np.array([c.p_detect for c in candidates])
    missed = sum(not c.detected for c in candidates)
    assert abs(missed - np.sum(1 - p)) < 4 * np.sqrt(np.sum(p * (1 - p)))
    lam = params.false_positives_per_frame
    assert abs(drawn / n_frames - lam) < 4 * np.sqrt(lam / n_frames)
    assert fps >= 0.95 * drawn
    reported = [c for c in candidates if c.reported_cls is not None and params.group_of(c.true_cls)]
    q = params.confusion_prob
    confused = sum(c.reported_cls != c.true_cls for c in reported)
    assert abs(confused / len(reported) - q) < 4 * np.sqrt(q * (1 - q) / len(reported))


def test_stream_survives_bad_frames(episode):
    perception = GroundTruthPerception()
    bad = 0
    for k, step in enumerate(episode.steps):
        frame = step.robot_frame
        if k % 5 == 1:
            T = frame.T_world_cam.copy()
            T[1, 1] = np.nan
            frame, bad = dataclasses.replace(frame, T_world_cam=T), bad + 1
        elif k % 5 == 3:
            frame, bad = dataclasses.replace(frame, depth=np.zeros_like(frame.depth)), bad + 1
        obs, sightings = perception.perceive(frame)
        if k % 5 in (1, 3):
            assert obs == [] and sightings == []
    assert perception.stats["skipped_bad_pose"] + perception.stats["skipped_no_valid_depth"] == bad
    assert perception.stats["frames"] == len(episode.steps) and perception.stats["observations"] > 0

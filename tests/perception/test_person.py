"""Person sightings from keypoints on ray-cast renders of a simple articulated person."""

from collections import Counter

import numpy as np
import pytest

from tmm_prob.errors import ValidationError
from tmm_prob.perception import (
    CameraIntrinsics,
    GroundTruthPerception,
    PersonParams,
    project_keypoints,
    sighting_from_keypoints,
    torso_gaze,
)
from tmm_prob.perception.person import LEFT_HIP, LEFT_SHOULDER, RIGHT_HIP, RIGHT_SHOULDER

from .scene import box, floor_and_wall, look_at_pose, make_frame, person

CAM = CameraIntrinsics.from_fov(320, 240, 70.0)


def _angle(a, b):
    return abs(float(np.angle(np.exp(1j * (a - b)))))


@pytest.mark.parametrize("yaw_deg", [180.0, 140.0, 225.0, 0.0, 30.0])
def test_gaze_within_10_degrees_of_heading(yaw_deg):
    """Front, oblique and back views: the torso-plane normal gives the heading (sign included)."""
    yaw = np.radians(yaw_deg)
    bodies, kp = person((3.0, 0.2), yaw)
    T = look_at_pose((0.0, 0.0, 1.3), (3.0, 0.2, 1.0))
    pose_cov = np.diag([0.002, 0.002, 0.01, 0.02, 0.02, 0.01]) ** 2
    frame, _ = make_frame(floor_and_wall(8.0) + bodies, CAM, T, kp, pose_cov, t=2.0)
    perception = GroundTruthPerception()
    obs, sightings = perception.perceive(frame)
    assert obs == []  # the person is never an object
    (s,) = sightings
    assert _angle(s.heading, yaw) < np.radians(10.0)
    assert abs(np.linalg.norm(s.gaze) - 1.0) < 1e-9
    torso_centre = kp[[5, 6, 11, 12]].mean(axis=0)
    assert np.linalg.norm(s.position[:2] - torso_centre[:2]) < 0.1
    assert np.all(np.linalg.eigvalsh(s.position_cov) > 0) and 0.05 < s.gaze_sigma_rad < 0.5
    assert s.t == 2.0 and s.keypoints.shape == (17, 3)
    seen = np.all(np.isfinite(s.keypoints), axis=1)
    assert np.all(np.linalg.norm(s.keypoints[seen] - kp[seen], axis=1) < 0.12)


def test_occluded_keypoints_are_not_used():
    yaw = np.pi
    bodies, kp = person((3.0, 0.0), yaw)
    wall = box((2.0, 0.0, 0.55), (0.05, 2.0, 1.1), object_id="", cls="")  # hides the hips and legs
    T = look_at_pose((0.0, 0.0, 1.3), (3.0, 0.0, 1.0))
    frame, r = make_frame(floor_and_wall(8.0) + [wall] + bodies, CAM, T, kp)
    uv, visible = project_keypoints(kp, CAM, T, r.depth)
    assert visible[:7].all()  # head and shoulders
    assert not visible[[11, 12, 13, 14, 15, 16]].any()  # hips, knees, ankles behind the wall
    perception = GroundTruthPerception()
    _, sightings = perception.perceive(frame)
    (s,) = sightings  # shoulders + elbows: no torso plane -> head fallback or 3 torso points
    assert np.isnan(s.keypoints[LEFT_HIP]).all() and np.isnan(s.keypoints[RIGHT_HIP]).all()
    assert _angle(s.heading, yaw) < np.radians(30.0)
    assert perception.stats["person_head_gaze"] == 1


def test_person_out_of_view_or_too_few_keypoints():
    bodies, kp = person((3.0, 0.0), np.pi)
    T = look_at_pose((0.0, 0.0, 1.3), (0.0, 3.0, 1.0))  # looking away
    frame, _ = make_frame(floor_and_wall(8.0) + bodies, CAM, T, kp)
    assert GroundTruthPerception().perceive(frame) == ([], [])
    T = look_at_pose((0.0, 0.0, 1.3), (3.0, 0.0, 1.0))
    frame, r = make_frame(floor_and_wall(8.0) + bodies, CAM, T, kp)
    uv, visible = project_keypoints(kp, CAM, T, r.depth)
    visible[:] = False
    visible[[LEFT_SHOULDER, RIGHT_SHOULDER]] = True
    stats = Counter()
    assert sighting_from_keypoints(uv, visible, r.depth, CAM, T, None, 0.0, PersonParams(), stats=stats) is None
    assert stats["person_too_few_keypoints"] == 1
    with pytest.raises(ValidationError, match="uv must have shape"):
        sighting_from_keypoints(uv[:5], visible, r.depth, CAM, T, None, 0.0)


def test_torso_gaze_sign_and_degenerate_cases():
    from .scene import PERSON_KEYPOINTS_BODY

    for yaw in np.radians([0, 90, 200, 300]):
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        P = PERSON_KEYPOINTS_BODY @ R.T
        n = torso_gaze(P)
        assert _angle(np.arctan2(n[1], n[0]), yaw) < 1e-9
        P3 = P.copy()
        P3[RIGHT_HIP] = np.nan  # three torso points still define the plane
        n3 = torso_gaze(P3)
        assert _angle(np.arctan2(n3[1], n3[0]), yaw) < np.radians(1.0)
    P = PERSON_KEYPOINTS_BODY.copy()
    P[[LEFT_HIP, RIGHT_HIP]] = np.nan
    assert torso_gaze(P) is None


def test_person_params_validate():
    with pytest.raises(ValidationError, match="min_torso_keypoints"):
        PersonParams(min_torso_keypoints=2)
    with pytest.raises(ValidationError, match="occlusion_tol_m"):
        PersonParams(occlusion_tol_m=-1.0)

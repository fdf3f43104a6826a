"""Ground-truth back end on ray-cast renders, and stream robustness of every back end."""

import dataclasses

import numpy as np
import pytest

from tmm_prob.errors import ValidationError
from tmm_prob.observation import Frame
from tmm_prob.perception import (
    CameraIntrinsics,
    GroundTruthParams,
    GroundTruthPerception,
    NoiseModelPerception,
    Perception,
    PerceptionStats,
    instance_regions,
)

from .scene import box, floor_and_wall, look_at_pose, make_frame, person, sphere

CAM = CameraIntrinsics.from_fov(160, 120, 60.0)


@pytest.fixture(scope="module")
def scene_frame():
    bodies = floor_and_wall() + [
        box((2.5, -0.4, 0.6), (0.3, 0.2, 0.25), object_id="book_0", cls="book"),
        sphere((2.2, 0.4, 0.5), 0.06, object_id="apple_0", cls="apple"),
        box((3.5, 0.9, 0.3), (0.05, 0.05, 0.05), object_id="cellphone_0", cls="cellphone"),  # a few pixels
    ]
    pb, kp = person((4.0, -0.2), np.pi)
    T = look_at_pose((0.0, 0.0, 1.2), (3.0, 0.0, 0.7))
    frame, r = make_frame(bodies + pb, CAM, T, kp, pose_cov=np.diag([1e-4] * 3 + [4e-4] * 3), t=3.0)
    return frame, r


def test_ground_truth_reports_labelled_objects(scene_frame):
    frame, r = scene_frame
    gt = GroundTruthPerception(GroundTruthParams(min_pixels=20))
    assert isinstance(gt, Perception)
    obs, sightings = gt.perceive(frame)
    by_id = {o.source_id: o for o in obs}
    assert set(by_id) == {"book_0", "apple_0"}  # the tiny phone is below min_pixels
    assert gt.stats["object_too_few_pixels"] == 1
    for value, (oid, cls) in r.labels.items():
        if oid in by_id:
            o = by_id[oid]
            assert o.cls == cls and o.t == 3.0 and o.score == 1.0
            surface = r.points_world[r.instance == value].mean(axis=0)
            assert np.linalg.norm(o.mean - surface) < 0.02
            assert o.pose_cov.shape == (6, 6) and np.all(np.linalg.eigvalsh(o.cov) > 0)
            # the pose covariance makes the world covariance larger than the rotated camera one
            R = o.T_world_cam[:3, :3]
            assert np.all(np.linalg.eigvalsh(o.cov - R @ o.cov_cam @ R.T) > -1e-12)
    assert len(sightings) == 1 and gt.stats["person_sightings"] == 1


def test_ignore_classes_and_params_validation(scene_frame):
    frame, _ = scene_frame
    obs, _ = GroundTruthPerception(GroundTruthParams(ignore_classes={"book"})).perceive(frame)
    assert {o.cls for o in obs} == {"apple"}
    with pytest.raises(ValidationError, match="min_pixels"):
        GroundTruthParams(min_pixels=0)
    with pytest.raises(ValidationError, match="params must be a GroundTruthParams"):
        GroundTruthPerception(params={"min_pixels": 3})


def test_instance_regions_skip_unlabelled_values():
    inst = np.zeros((10, 12), np.int32)
    inst[2:5, 3:7] = 4
    inst[6:9, 0:2] = 9
    stats = PerceptionStats()
    (region,) = instance_regions(inst, {4: ("mug_0", "mug")}, stats)
    assert region.area_px == 12 and region.window == (slice(2, 5), slice(3, 7)) and region.mask.all()
    assert stats["object_unlabelled_instance"] == 1


def _bad_frames(frame):
    nan_pose = frame.T_world_cam.copy()
    nan_pose[0, 3] = np.nan
    sheared = frame.T_world_cam.copy()
    sheared[:3, :3] *= 1.5
    bad_cov = np.eye(6)
    bad_cov[0, 0] = -1.0
    empty = np.zeros_like(frame.instance)
    return {
        "skipped_bad_pose": [dataclasses.replace(frame, T_world_cam=nan_pose),
                             dataclasses.replace(frame, T_world_cam=sheared),
                             dataclasses.replace(frame, T_world_cam=np.eye(3))],
        "skipped_bad_pose_cov": [dataclasses.replace(frame, pose_cov=bad_cov),
                                 dataclasses.replace(frame, pose_cov=np.full((6, 6), np.nan))],
        "skipped_no_valid_depth": [dataclasses.replace(frame, depth=np.zeros_like(frame.depth)),
                                   dataclasses.replace(frame, depth=np.full_like(frame.depth, np.nan)),
                                   dataclasses.replace(frame, depth=np.full_like(frame.depth, -1.0))],
        "skipped_bad_depth": [dataclasses.replace(frame, depth=frame.depth[:10]),
                              dataclasses.replace(frame, depth=None)],
        "skipped_not_frame": [None, "frame", {"depth": frame.depth}],
        "empty": [dataclasses.replace(frame, instance=empty, person_keypoints=None)],
    }


@pytest.mark.parametrize("make", [lambda: GroundTruthPerception(), lambda: NoiseModelPerception("hard", rng=1)])
def test_bad_frames_yield_nothing_and_are_counted(scene_frame, make):
    frame, _ = scene_frame
    perception = make()
    cases = _bad_frames(frame)
    for reason, frames in cases.items():
        for f in frames:
            obs, sightings = perception.perceive(f)
            if reason != "empty":
                assert (obs, sightings) == ([], []), reason
        if reason != "empty":
            assert perception.stats[reason] == len(frames), reason
    # an empty instance image: only false positives (noise model), never an exception
    assert all(o.source_id is None for o in perception.perceive(cases["empty"][0])[0])
    # the stream goes on: a good frame after the bad ones still works
    obs, sightings = perception.perceive(frame)
    assert perception.stats.skipped() == sum(len(v) for k, v in cases.items() if k != "empty")
    assert perception.stats["frames"] == sum(len(v) for v in cases.values()) + 2
    assert isinstance(frame, Frame)


def test_invalid_depth_inside_a_mask_is_ignored(scene_frame):
    frame, r = scene_frame
    depth = frame.depth.copy()
    value = next(v for v, (oid, _) in r.labels.items() if oid == "book_0")
    rows, cols = np.nonzero(r.instance == value)
    depth[rows[::2], cols[::2]] = 0.0
    depth[rows[1::3], cols[1::3]] = np.inf
    obs, _ = GroundTruthPerception().perceive(dataclasses.replace(frame, depth=depth))
    book = next(o for o in obs if o.source_id == "book_0")
    assert np.linalg.norm(book.mean - r.points_world[r.instance == value].mean(axis=0)) < 0.02
    # all depth of the object gone: no observation of it, counted
    depth[rows, cols] = 0.0
    gt = GroundTruthPerception()
    obs, _ = gt.perceive(dataclasses.replace(frame, depth=depth))
    assert "book_0" not in {o.source_id for o in obs}
    assert gt.stats["object_too_few_depth_points"] == 1

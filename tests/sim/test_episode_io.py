"""Episode directories: write/read round trip (with and without frames) and clear errors for bad directories."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tmm_prob.errors import FormatError
from tmm_prob.io import seal_directory
from tmm_prob.sim import EPISODE_FORMAT_VERSION, load_episode, save_episode


def test_round_trip_with_frames(short_episode, tmp_path):
    ep = short_episode
    out = save_episode(ep, tmp_path / "ep", save_frames=True)
    assert {p.name for p in out.iterdir()} >= {"episode.json", "steps.json", "map.yaml", "map.pgm", "frames"}
    assert not any(p.suffix == ".pkl" for p in out.rglob("*"))
    back = load_episode(out)
    ids = ep.object_ids
    assert back.config == json.loads(json.dumps(ep.config))
    assert back.household.name == ep.household.name and back.object_ids == ids
    assert back.instance_labels == ep.instance_labels
    assert np.array_equal(back.grid.occupied, ep.grid.occupied)
    assert back.events == ep.events
    for a, b in ((ep.initial_robot_belief, back.initial_robot_belief), (ep.initial_person_belief,
                                                                         back.initial_person_belief),
                 (ep.tidy_state, back.tidy_state)):
        assert np.allclose(a.positions(ids), b.positions(ids), atol=1e-9)
    assert len(back.steps) == len(ep.steps)
    for sa, sb in zip(ep.steps, back.steps):
        assert sb.t == sa.t and sb.person_pose == sa.person_pose and sb.robot_pose == sa.robot_pose
        assert np.allclose(sb.person_keypoints, sa.person_keypoints, atol=1e-6)
        assert np.allclose(sb.robot_T_world_cam, sa.robot_T_world_cam, atol=1e-8)
        assert sb.visible_to_person == sa.visible_to_person
        assert sb.person_visible_to_robot == sa.person_visible_to_robot
        assert np.allclose(sb.true_state.positions(ids), sa.true_state.positions(ids), atol=1e-6)
        assert np.allclose(sb.person_belief.positions(ids), sa.person_belief.positions(ids), atol=1e-6)
        assert [o.n_obs for o in sb.person_belief.objects()] == [o.n_obs for o in sa.person_belief.objects()]
        for fa, fb in ((sa.robot_frame, sb.robot_frame), (sa.person_frame, sb.person_frame)):
            assert np.array_equal(fa.rgb, fb.rgb) and np.array_equal(fa.depth, fb.depth)
            assert np.array_equal(fa.instance, fb.instance) and fb.depth.dtype == np.float32
            assert np.allclose(fa.T_world_cam, fb.T_world_cam, atol=1e-8)
            assert fb.camera == fa.camera and fb.agent == fa.agent
        assert np.allclose(sb.robot_frame.pose_cov, sa.robot_frame.pose_cov)


def test_round_trip_without_frames(short_episode, tmp_path):
    out = save_episode(short_episode, tmp_path / "ep")
    assert not (out / "frames").exists()
    back = load_episode(out)
    assert all(s.robot_frame is None and s.person_frame is None for s in back.steps)
    assert back.person_visible_fraction() == short_episode.person_visible_fraction()


def test_bad_directories(short_episode, tmp_path):
    with pytest.raises(FormatError, match="does not exist"):
        load_episode(tmp_path / "nothing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FormatError, match="not a complete tmm_prob episode folder: no MANIFEST.json"):
        load_episode(empty)
    out = save_episode(short_episode, tmp_path / "ep")
    header = json.loads((out / "episode.json").read_text())
    header["format_version"] = EPISODE_FORMAT_VERSION + 10
    (out / "episode.json").write_text(json.dumps(header))
    with pytest.raises(FormatError, match="episode.json changed after the folder was written"):
        load_episode(out)  # edited after writing: a mixed folder
    seal_directory(out, "episode")  # declared complete as it is: the content is checked
    with pytest.raises(FormatError, match=f"format_version {EPISODE_FORMAT_VERSION + 10} is not supported") as err:
        load_episode(out)
    assert "\n" not in str(err.value)
    (out / "episode.json").write_text("{ truncated")
    seal_directory(out, "episode")
    with pytest.raises(FormatError, match="episode header .* is not valid JSON") as err:
        load_episode(out)
    assert "\n" not in str(err.value)
    out2 = save_episode(short_episode, tmp_path / "ep2")
    body = json.loads((out2 / "steps.json").read_text())
    del body["steps"][0]["robot_pose"]
    (out2 / "steps.json").write_text(json.dumps(body))
    seal_directory(out2, "episode")
    with pytest.raises(FormatError, match="malformed: KeyError"):
        load_episode(out2)

"""HumanBeliefInference and the deterministic baseline on a synthetic walk through the two-room flat."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tmm_prob.belief import BeliefState, ObjectBelief
from tmm_prob.errors import InputTypeError, NotInitializedError, ValidationError
from tmm_prob.estimators.base import UpdateResult
from tmm_prob.human.deterministic import DeterministicHumanBelief
from tmm_prob.human.inference import HumanBeliefInference, HumanInferenceParams
from tmm_prob.human.trajectory import trajectory_from_poses
from tmm_prob.human.visibility import VisibilityParams
from tmm_prob.metrics import coverage, expected_smcc, smcc_per_object

from .conftest import sighting

gtsam = pytest.importorskip("gtsam")
from tmm_prob.estimators.factor_graph import FactorGraphEstimator  # noqa: E402

# tidy place -> where the robot knows it is now
OBJECTS = {
    "mug_0": ("mug", (1.0, 3.6, 0.9), (6.0, 3.0, 0.9)),  # moved into room B, ahead of the walk
    "mug_1": ("mug", (2.0, 0.4, 0.9), (2.0, 0.4, 0.9)),  # unmoved
    "book_0": ("book", (7.0, 0.4, 0.9), (7.4, 3.5, 0.9)),  # moved within room B, ahead
    "plate_0": ("plate", (6.0, 1.0, 0.9), (0.6, 0.5, 0.9)),  # moved into room A, behind the start
}
PARAMS = HumanInferenceParams(visibility=VisibilityParams(fov_deg=100.0))


def _beliefs():
    tidy = BeliefState([ObjectBelief(i, c, a, np.eye(3) * 0.05**2) for i, (c, a, _) in OBJECTS.items()], t=0.0)
    now = BeliefState([ObjectBelief(i, c, b, np.eye(3) * 0.03**2) for i, (c, _, b) in OBJECTS.items()], t=0.0)
    return tidy, now


def _walk():
    """The person walks east along y = 2 m from x = 1.5 to 6.5 m through the door, looking ahead."""
    return [sighting(0.5 * k, (1.5 + 0.5 * k, 2.0), yaw=0.0) for k in range(11)]


def _robot():
    _, now = _beliefs()
    est = FactorGraphEstimator()
    est.initialize(now)
    return est


def _both(flat, params, sightings):
    """Both pipelines on one robot estimator, fed the same sightings from the tidy belief."""
    tidy, _ = _beliefs()
    robot = _robot()
    prob = HumanBeliefInference(robot, flat, params)
    det = DeterministicHumanBelief(robot, flat, params)
    for p in (prob, det):
        p.initialize(tidy)
        for s in sightings:
            p.on_sighting(s)
    return prob, det


@pytest.fixture(scope="module")
def walked(flat):
    return _both(flat, PARAMS, _walk())


def test_moved_objects_ahead_are_seen_and_behind_are_not(walked):
    prob, det = walked
    ps = prob.p_seen()
    assert ps["mug_0"] > 0.8 and ps["book_0"] > 0.8
    assert ps["plate_0"] < 0.2
    assert prob.stats["initially_moved"] == 3
    assert prob.stats["pseudo_observations"] > 0
    assert det.p_seen() == {"mug_0": 1.0, "mug_1": det.p_seen()["mug_1"], "book_0": 1.0, "plate_0": 0.0}


def test_mixture_point_estimate_is_the_heavier_place_never_an_average(walked):
    prob, det = walked
    b = prob.belief()
    ps = prob.p_seen()
    # the mug seen at (6, 3) takes the nearest believed mug place, (2, 0.4) — slot mug_1 — as the
    # person's own update (Algorithm 1, and the baseline on the same view) does; slot mug_0 keeps (1, 3.6)
    expect = {
        "mug_1": ((2.0, 0.4, 0.9), OBJECTS["mug_0"][2], ps["mug_0"]),
        "book_0": (OBJECTS["book_0"][1], OBJECTS["book_0"][2], ps["book_0"]),
    }
    for oid, (old, new, p_new) in expect.items():
        o = b[oid]
        assert len(o.components) == 2
        (c_old, c_new) = o.components
        np.testing.assert_allclose(c_old.mean, old, atol=0.05)
        np.testing.assert_allclose(c_new.mean, new, atol=0.05)
        assert c_new.weight == pytest.approx(p_new) and c_old.weight == pytest.approx(1.0 - p_new)
        top = max(o.components, key=lambda c: c.weight)
        np.testing.assert_array_equal(o.mean, top.mean)  # the heavier place, not an average
        np.testing.assert_array_equal(o.cov, top.cov)
    assert not b["mug_0"].components
    np.testing.assert_allclose(b["mug_0"].mean, OBJECTS["mug_0"][1])
    np.testing.assert_allclose(b["plate_0"].mean, OBJECTS["plate_0"][1], atol=1e-9)
    # behind the person all along: only a far-fetched gaze hypothesis (turned around) reaches it, and the
    # slot is the old place alone (alternatives below w_min are not carried)
    assert ps["plate_0"] < 0.01 and not b["plate_0"].components
    assert smcc_per_object(prob.point_belief(), det.belief()) < 0.05
    assert all(o.cov is None for o in prob.point_belief().objects())


def test_scores_against_a_person_who_saw_what_was_ahead(walked):
    prob, det = walked
    tidy, now = _beliefs()
    # the person's true belief as the simulator defines it: Algorithm 1 fed what the person saw
    # (the moved mug and book ahead); the plate behind stays tidy
    from tmm_prob.estimators.deterministic import DeterministicEstimator
    from tmm_prob.observation import Observation

    person = DeterministicEstimator()
    person.initialize(tidy)
    person.update([Observation(OBJECTS[i][0], np.array(OBJECTS[i][2]), np.eye(3)) for i in ("mug_0", "book_0")], 5.0)
    truth = person.belief()
    assert smcc_per_object(prob.point_belief(), truth) < 0.05
    assert smcc_per_object(det.belief(), truth) < 0.05
    assert smcc_per_object(tidy, truth) > 1.0  # not updating would be far off
    assert coverage(prob.belief(), truth, match="class") >= 0.75
    mean, std = expected_smcc(prob.belief(), truth, n_samples=50, rng=np.random.default_rng(0))
    assert 0.0 < mean < 0.3 and std >= 0.0


def test_trajectory_modes(flat):
    tidy, _ = _beliefs()
    out = {}
    for mode in ("astar", "none", "ground_truth"):
        params = HumanInferenceParams(trajectory_mode=mode, visibility=PARAMS.visibility)
        inf = HumanBeliefInference(_robot(), flat, params)
        inf.initialize(tidy)
        walk = _walk()[::5]  # sightings at x = 1.5, 4.0, 6.5 m
        prev_t = None
        for s in walk:
            poses = None
            if mode == "ground_truth":
                ts = np.linspace(prev_t if prev_t is not None else s.t - 0.25, s.t, 6)[1:]
                xs = 1.5 + ts  # 1 m/s along y = 2
                poses = trajectory_from_poses(ts, np.column_stack([xs, np.full(5, 2.0), np.full(5, 1.6)]),
                                              np.zeros(5), t_start=prev_t)
            inf.on_sighting(s, poses)
            prev_t = s.t
        out[mode] = inf.p_seen()
        assert inf.last_trajectory.mode == mode
    # with the path between sightings, the person has more chances to see than at three poses only
    assert out["astar"]["mug_0"] >= out["none"]["mug_0"] - 1e-9
    assert out["ground_truth"]["book_0"] > 0.5


def test_ground_truth_mode_without_poses_is_skipped_and_counted(flat):
    tidy, _ = _beliefs()
    inf = HumanBeliefInference(_robot(), flat, HumanInferenceParams(trajectory_mode="ground_truth"))
    inf.initialize(tidy)
    inf.on_sighting(sighting(0.0, (1.5, 2.0)))
    assert inf.stats["skipped_no_poses"] == 1


def test_late_discovered_move_replays_the_stored_path(flat):
    """The robot reports a relocation after the person walked past the new place: p_seen is recomputed."""
    tidy, now = _beliefs()
    from tmm_prob.estimators.factor_graph import FactorGraphParams

    robot = FactorGraphEstimator(FactorGraphParams(min_moved_probability=0.5))  # relocates on one detection
    # the robot still believes the mug is tidy: nobody knows it moved yet
    stale = BeliefState([ObjectBelief("mug_0", "mug", OBJECTS["mug_0"][1], np.eye(3) * 0.03**2)] +
                        [o for o in now.objects() if o.id != "mug_0"], t=0.0)
    robot.initialize(stale)
    inf = HumanBeliefInference(robot, flat, PARAMS)
    inf.initialize(tidy)
    for s in _walk()[:9]:
        inf.on_sighting(s)
    assert inf.p_seen()["mug_0"] < 0.5  # the tidy place (1, 3.6) was behind the person
    # the robot now finds the mug at (6, 3): a relocation; the person walked past that place already
    from tmm_prob.observation import Observation

    result = robot.update([Observation("mug", np.array(OBJECTS["mug_0"][2]), np.eye(3) * 0.02**2)], t=4.2)
    assert result.relocated == ["mug_0"]
    inf.observe_robot(result)
    inf.on_sighting(_walk()[9])
    assert inf.stats["moves_detected"] >= 1 and inf.stats["retroactive_p_seen"] >= 1
    assert inf.p_seen()["mug_0"] > 0.5
    # a mug slot of the person's belief now holds the new place as its heavier component
    b = inf.belief()
    holders = [o for o in b.objects() if o.cls == "mug" and np.linalg.norm(o.mean - OBJECTS["mug_0"][2]) < 0.05]
    assert len(holders) == 1 and len(holders[0].components) == 2


def test_observe_robot_marks_a_move(flat):
    tidy, now = _beliefs()
    inf = HumanBeliefInference(_robot(), flat, PARAMS)
    inf.initialize(now)  # the person knows the current state: nothing moved
    assert inf.stats["initially_moved"] == 0
    inf.observe_robot(UpdateResult(t=0.1, relocated=["mug_1"]))
    # looking 18 degrees south of east, the mug (at 2, 0.4; bearing -73 degrees) is 5 degrees outside the
    # edge of the view: possibly seen
    inf.on_sighting(sighting(0.2, (1.5, 2.0), yaw=np.radians(-18.0)))
    assert inf.stats["moves_detected"] == 1
    assert 0.05 < inf.p_seen()["mug_1"] < 0.5
    assert len(inf.belief()["mug_1"].components) == 2


def test_bad_sightings_are_repaired_or_skipped_and_counted(flat):
    tidy, _ = _beliefs()
    inf = HumanBeliefInference(_robot(), flat, PARAMS)
    inf.initialize(tidy)
    assert inf.on_sighting(sighting(0.0, (4.0, 0.8))) == "initialised"  # inside the wall at x = 4 m
    assert inf.track.stats["snapped_position"] == 1
    bad = sighting(0.5, (3.0, 2.0))
    bad.gaze = np.array([np.nan, np.nan, 0.0])
    assert inf.on_sighting(bad) == "accepted"
    assert inf.track.stats["repaired_gaze"] == 1
    assert inf.on_sighting(sighting(0.2, (3.5, 2.0))) == "skipped"  # older than the last
    assert inf.track.stats["skipped_out_of_order"] == 1
    assert inf.on_sighting(sighting(1.0, (40.0, 2.0))) == "skipped"  # far off the map
    assert inf.track.stats["skipped_off_map"] == 1
    assert inf.stats["sighting_skipped"] == 2
    assert np.all(np.isfinite(inf.belief().positions()))


def test_validation(flat):
    with pytest.raises(ValidationError, match="trajectory_mode"):
        HumanInferenceParams(trajectory_mode="teleport")
    with pytest.raises(ValidationError, match="w_min"):
        HumanInferenceParams(w_min=0.0)
    with pytest.raises(InputTypeError, match="grid"):
        HumanBeliefInference(_robot(), "grid")
    with pytest.raises(InputTypeError, match="robot_estimator"):
        HumanBeliefInference(object(), flat)
    inf = HumanBeliefInference(_robot(), flat)
    with pytest.raises(NotInitializedError):
        inf.belief()
    with pytest.raises(ValidationError, match="person_initial lacks"):
        inf.initialize(BeliefState([ObjectBelief("mug_0", "mug", np.zeros(3))]))
    inf.initialize(_beliefs()[0])
    with pytest.raises(InputTypeError, match="result"):
        inf.observe_robot("relocated")


def _stare(params, n=40):
    """A person stands still for ``n`` sightings at 10 Hz looking east; a moved mug sits 8 degrees
    outside the edge of the view (at the same distance throughout)."""
    tidy = BeliefState([ObjectBelief("mug_0", "mug", np.array([1.0, 3.6, 0.9]), np.eye(3) * 0.05**2)], t=0.0)
    yaw_edge = np.radians(50.0 + 8.0)  # fov 100 degrees: the edge is at 50
    at = np.array([2.0 + 2.0 * np.cos(yaw_edge), 2.0 + 2.0 * np.sin(yaw_edge), 0.9])
    robot = FactorGraphEstimator()
    robot.initialize(BeliefState([ObjectBelief("mug_0", "mug", at, np.eye(3) * 0.03**2)], t=0.0))
    return robot, tidy, [sighting(0.1 * k, (2.0, 2.0), yaw=0.0, gaze_sigma=0.05) for k in range(n)]


def test_gaze_hypotheses_keep_consecutive_sightings_correlated(flat):
    """Forty sightings of the same view are one look, not forty chances: with the gaze hypotheses the
    object beyond the edge keeps about the probability of one look; treated as independent samples
    it piles up to near certainty."""
    ps = {}
    for k_hyp in (0, 64):
        params = dataclasses.replace(PARAMS, gaze_hypotheses=k_hyp, head_sigma_rad=0.2, gaze_tau_s=10.0)
        robot, tidy, stare = _stare(params)
        inf = HumanBeliefInference(robot, flat, params)
        inf.initialize(tidy)
        first = None
        for s in stare:
            inf.on_sighting(s)
            first = inf.p_seen()["mug_0"] if first is None else first
        ps[k_hyp] = (first, inf.p_seen()["mug_0"])
    assert ps[0][1] > 0.9  # independent samples: certainty from repetition
    assert 0.05 < ps[64][0] and ps[64][1] < 0.6  # one persistent look: well short of "more likely seen than not"
    assert ps[64][1] < ps[0][1] - 0.3


def test_same_seed_same_belief_and_the_seed_matters(walked, flat):
    prob, _ = walked
    again = HumanBeliefInference(_robot(), flat, PARAMS)
    again.initialize(_beliefs()[0])
    for s in _walk():
        again.on_sighting(s)
    assert again.p_seen() == prob.p_seen()
    assert again.belief().to_dict() == prob.belief().to_dict()
    # at the edge of the view the sampled hypotheses decide: another seed, another (close) value
    edge = {}
    for seed in (0, 0, 7):
        robot, tidy, stare = _stare(PARAMS, n=10)
        inf = HumanBeliefInference(robot, flat, dataclasses.replace(PARAMS, seed=seed, head_sigma_rad=0.2))
        inf.initialize(tidy)
        for s in stare:
            inf.on_sighting(s)
        edge.setdefault(seed, []).append(inf.p_seen()["mug_0"])
    assert edge[0][0] == edge[0][1] and 0.0 < edge[0][0] < 1.0
    assert edge[7][0] != edge[0][0] and abs(edge[7][0] - edge[0][0]) < 0.3


@pytest.mark.parametrize("kwargs, match", [({"gaze_hypotheses": 3}, "gaze_hypotheses"),
                                           ({"gaze_hypotheses": -2}, "gaze_hypotheses"),
                                           ({"gaze_tau_s": 0.0}, "gaze_tau_s"),
                                           ({"seed": -1}, "seed")])
def test_gaze_hypothesis_params_are_validated(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        HumanInferenceParams(**kwargs)


def test_ground_truth_poses_get_no_head_spread(flat):
    """``head_sigma_rad`` models where the eyes point about a torso or path heading; given poses are the eyes'."""
    inf = HumanBeliefInference(_robot(), flat, dataclasses.replace(PARAMS, head_sigma_rad=0.5))
    traj = trajectory_from_poses([0.1, 0.2], [[1.0, 2.0, 1.6], [1.2, 2.0, 1.6]], [0.0, 0.0], heading_sigma_rad=0.05)
    np.testing.assert_allclose(inf._view_sigma(traj), 0.05)
    astar_like = dataclasses.replace(traj, mode="astar")
    np.testing.assert_allclose(inf._view_sigma(astar_like), np.hypot(0.05, 0.5))


def test_the_look_around_widens_what_a_stare_takes_in_but_not_given_poses(flat):
    """``scan_sigma_rad``: a fast second process on each hypothesis' offset.  Over a 4 s stare the
    mug beyond the edge of the view gets a higher p_seen than with the slow offset alone; the
    offsets of ``ground_truth`` poses (the eyes' own) are unchanged, and 0 is the old model exactly."""
    ps = {}
    for scan in (0.0, 0.4):
        params = dataclasses.replace(PARAMS, head_sigma_rad=0.1, scan_sigma_rad=scan, scan_tau_s=0.5)
        robot, tidy, stare = _stare(params)
        inf = HumanBeliefInference(robot, flat, params)
        inf.initialize(tidy)
        for s in stare:
            inf.on_sighting(s)
        ps[scan] = inf.p_seen()["mug_0"]
    assert ps[0.4] > ps[0.0] + 0.2
    traj = trajectory_from_poses([0.1, 0.2, 0.3], [[1.0, 2.0, 1.6]] * 3, [0.0] * 3, heading_sigma_rad=0.05)
    a = HumanBeliefInference(_robot(), flat, dataclasses.replace(PARAMS, scan_sigma_rad=0.0))
    b = HumanBeliefInference(_robot(), flat, dataclasses.replace(PARAMS, scan_sigma_rad=0.5))
    for inf in (a, b):
        inf.initialize(_beliefs()[0])
    np.testing.assert_array_equal(a._offsets(traj), b._offsets(traj))
    with pytest.raises(ValidationError, match="scan_tau_s"):
        HumanInferenceParams(scan_tau_s=0.0)
    with pytest.raises(ValidationError, match="scan_sigma_rad"):
        HumanInferenceParams(scan_sigma_rad=-0.1)


def test_without_view_uncertainty_the_hypotheses_are_the_deterministic_cone(flat):
    """With no heading or head uncertainty every gaze hypothesis is the baseline's cone: p_seen is its binary view."""
    params = dataclasses.replace(PARAMS, trajectory_mode="none", head_sigma_rad=0.0)
    turning = [sighting(0.5 * k, (1.5 + 0.5 * k, 2.0), yaw=0.3 * k, gaze_sigma=1e-9) for k in range(11)]
    prob, det = _both(flat, params, turning)
    assert prob.p_seen() == det.p_seen()
    assert set(det.p_seen().values()) == {0.0, 1.0}
    assert smcc_per_object(prob.point_belief(), det.belief()) < 1e-9


def test_a_seen_object_is_placed_on_its_visible_surface(flat):
    """With class sizes the person's view places a seen object towards their eye (and up, seen from above)."""
    sizes = {"mug": (0.1, 0.1, 0.12), "book": (0.24, 0.17, 0.04), "plate": (0.25, 0.25, 0.03)}
    tidy, now = _beliefs()
    beliefs = {}
    for surface in (True, False):
        robot = _robot()
        prob = HumanBeliefInference(robot, flat, dataclasses.replace(PARAMS, perceived_surface=surface),
                                    class_size_m=sizes)
        prob.initialize(tidy)
        for s in _walk():
            prob.on_sighting(s)
        beliefs[surface] = (prob.point_belief(), robot.belief())
    (b, robot), (b0, _) = beliefs[True], beliefs[False]
    book = b["book_0"].mean - robot["book_0"].mean
    # seen from the walk along y = 2 m, west and south of it and from above: towards the walk, up
    assert book[0] < 0.0 and book[1] < 0.0 and book[2] > 0.0
    assert 0.02 < np.linalg.norm(book) < 0.12
    # without the surface model the person's place is the robot's centre
    np.testing.assert_allclose(b0["book_0"].mean, robot["book_0"].mean, atol=1e-9)
    # the unseen plate keeps its old place either way
    np.testing.assert_allclose(b["plate_0"].mean, OBJECTS["plate_0"][1], atol=1e-9)


def test_class_sizes_are_validated(flat):
    with pytest.raises(ValidationError, match="class_size_m\\['mug'\\]"):
        HumanBeliefInference(_robot(), flat, PARAMS, class_size_m={"mug": (0.1, 0.1)})
    with pytest.raises(ValidationError, match="class_size_m\\['mug'\\]"):
        HumanBeliefInference(_robot(), flat, PARAMS, class_size_m={"mug": (0.1, -0.1, 0.1)})


def test_rendered_view_sees_what_is_ahead_and_not_what_is_behind(flat):
    pytest.importorskip("open3d")
    from tmm_prob.human.rendered import RenderedView, grid_mesh
    from tmm_prob.world.geometry import CameraIntrinsics

    sizes = {"mug": (0.1, 0.1, 0.12), "book": (0.24, 0.17, 0.04), "plate": (0.25, 0.25, 0.03)}
    cam = CameraIntrinsics(120.0, 120.0, 160.0, 120.0, 320, 240)  # a wide view (106° x 90°)
    tidy, _ = _beliefs()
    robot = _robot()
    view = RenderedView(grid_mesh(flat), cam, sizes)
    prob = HumanBeliefInference(robot, flat, PARAMS, class_size_m=sizes, rendered_view=view)
    prob.initialize(tidy)
    for s in _walk():
        prob.on_sighting(s)
    ps = prob.p_seen()
    assert ps["mug_0"] > 0.8 and ps["book_0"] > 0.8
    assert ps["plate_0"] < 0.2
    assert view.stats["samples_rendered"] > 0 and view.stats["scene_builds"] >= 1
    # the same seed gives the same beliefs
    again = HumanBeliefInference(_robot(), flat, PARAMS, class_size_m=sizes,
                                 rendered_view=RenderedView(grid_mesh(flat), cam, sizes))
    again.initialize(tidy)
    for s in _walk():
        again.on_sighting(s)
    assert again.p_seen() == ps
    with pytest.raises(InputTypeError, match="rendered_view"):
        HumanBeliefInference(robot, flat, PARAMS, rendered_view=object())


def test_a_returned_belief_is_not_changed_by_later_sightings(flat):
    """``belief()`` builds its mixtures without re-validation; it must still hand out arrays of its own, so a
    belief taken halfway through the walk stays what it was while the walk goes on and the beliefs change."""
    tidy, _ = _beliefs()
    inf = HumanBeliefInference(_robot(), flat, PARAMS)
    inf.initialize(tidy)
    walk = _walk()
    for s in walk[:4]:
        inf.on_sighting(s)
    half = inf.belief()
    frozen = half.to_dict()
    for s in walk[4:]:
        inf.on_sighting(s)
    assert half.to_dict() == frozen
    assert inf.belief().to_dict() != frozen  # the walk did change the belief
    b = inf.belief()
    state = [v for v in vars(inf).values() if isinstance(v, np.ndarray)]
    arrays = [a for o in b.objects() for c in o.mixture() for a in (c.mean, c.cov)]
    assert not any(np.shares_memory(a, s) for a in arrays for s in state)  # no view of the inference's state
    for o in b.objects():  # every object passes the validating constructors unchanged
        again = ObjectBelief(o.id, o.cls, o.mean, o.cov, o.status, o.last_seen, o.n_obs, o.p_seen, o.components)
        assert again.to_dict() == o.to_dict()

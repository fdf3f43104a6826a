"""The noise model's empirical miss, false-positive and confusion rates match its parameters."""

import numpy as np
import pytest

from tmm_prob.errors import ValidationError
from tmm_prob.perception import (
    PRESETS,
    CameraIntrinsics,
    GroundTruthPerception,
    NoiseModelParams,
    NoiseModelPerception,
)

from .scene import box, floor_and_wall, look_at_pose, make_frame, person, sphere

CAM = CameraIntrinsics.from_fov(160, 120, 60.0)
N_FRAMES = 150


@pytest.fixture(scope="module")
def scene():
    objects = [
        box((2.4, -0.6, 0.55), (0.3, 0.2, 0.25), object_id="book_0", cls="book"),      # large
        box((2.2, 0.1, 0.5), (0.12, 0.12, 0.1), object_id="mug_0", cls="mug"),         # medium
        sphere((2.6, 0.5, 0.5), 0.05, object_id="apple_0", cls="apple"),               # small
        box((3.0, -0.1, 0.45), (0.2, 0.2, 0.03), object_id="plate_0", cls="plate"),     # thin
        box((2.8, 0.9, 0.5), (0.25, 0.15, 0.2), object_id="towel_0", cls="towel"),      # not in any group
        sphere((3.4, -0.9, 0.5), 0.035, object_id="plum_0", cls="plum"),                # tiny
    ]
    pb, kp = person((3.6, 0.3), np.pi * 0.9)
    T = look_at_pose((0.0, 0.0, 1.2), (3.0, 0.0, 0.6))
    frame, r = make_frame(floor_and_wall() + objects + pb, CAM, T, kp, pose_cov=np.diag([1e-4] * 3 + [4e-4] * 3))
    areas = {oid: int(np.count_nonzero(r.instance == v)) for v, (oid, c) in r.labels.items() if c != "person"}
    return frame, r, areas


def _run(params, frame, seed=0, n=N_FRAMES):
    perception = NoiseModelPerception(params, rng=seed)
    reports, outputs = [], []
    for _ in range(n):
        outputs.append(perception.perceive(frame))
        reports.append(perception.last_report)
    return perception, reports, outputs


def test_miss_rate_follows_the_area_model(scene):
    frame, _, areas = scene
    params = NoiseModelParams.preset("paper_like", false_positives_per_frame=0.0, confusion_prob=0.0,
                                     detect_area50_px=60.0, detect_prob_max=0.9, min_pixels=10)
    perception, reports, _ = _run(params, frame)
    records = [c for rep in reports for c in rep.candidates]
    assert {c.object_id for c in records} <= set(areas)
    for c in records:  # the probability used is the model's at the instance's true pixel area
        assert c.p_detect == pytest.approx(float(params.detection_probability(areas[c.object_id])))
    p = np.array([c.p_detect for c in records])
    missed = np.array([not c.detected for c in records])
    expected, sd = float(np.sum(1 - p)), float(np.sqrt(np.sum(p * (1 - p))))
    assert abs(missed.sum() - expected) < 4 * sd
    assert perception.stats["missed_detection"] == missed.sum()
    # per object: the empirical rate is within sampling error of its own probability
    for oid in {c.object_id for c in records}:
        sel = [c for c in records if c.object_id == oid]
        q = sel[0].p_detect
        rate = np.mean([c.detected for c in sel])
        assert abs(rate - q) < 4 * np.sqrt(q * (1 - q) / len(sel)) + 1e-9, oid
    rates = {oid: np.mean([c.detected for c in records if c.object_id == oid]) for oid in areas if
             any(c.object_id == oid for c in records)}
    assert rates["book_0"] > rates["apple_0"]  # small objects are missed more often


def test_false_positive_rate_and_placement(scene):
    frame, r, _ = scene
    lam = 0.8
    params = NoiseModelParams.preset("paper_like", false_positives_per_frame=lam, confusion_prob=0.0,
                                     detect_prob_max=1.0, detect_area50_px=0.0)
    perception, reports, outputs = _run(params, frame)
    drawn = np.array([rep.false_positives_drawn for rep in reports])
    assert abs(drawn.mean() - lam) < 4 * np.sqrt(lam / N_FRAMES)
    fps = [o for obs, _ in outputs for o in obs if o.source_id is None]
    assert len(fps) == perception.stats["false_positive"] >= 0.95 * drawn.sum()
    assert abs(len(fps) / N_FRAMES - lam) < 4 * np.sqrt(lam / N_FRAMES) + 0.05 * lam
    classes = {c for _, c in r.labels.values() if c != "person"}
    assert {o.cls for o in fps} == classes  # real classes only, all of them drawn over 300 frames
    # on visible surfaces: each lies at the rendered depth of its own pixel, never on the person
    pc = np.array([o.point_cam for o in fps])
    uv, z = CAM.project(pc)
    col, row = np.floor(uv).astype(int).T
    dz = np.abs(r.depth[row, col] - z)
    assert np.median(dz) < 0.02 and np.mean(dz < 0.05 + 0.03 * z) > 0.95
    person_value = next(v for v, (_, c) in r.labels.items() if c == "person")
    assert not np.any(r.instance[row, col] == person_value)
    assert all(np.all(np.linalg.eigvalsh(o.cov) > 0) and 0 < o.score < 1 for o in fps)


def test_class_confusion_matches_its_matrix(scene):
    frame, _, _ = scene
    q = 0.3
    params = NoiseModelParams.preset("paper_like", false_positives_per_frame=0.0, confusion_prob=q,
                                     detect_prob_max=1.0, detect_area50_px=0.0)
    _, reports, _ = _run(params, frame)
    records = [c for rep in reports for c in rep.candidates if c.reported_cls is not None]
    grouped = [c for c in records if params.group_of(c.true_cls) is not None]
    confused = [c for c in grouped if c.reported_cls != c.true_cls]
    assert abs(len(confused) / len(grouped) - q) < 4 * np.sqrt(q * (1 - q) / len(grouped))
    assert all(c.reported_cls in params.group_of(c.true_cls) for c in confused)
    assert all(c.reported_cls == c.true_cls for c in records if c.true_cls == "towel")
    # the three-member mug group splits its confusions evenly
    mug = [c.reported_cls for c in confused if c.true_cls == "mug"]
    counts = np.array([mug.count("waterglass"), mug.count("wineglass")])
    assert abs(counts[0] - counts[1]) < 4 * np.sqrt(len(mug) / 4) + 1
    classes = ["mug", "waterglass", "wineglass", "towel"]
    P = params.confusion_matrix(classes)
    np.testing.assert_allclose(P[0], [1 - q, q / 2, q / 2, 0.0])
    np.testing.assert_allclose(P[3], [0, 0, 0, 1.0])


def test_explicit_confusion_pairs(scene):
    frame, _, _ = scene
    params = NoiseModelParams.preset("paper_like", false_positives_per_frame=0.0, detect_prob_max=1.0,
                                     detect_area50_px=0.0, confusion_prob=0.1,
                                     confusion_pairs=(("mug", "wineglass", 0.4),))
    P = params.confusion_matrix(["mug", "waterglass", "wineglass"])
    np.testing.assert_allclose(P[0], [0.6, 0.0, 0.4])  # the explicit row replaces the group rule
    np.testing.assert_allclose(P[1], [0.05, 0.9, 0.05])  # the rest of the group keeps it
    _, reports, _ = _run(params, frame, n=100)
    mugs = [c.reported_cls for rep in reports for c in rep.candidates if c.true_cls == "mug" and c.reported_cls]
    assert set(mugs) <= {"mug", "wineglass"}
    rate = mugs.count("wineglass") / len(mugs)
    assert abs(rate - 0.4) < 4 * np.sqrt(0.24 / len(mugs))
    with pytest.raises(ValidationError, match="sum to"):
        NoiseModelParams(confusion_pairs=(("mug", "plate", 0.7), ("mug", "dishbowl", 0.5)))
    with pytest.raises(ValidationError, match="confusion_pairs"):
        NoiseModelParams(confusion_pairs=(("mug", "mug", 0.1),))


def test_depth_noise_grows_with_range(scene):
    frame, _, _ = scene
    params = NoiseModelParams.preset("hard")
    nm = NoiseModelPerception(params, rng=7)
    noisy = nm.noisy_depth(frame.depth)
    valid = frame.depth > 0
    dropped = valid & (noisy == 0)
    assert abs(dropped.sum() / valid.sum() - params.depth_dropout_prob) < 0.01
    kept = valid & (noisy > 0)
    z = frame.depth[kept].astype(float)
    sigma = params.depth_sigma_base_m + params.depth_sigma_quad_per_m * z**2
    ratio = (noisy[kept] - z) / sigma
    assert abs(np.std(ratio) - 1.0) < 0.05 and abs(np.mean(ratio)) < 0.05
    near, far = z < np.median(z), z >= np.median(z)
    assert np.std(noisy[kept][far] - z[far]) > 1.5 * np.std(noisy[kept][near] - z[near])


def test_same_seed_same_output_and_clean_equals_ground_truth(scene):
    frame, _, _ = scene

    def flat(outputs):
        return [(o.cls, tuple(np.round(o.mean, 12)), o.score) for obs, _ in outputs for o in obs]

    a = _run("hard", frame, seed=5, n=20)[2]
    b = _run("hard", frame, seed=5, n=20)[2]
    c = _run("hard", frame, seed=6, n=20)[2]
    assert flat(a) == flat(b) and flat(a) != flat(c)
    obs_gt, s_gt = GroundTruthPerception().perceive(frame)
    obs_clean, s_clean = NoiseModelPerception("clean", rng=0).perceive(frame)
    assert [(o.source_id, o.cls) for o in obs_clean] == [(o.source_id, o.cls) for o in obs_gt]
    for x, y in zip(obs_clean, obs_gt):
        np.testing.assert_allclose(x.mean, y.mean)
        np.testing.assert_allclose(x.cov, y.cov)
    np.testing.assert_allclose(s_clean[0].position, s_gt[0].position)
    np.testing.assert_allclose(s_clean[0].gaze, s_gt[0].gaze)


def test_keypoint_noise_and_person_misses(scene):
    frame, _, _ = scene
    params = NoiseModelParams.preset("paper_like", false_positives_per_frame=0.0, person_detect_prob=0.8)
    perception, reports, outputs = _run(params, frame, n=150)
    detected = sum(rep.person_detected for rep in reports)
    n = sum(rep.person_candidate for rep in reports)
    q = params.person_detect_prob
    assert n == 150 and abs(detected / n - q) < 4 * np.sqrt(q * (1 - q) / n)
    yaw = np.pi * 0.9
    sightings = [s for _, ss in outputs for s in ss if np.isfinite(s.gaze_sigma_rad)]
    assert len(sightings) > 0.6 * detected
    err = np.array([np.angle(np.exp(1j * (s.heading - yaw))) for s in sightings])
    sig = np.array([s.gaze_sigma_rad for s in sightings])
    assert np.std(err) > np.radians(1.0)  # the noise is there ...
    assert np.mean(np.abs(err) < 2 * sig) > 0.85  # ... and the reported sigma covers it


@pytest.mark.parametrize("kwargs, match", [
    ({"detect_prob_max": 1.5}, "detect_prob_max"),
    ({"false_positives_per_frame": -1.0}, "false_positives_per_frame"),
    ({"fp_radius_px": (5.0, 2.0)}, "fp_radius_px"),
    ({"confusion_groups": (("mug", "plate"), ("mug", "apple"))}, "disjoint"),
    ({"confusion_groups": (("mug",),)}, "confusion_groups"),
    ({"score_concentration": 0.0}, "score_concentration"),
])
def test_params_validate(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        NoiseModelParams(**kwargs)


def test_presets_and_constructor():
    for name in PRESETS:
        assert isinstance(NoiseModelParams.preset(name), NoiseModelParams)
    hard, paper = NoiseModelParams.preset("hard"), NoiseModelParams.preset("paper_like")
    assert hard.detect_prob_max < paper.detect_prob_max and hard.false_positives_per_frame > paper.false_positives_per_frame
    assert NoiseModelParams.preset("hard", confusion_prob=0.0).confusion_prob == 0.0
    with pytest.raises(ValidationError, match="preset"):
        NoiseModelParams.preset("easy")
    with pytest.raises(ValidationError, match="rng"):
        NoiseModelPerception("clean")
    with pytest.raises(ValidationError, match="params"):
        NoiseModelPerception(3.0, rng=0)


def test_cluttered_keeps_the_former_paper_like_values_and_paper_like_is_milder():
    c, p = NoiseModelParams.preset("cluttered"), NoiseModelParams.preset("paper_like")
    assert (c.false_positives_per_frame, c.confusion_prob, c.detect_prob_max, c.detect_area50_px) == (0.3, 0.1, 0.9, 150.0)
    assert (c.depth_sigma_base_m, c.depth_sigma_quad_per_m, c.depth_dropout_prob) == (0.0015, 0.0019, 0.02)
    assert p.false_positives_per_frame < c.false_positives_per_frame and p.confusion_prob <= c.confusion_prob
    assert "cluttered" in PRESETS and NoiseModelPerception("cluttered", rng=0).params == c


def test_scaled_multiplies_the_failure_rates():
    c = NoiseModelParams.preset("cluttered")
    assert c.scaled() == c and c.scaled(s=1.0, fp=1.0) == c
    off = c.scaled(s=0.0)
    assert (off.false_positives_per_frame, off.confusion_prob, off.detect_prob_max, off.detect_area50_px) == (
        0.0, 0.0, 1.0, 0.0)
    assert (off.depth_sigma_quad_per_m, off.mask_dilate_px, off.keypoint_sigma_px) == (
        c.depth_sigma_quad_per_m, c.mask_dilate_px, c.keypoint_sigma_px)  # the sensor's noise stays
    two = c.scaled(s=2.0)
    assert two.false_positives_per_frame == pytest.approx(0.6) and two.confusion_prob == pytest.approx(0.2)
    assert two.detect_prob_max == pytest.approx(0.8) and two.detect_area50_px == pytest.approx(300.0)
    np.testing.assert_allclose(1 - two.detection_probability(1e9), 2 * (1 - c.detection_probability(1e9)))
    alone = c.scaled(fp=0.5, miss=0.0, confusion=0.0)
    assert (alone.false_positives_per_frame, alone.confusion_prob, alone.detect_prob_max) == (0.15, 0.0, 1.0)
    assert c.scaled(s=2.0, fp=0.5).false_positives_per_frame == pytest.approx(0.3)  # s times the knob's own
    assert c.scaled(miss=20.0).detect_prob_max == 0.0 and c.scaled(confusion=20.0).confusion_prob == 1.0
    pairs = NoiseModelParams(confusion_pairs=(("mug", "wineglass", 0.4), ("mug", "plate", 0.2)))
    np.testing.assert_allclose([q for *_, q in pairs.scaled(confusion=0.5).confusion_pairs], [0.2, 0.1])
    np.testing.assert_allclose([q for *_, q in pairs.scaled(confusion=4.0).confusion_pairs], [2 / 3, 1 / 3])
    with pytest.raises(ValidationError, match="scale fp"):
        c.scaled(fp=-1.0)


def test_noise_specs_parse_round_trip_and_validate():
    from tmm_prob.perception.noise_model import noise_spec, parse_noise_spec

    assert parse_noise_spec("paper_like") == ("paper_like", {})
    assert parse_noise_spec("cluttered@fp=0.1,confusion=0") == ("cluttered", {"fp": 0.1, "confusion": 0.0})
    assert noise_spec("paper_like", s=1.0) == "paper_like"
    assert noise_spec("paper_like", confusion=0, s=2, fp=0.5) == "paper_like@s=2,fp=0.5,confusion=0"
    for spec in ("paper_like@s=2,fp=0.5,confusion=0", "hard@miss=3"):
        assert noise_spec(*parse_noise_spec(spec)[:1], **parse_noise_spec(spec)[1]) == spec
    assert NoiseModelParams.from_spec("cluttered@s=2") == NoiseModelParams.preset("cluttered").scaled(s=2)
    assert NoiseModelPerception("cluttered@fp=0", rng=0).params.false_positives_per_frame == 0.0
    for bad, match in [("easy", "preset"), ("paper_like@", "KEY=NUMBER"), ("paper_like@x=1", "KEY=NUMBER"),
                       ("paper_like@fp=-1", ">= 0"), ("paper_like@fp=nan", ">= 0"), ("paper_like@fp=a", ">= 0"),
                       ("paper_like@fp=1,fp=2", "twice"), (3, "string")]:
        with pytest.raises(ValidationError, match=match):
            NoiseModelParams.from_spec(bad)
    with pytest.raises(ValidationError, match="scales"):
        noise_spec("paper_like", level=2)

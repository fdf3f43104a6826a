"""The learned back end (OWLv2 + SAM2 + ViTPose): parameters, box geometry, finding weights, the networks
through transformers, keypoint lifting, and a simulated episode end to end.

The networks are tiny randomly initialised models built from configs and saved with ``save_pretrained``
(the ``tiny_learned_models`` fixture), loaded through the same code path a user's weights take.  Random
weights detect arbitrary boxes, so those tests check types, shapes, references and the pipeline, not
accuracy.  Everything that needs torch skips without it.
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from tmm_prob.errors import ValidationError
from tmm_prob.observation import Observation, PersonSighting
from tmm_prob.perception import CameraIntrinsics, PersonParams, project_keypoints, sighting_from_keypoints
from tmm_prob.perception.learned import (
    LearnedModels,
    LearnedParams,
    LearnedPerception,
    ModelWeightsError,
    box_iou,
    catalogue_classes,
    confirm_people,
    depth_to_rgb,
    nms,
    nms_per_class,
    person_sighting,
    resolve_model,
    resolve_models,
    select_class_detections,
)
from tmm_prob.perception.learned.boxes import box_window, clip_boxes

from .scene import floor_and_wall, look_at_pose, make_frame, person

CAM = CameraIntrinsics.from_fov(320, 240, 70.0)


# -- parameters --------------------------------------------------------------------------------------
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"object_threshold": 1.5}, r"object_threshold must be in \[0, 1\], got 1.5"),
    ({"person_threshold": -0.1}, r"person_threshold must be in \[0, 1\], got -0.1"),
    ({"nms_iou": "x"}, r"nms_iou must be in \[0, 1\], got 'x'"),
    ({"person_confirm_iou": 2}, r"person_confirm_iou must be in \[0, 1\], got 2"),
    ({"keypoint_threshold": True}, r"keypoint_threshold must be in \[0, 1\], got True"),
    ({"min_box_px": -1.0}, r"min_box_px must be >= 0, got -1.0"),
    ({"mask_threshold": float("nan")}, r"mask_threshold must be a finite number, got nan"),
    ({"min_mask_pixels": 0}, r"min_mask_pixels must be an integer >= 1, got 0"),
    ({"max_people": 1.5}, r"max_people must be an integer >= 0, got 1.5"),
    ({"depth_percentiles": (50, 10)}, r"depth_percentiles must satisfy 0 <= low < high <= 100, got \(50, 10\)"),
    ({"query_template": "a photo"}, r"query_template must hold one '\{\}'"),
    ({"person_query": ""}, r"person_query must be a non-empty string, got ''"),
    ({"projection": {}}, r"projection must be a ProjectionParams, got dict"),
])
def test_learned_params_validate(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        LearnedParams(**kwargs)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"device": "gpu"}, r"device must be one of \('auto', 'cpu', 'cuda', 'mps'\), got 'gpu'"),
    ({"detector": ""}, r"detector must be a model id, a folder or None, got ''"),
    ({"model_dir": 3}, r"model_dir must be a model id, a folder or None, got 3"),
    ({"allow_download": "yes"}, r"allow_download must be True or False, got 'yes'"),
])
def test_learned_models_validate(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        LearnedModels(**kwargs)


def test_params_round_trip_through_json():
    params = LearnedParams(object_threshold=0.3, depth_percentiles=(2, 98), person=PersonParams(min_keypoints=3))
    models = LearnedModels(model_dir="weights", segmenter="none", device="cpu")
    assert LearnedParams.from_dict(json.loads(json.dumps(params.to_dict()))) == params
    assert LearnedModels.from_dict(json.loads(json.dumps(models.to_dict()))) == models
    assert LearnedParams().object_threshold == 0.4 and LearnedParams().person_threshold == 0.1  # the paper's
    assert LearnedParams().person_confirm_iou == 0.3
    with pytest.raises(ValidationError, match=r"unknown learned_params field\(s\) \['colour'\]"):
        LearnedParams.from_dict({"colour": 1})
    with pytest.raises(ValidationError, match=r"unknown learned_params.person field\(s\) \['x'\]"):
        LearnedParams.from_dict({"person": {"x": 1}})
    with pytest.raises(ValidationError, match=r"unknown learned_models field\(s\) \['gpu'\]"):
        LearnedModels.from_dict({"gpu": True})


def test_run_config_carries_the_models_and_keeps_old_hashes():
    from tmm_prob.experiments import RunConfig
    from tmm_prob.io import config_hash

    plain = RunConfig(duration_s=2.0)
    assert "learned_models" not in plain.to_dict() and "learned_params" not in plain.to_dict()
    old = {k: v for k, v in plain.to_dict().items()}
    assert config_hash(plain.to_dict()) == config_hash(old)
    cfg = RunConfig(duration_s=2.0, learned_models={"model_dir": "w", "device": "cpu"},
                    learned_params=LearnedParams(object_threshold=0.2))
    assert isinstance(cfg.learned_models, LearnedModels) and cfg.learned_models.model_dir == "w"
    text = json.dumps(cfg.to_dict())  # JSON only
    again = RunConfig.from_dict(json.loads(text))
    assert again == cfg and config_hash(again.to_dict()) == config_hash(cfg.to_dict())
    assert config_hash(cfg.to_dict()) != config_hash(plain.to_dict())
    with pytest.raises(ValidationError, match="unknown learned_models field"):
        RunConfig(learned_models={"detectr": "x"})


def test_catalogue_queries_use_display_names():
    names = catalogue_classes()
    assert names["cutleryfork"] == "cutlery fork" and names["mug"] == "mug" and len(names) == 43
    assert LearnedParams().query(names["wineglass"]) == "a photo of a wine glass"


# -- boxes -------------------------------------------------------------------------------------------
def test_box_iou_by_hand():
    a = np.array([[0, 0, 10, 10], [0, 0, 0, 5]])
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 30]])
    iou = box_iou(a, b)
    np.testing.assert_allclose(iou, [[50 / 150, 0.0], [0.0, 0.0]])


def test_nms_keeps_the_best_per_class_and_ignores_order(rng):
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [30, 30, 40, 40], [0, 0, 10, 10]], float)
    scores = np.array([0.5, 0.9, 0.7, 0.6])
    labels = np.array([0, 0, 0, 1])  # the last is another class on the same spot: kept
    keep = nms_per_class(boxes, scores, labels, 0.3)
    assert keep.tolist() == [1, 2, 3]
    assert nms(boxes, scores, 0.3).tolist() == [1, 2]  # without classes the overlapping 0.6 goes
    assert nms(boxes, scores, 1.0).tolist() == [1, 2, 3, 0]  # IoU never exceeds 1: nothing suppressed
    perm = rng.permutation(4)
    kept = set(perm[nms_per_class(boxes[perm], scores[perm], labels[perm], 0.3)].tolist())
    assert kept == {1, 2, 3}


def test_select_class_detections_thresholds_and_best_query():
    scores = np.array([[0.50, 0.30, 0.05],   # object 0 at 0.5
                       [0.35, 0.39, 0.20],   # best object 0.39 < 0.4; person 0.2
                       [0.10, 0.45, 0.09],   # object 1 at 0.45; person 0.09 < 0.1
                       [0.48, 0.20, 0.00]])  # object 0, overlapping box 0 -> suppressed
    boxes = np.array([[0, 0, 10, 10], [50, 50, 60, 60], [20, 0, 30, 10], [1, 0, 11, 10]], float)
    labels, s, b = select_class_detections(scores, boxes, np.array([0, 1]), 0.4, 0.3)
    assert labels.tolist() == [0, 1] and s.tolist() == [0.5, 0.45]
    np.testing.assert_array_equal(b, boxes[[0, 2]])
    labels, s, _ = select_class_detections(scores, boxes, np.array([2]), 0.1, 0.3)
    assert labels.tolist() == [2] and s.tolist() == [0.2]
    labels, s, _ = select_class_detections(scores, boxes, np.array([0, 1]), 0.5, 0.3)  # >= threshold
    assert s.tolist() == [0.5]
    with pytest.raises(ValidationError, match="scores must have shape"):
        select_class_detections(scores[:2], boxes, np.array([0]), 0.4, 0.3)


def test_people_need_a_depth_detection_overlapping_30_percent():
    rgb = np.array([[0, 0, 10, 20], [100, 0, 110, 20], [200, 0, 210, 20]], float)
    depth = np.array([[0, 5, 10, 25],      # IoU 15/25 = 0.6 with the first
                      [104, 0, 114, 20],   # IoU 60/140 = 0.43 with the second
                      [207, 0, 217, 20]])  # IoU 60/340 = 0.18 with the third
    np.testing.assert_array_equal(confirm_people(rgb, depth, 0.3), [True, True, False])
    np.testing.assert_array_equal(confirm_people(rgb, depth, 0.5), [True, False, False])
    np.testing.assert_array_equal(confirm_people(rgb, np.zeros((0, 4)), 0.3), [False] * 3)


def test_depth_image_for_the_detector():
    d = np.array([[1.0, 2.0, 3.0], [0.0, np.nan, 5.0]], np.float32)
    img = depth_to_rgb(d, (0.0, 100.0))
    assert img.shape == (2, 3, 3) and img.dtype == np.uint8
    assert np.all(img[..., 0] == img[..., 2])
    assert img[0, 0, 0] == 255 and img[1, 2, 0] == 1  # near bright, far dark
    assert img[1, 0, 0] == 0 and img[1, 1, 0] == 0  # no return: black
    assert img[0, 0, 0] > img[0, 1, 0] > img[0, 2, 0]
    assert np.all(depth_to_rgb(np.zeros((4, 4))) == 0)


def test_box_windows():
    assert box_window([2.5, 1.2, 5.0, 3.9], 10, 10) == (slice(1, 4), slice(2, 5))
    assert box_window([-5, -5, 0, 3], 10, 10) is None
    np.testing.assert_array_equal(clip_boxes([[-3, 2, 400, 300]], 240, 320), [[0, 2, 320, 240]])


# -- finding weights ---------------------------------------------------------------------------------
def _fake_cache(root, repo_id):
    folder = root / ("models--" + repo_id.replace("/", "--"))
    (folder / "refs").mkdir(parents=True)
    (folder / "refs" / "main").write_text("abc123")
    (folder / "snapshots" / "abc123").mkdir(parents=True)
    (folder / "snapshots" / "abc123" / "config.json").write_text("{}")


def test_missing_weights_are_one_line_naming_the_model(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(ModelWeightsError, match=r"OWLv2 detector model 'google/owlv2-base-patch16-ensemble' is not on "
                                                r"this machine .*not in the Hugging Face cache") as exc:
        resolve_models(LearnedModels())
    assert "\n" not in str(exc.value) and "hf download google/owlv2-base-patch16-ensemble" in str(exc.value)
    with pytest.raises(ModelWeightsError, match=r"model folder '.*nowhere' \(--model-dir\) does not exist"):
        resolve_models(LearnedModels(model_dir=str(tmp_path / "nowhere")))
    (tmp_path / "w" / "owlv2").mkdir(parents=True)
    (tmp_path / "w" / "owlv2" / "config.json").write_text("{}")
    with pytest.raises(ModelWeightsError, match=r"has no sam2/ folder for the SAM2 segmenter model \(or "
                                                r"--segmenter-model none for box masks\)"):
        resolve_models(LearnedModels(model_dir=str(tmp_path / "w")))
    (tmp_path / "w" / "vitpose").mkdir()
    with pytest.raises(ModelWeightsError, match=r"ViTPose pose model folder '.*vitpose' has no config.json"):
        resolve_models(LearnedModels(model_dir=str(tmp_path / "w"), segmenter="none"))
    with pytest.raises(ModelWeightsError, match=r"model './my/pose' is not on this machine \(no such folder\)"):
        resolve_model(LearnedModels(pose="./my/pose"), "pose")


def test_weights_from_a_folder_or_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.delenv("TRANSFORMERS_OFFLINE", raising=False)
    _fake_cache(tmp_path / "cache", "me/pose-net")
    src = resolve_model(LearnedModels(pose="me/pose-net"), "pose")
    assert src.repo_id == "me/pose-net" and src.local_files_only and src.cache_dir == str(tmp_path / "cache")
    assert src.pretrained_args() == ("me/pose-net", {"cache_dir": str(tmp_path / "cache"), "local_files_only": True})
    assert resolve_model(LearnedModels(segmenter="none"), "segmenter") is None
    assert resolve_model(LearnedModels(segmenter="None"), "segmenter") is None
    with pytest.raises(ModelWeightsError):
        resolve_model(LearnedModels(pose="me/other"), "pose")
    src = resolve_model(LearnedModels(pose="me/other", allow_download=True), "pose")
    assert src.local_files_only is False  # may download: only when asked, and not offline
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(ModelWeightsError):
        resolve_model(LearnedModels(pose="me/other", allow_download=True), "pose")
    (tmp_path / "w" / "detector").mkdir(parents=True)  # the role's name as the folder works too
    (tmp_path / "w" / "detector" / "config.json").write_text("{}")
    src = resolve_model(LearnedModels(model_dir=str(tmp_path / "w")), "detector")
    assert src.path == str((tmp_path / "w" / "detector").resolve())


def test_make_perception_and_the_cli_refuse_missing_weights(tmp_path, capsys, monkeypatch):
    from tmm_prob.cli import main
    from tmm_prob.experiments import RunConfig, Variant, make_jobs, make_perception

    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "cache"))
    with pytest.raises(ModelWeightsError, match="perception 'learned': the OWLv2 detector model"):
        make_perception("learned", 0)
    with pytest.raises(ModelWeightsError, match="has no owlv2/ folder"):
        make_jobs(RunConfig(learned_models=LearnedModels(model_dir=str(tmp_path))),
                  [Variant("factor_graph", "learned")], [0])
    make_jobs(RunConfig(), [Variant("factor_graph", "ground_truth")], [0])  # no learned variant: no look-up
    for argv in (["run", "--perception", "learned", "--model-dir", str(tmp_path)],
                 ["compare", "--pose", "learned", "--pose-model", str(tmp_path / "vp")],
                 ["ablation", "--seeds", "0", "--detection", "ground_truth", "learned", "--pose", "ground_truth",
                  "--model-dir", str(tmp_path), "--workers", "0"]):
        assert main(argv + ["--duration", "1", "--out", str(tmp_path / "out")]) == 1
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "perception 'learned'" in err and "hf download" in err, err
    assert not (tmp_path / "out" / "rows").exists()  # refused before any work
    assert main(["run", "--model-dir", str(tmp_path), "--device", "cpu", "--out", str(tmp_path / "o")]) == 1
    assert "--model-dir, --device are for the learned back end only" in capsys.readouterr().err
    assert main(["run", "--perception", "learned", "--device", "tpu", "--out", str(tmp_path / "o")]) == 1
    assert "--device must be one of" in capsys.readouterr().err


# -- lifting and gaze (numpy only) --------------------------------------------------------------------
def test_keypoints_lifted_with_depth_give_the_torso_gaze():
    """A pose network's keypoints (the true ones projected, with scores) on a ray-cast person: the low-score ones
    are not used; position and gaze match the truth and the shared sighting_from_keypoints."""
    yaw = np.radians(200.0)
    bodies, kp = person((3.0, 0.3), yaw)
    T = look_at_pose((0.0, 0.0, 1.3), (3.0, 0.3, 1.0))
    frame, r = make_frame(floor_and_wall(8.0) + bodies, CAM, T, kp, t=1.5)
    params = LearnedParams()
    uv, visible = project_keypoints(kp, CAM, T, r.depth, params.person.occlusion_tolerances())
    assert visible.sum() >= 15
    scores = np.where(visible, 0.9, 0.0)
    scores[[13, 14]] = 0.2  # knees found with low confidence: below keypoint_threshold 0.3
    person_mask = r.instance == next(v for v, (_, c) in r.labels.items() if c == "person")
    stats = Counter()
    s = person_sighting(frame, uv, scores, params, person_mask, 0.8, stats)
    assert isinstance(s, PersonSighting) and s.t == 1.5 and s.score == 0.8
    assert np.all(np.isnan(s.keypoints[[13, 14]]))
    assert abs(np.angle(np.exp(1j * (s.heading - yaw)))) < np.radians(10.0)
    assert np.linalg.norm(s.position[:2] - kp[[5, 6, 11, 12]].mean(axis=0)[:2]) < 0.1
    ref = sighting_from_keypoints(uv, visible & (scores >= 0.3), r.depth, CAM, T, None, 1.5, params.person,
                                  person_mask, 0.8)
    np.testing.assert_allclose(s.position, ref.position)
    np.testing.assert_allclose(s.gaze, ref.gaze)
    low = np.where(visible, 0.2, 0.0)
    assert person_sighting(frame, uv, low, params, person_mask, 0.8, stats) is None
    assert stats["person_too_few_keypoints"] == 1


# -- the networks through transformers (tiny random models) -------------------------------------------
@pytest.fixture(scope="module")
def tiny_perception(tiny_learned_models):
    return LearnedPerception(LearnedModels(model_dir=str(tiny_learned_models), device="cpu"))


def _image(rng, h=240, w=320):
    return (rng.random((h, w, 3)) * 255).astype(np.uint8)


def test_loads_the_folder_a_user_would_give(tiny_perception, tiny_learned_models):
    p = tiny_perception
    assert p.device == "cpu"
    assert {r: s.path for r, s in p.sources.items()} == {
        r: str((tiny_learned_models / sub).resolve()) for r, sub in
        (("detector", "owlv2"), ("segmenter", "sam2"), ("pose", "vitpose"))}
    assert len(p.queries) == 44 and p.queries[-1] == "a photo of a person" and "a photo of a cutlery fork" in p.queries
    with pytest.raises(ModelWeightsError, match=r"holds a 'owlv2' model, not the ViTPose pose model"):
        LearnedPerception(LearnedModels(model_dir=str(tiny_learned_models), pose=str(tiny_learned_models / "owlv2"),
                                        device="cpu"))


def test_devices():
    pytest.importorskip("torch")
    import torch

    from tmm_prob.perception.learned import select_device

    assert select_device("cpu") == "cpu"
    assert select_device("auto") in ("cuda", "mps", "cpu")
    if not torch.cuda.is_available():
        assert select_device("auto") != "cuda"
        with pytest.raises(ValidationError, match="device 'cuda' is not available"):
            select_device("cuda")
    with pytest.raises(ValidationError, match="device must be one of"):
        select_device("tpu")


def test_detector_equals_the_models_own_forward(tiny_perception, rng):
    """Embedding the queries once changes nothing: the model's forward and its post-processing agree."""
    import torch

    det = tiny_perception.detector
    images = [_image(rng), _image(rng)]
    scores, boxes = det.detect(images)
    assert scores.shape == (2, 16, 44) and boxes.shape == (2, 16, 4)
    inputs = det.processor(text=[list(det.queries)] * 2, images=images, return_tensors="pt")
    with torch.inference_mode():
        out = det.model(**inputs)
    np.testing.assert_allclose(scores, torch.sigmoid(out.logits).numpy(), rtol=1e-5, atol=1e-6)
    ref = det.processor.post_process_grounded_object_detection(out, threshold=0.0, target_sizes=[(240, 320)] * 2)
    for k in range(2):
        np.testing.assert_allclose(boxes[k], ref[k]["boxes"].numpy(), rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(scores[k].max(axis=1), ref[k]["scores"].numpy(), rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(scores[k].argmax(axis=1), ref[k]["labels"].numpy())
    # the tiny head's boxes are its 4 x 4 patch grid over the image padded to 320 x 320: 80 pixels a side
    np.testing.assert_allclose(boxes[..., 2:] - boxes[..., :2], 80.0, atol=0.1)


def test_segmenter_masks_and_the_box_fallback(tiny_perception, rng):
    img = _image(rng)
    boxes = np.array([[10, 20, 90, 120], [200, 100, 300, 230]], float)
    masks, iou = tiny_perception.segmenter.segment(img, boxes)
    assert masks.shape == (2, 240, 320) and masks.dtype == bool and iou.shape == (2,)
    assert tiny_perception.segmenter.segment(img, np.zeros((0, 4)))[0].shape == (0, 240, 320)
    found = tiny_perception.segment(img, [_det(b) for b in boxes], 240, 320)
    for (window, mask), b in zip(found, boxes):
        assert window == box_window(b, 240, 320) and mask.shape == (window[0].stop - window[0].start,
                                                                     window[1].stop - window[1].start)


def _det(box):
    from tmm_prob.perception.learned import BoxDetection

    return BoxDetection("mug", 0.9, np.asarray(box, float))


def test_segmenter_preprocessing_equals_sam2_processor(tiny_learned_models, rng):
    """Without torchvision the segmenter prepares SAM2's inputs itself; with it, Sam2Processor does: the same."""
    pytest.importorskip("torchvision")
    import torch
    from transformers import Sam2Processor

    from tmm_prob.perception.learned.networks import Sam2Segmenter
    from tmm_prob.perception.learned.weights import resolve_model

    src = resolve_model(LearnedModels(model_dir=str(tiny_learned_models)), "segmenter")
    with_proc = Sam2Segmenter.load(src, "cpu")
    assert isinstance(with_proc.processor, Sam2Processor)
    own = Sam2Segmenter(with_proc.model, None, "cpu", json.loads((tiny_learned_models / "sam2" /
                                                                   "preprocessor_config.json").read_text()))
    img = _image(rng)
    boxes = np.array([[10, 20, 90, 120], [200, 100, 300, 230]], float)
    (pa, ba), (pb, bb) = with_proc._inputs(img, boxes), own._inputs(img, boxes)
    assert pa.shape == pb.shape and float(torch.max(torch.abs(pa - pb))) < 2.0 / 255 / 0.224
    np.testing.assert_allclose(ba.numpy(), bb.numpy(), rtol=1e-6)
    ma, _ = with_proc.segment(img, boxes)
    mb, _ = own.segment(img, boxes)
    assert np.mean(ma == mb) > 0.99


def test_pose_keypoints_and_scores(tiny_perception, rng):
    img = _image(rng)
    boxes = np.array([[40, 30, 120, 230], [200, 20, 260, 200]], float)
    kp, sc = tiny_perception.pose.estimate(img, boxes)
    assert kp.shape == (2, 17, 2) and sc.shape == (2, 17) and np.all(np.isfinite(kp))
    for b, k in zip(boxes, kp):  # image pixels, near the box as ViTPose crops it (x 1.25, to its 3:4 aspect)
        c, half = 0.5 * (b[:2] + b[2:]), 0.5 * (b[2:] - b[:2])
        half = 1.25 * np.maximum(half, [half[1] * 0.75, half[0] / 0.75])
        assert np.all(np.abs(k - c) <= 1.25 * half)  # random heatmaps: sub-pixel refinement may leave the crop a little
    assert tiny_perception.pose.estimate(img, np.zeros((0, 4)))[0].shape == (0, 17, 2)


def test_bad_frames_never_raise(tiny_perception):
    from dataclasses import replace

    yaw = np.radians(180.0)
    bodies, kp = person((3.0, 0.0), yaw)
    frame, _ = make_frame(floor_and_wall(8.0) + bodies, CAM, look_at_pose((0, 0, 1.3), (3, 0, 1)), kp)
    p = tiny_perception
    before = Counter(p.stats)
    assert p.perceive(frame) == ([], [])  # no RGB image
    assert p.perceive(replace(frame, rgb=np.zeros((10, 10, 3), np.uint8))) == ([], [])
    assert p.perceive("not a frame") == ([], [])
    gained = Counter(p.stats)
    gained.subtract(before)
    assert gained["skipped_no_rgb"] == 1 and gained["skipped_bad_rgb"] == 1 and gained["skipped_not_frame"] == 1


# -- end to end ------------------------------------------------------------------------------------------
def test_a_simulated_episode_runs_through_learned_perception(tiny_learned_models):
    """Both estimators on a short episode with learned detection and pose: detections, SAM2 masks, located
    observations and person sightings flow through the same run_variants as the other back ends."""
    from tmm_prob.experiments import ESTIMATORS, RunConfig, Variant, run_variants
    from tmm_prob.sim import simulate

    # random weights: thresholds down so that something is detected, and keypoints count wherever they land
    params = LearnedParams(object_threshold=0.0, person_threshold=0.0, person_confirm_iou=0.0, keypoint_threshold=0.0,
                           person=PersonParams(min_keypoints=1, depth_window_px=6, keypoint_sigma_px=3.0))
    config = RunConfig(duration_s=1.5, rate_hz=2.0, metrics_every=2, expected_smcc_samples=8, checkpoints=2,
                       learned_models=LearnedModels(model_dir=str(tiny_learned_models), device="cpu"),
                       learned_params=params)
    variants = [Variant(e, "learned", "learned") for e in ESTIMATORS]
    episode = simulate(config.scenario, seed=config.seed, duration_s=config.duration_s, rate_hz=config.rate_hz)
    result = run_variants(config, variants, episode=episode)
    n = len(result.variants[variants[0].name].frames["t"])
    assert n >= 3
    for v in variants:
        vr = result.variants[v.name]
        stats = vr.stats
        assert stats["perception.frames"] == n and stats["perception.detector_objects"] > 0
        assert stats["perception.observations"] > 0 and stats["perception.person_keypoints_run"] > 0
        assert sum(vr.frames["n_observations"]) == stats["perception.observations"]
        assert sum(vr.frames["n_sightings"]) == stats["perception.person_sightings"] > 0
        assert np.all(np.isfinite(vr.frames["smcc_robot"]))
    assert result.config.learned_params == params
    # the same back end, frame by frame: the observation types
    frame = episode.steps[0].robot_frame
    p = LearnedPerception(config.learned_models, params)
    obs, sightings = p.perceive(frame)
    assert obs and all(isinstance(o, Observation) and o.cls in p.classes and o.point_cam is not None for o in obs)
    assert all(isinstance(s, PersonSighting) for s in sightings)
    assert p.last_report.objects and all(d.mask_px > 0 for d in p.last_report.objects)
    assert set(p.last_report.timings_ms) >= {"detector", "segmenter", "total"}


def test_the_cli_runs_the_learned_rows_with_local_weights(tiny_learned_models, tmp_path, capsys):
    """``ablation --detection ... learned --model-dir DIR``: the learned rows run where the weights are, and the
    run's config records them."""
    from tmm_prob.cli import main
    from tmm_prob.experiments import load_rows

    argv = ["ablation", "--seeds", "0", "--duration", "1", "--rate", "2", "--detection", "learned", "--pose",
            "learned", "--trajectory", "none", "--workers", "0", "--model-dir", str(tiny_learned_models),
            "--device", "cpu", "--out", str(tmp_path / "abl")]
    assert main(argv) == 0, capsys.readouterr().err
    rows = load_rows(tmp_path / "abl")
    assert set(rows["detection"]) == set(rows["pose"]) == {"learned"}
    assert sorted(rows["estimator"]) == ["deterministic", "factor_graph"]
    assert "| learned | learned | none |" in (tmp_path / "abl" / "table.md").read_text()
    record = json.loads(next((tmp_path / "abl" / "rows").glob("*.json")).read_text())
    assert record["config"]["learned_models"]["model_dir"] == str(tiny_learned_models)

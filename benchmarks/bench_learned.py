"""Speed of the learned perception back end (issue 18): each network per frame, on CPU and on a GPU where present.

On the robot frames of a short simulated episode (320 x 240), per device (``cpu``, and ``cuda`` / ``mps``
when torch sees one), median wall-clock milliseconds of:

* ``detector`` — OWLv2 on the frame's batch of two images (RGB and the contrast-scaled depth image), all
  44 text queries (embedded once, when the detector is built);
* ``segmenter`` — SAM2 prompted by the frame's true object and person boxes (from the instance image, so
  that the number of prompts is the scene's and not a random network's), all boxes in one call;
* ``pose`` — ViTPose on the person's true box;
* ``perceive`` — the whole back end (:class:`~tmm_prob.perception.learned.LearnedPerception`), detection
  to observations and sightings, and the frame rate it allows.

Models (``--models``): ``full-size`` (the default) builds random models of the real architectures —
OWLv2 base-patch16 at 960 pixels, SAM 2.1 Hiera-tiny at 1024, ViTPose-B at 256 x 192: the real compute
without the real weights, since random and trained weights of one architecture cost the same; ``tiny``
(the default of ``--quick``) uses :func:`~tmm_prob.perception.learned.tiny.save_tiny_models` (the code
path, not the real cost); ``--model-dir DIR`` times real weights (``owlv2/``, ``sam2/``, ``vitpose/``).

Run ``python benchmarks/bench_learned.py`` (``--quick`` for a smoke run).  Prints medians and writes
``benchmarks/results/bench_learned.json``; without torch and transformers it records that it was skipped.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tmm_prob.observation import PERSON_CLASS  # noqa: E402
from tmm_prob.perception.ground_truth import instance_regions  # noqa: E402
from tmm_prob.perception.learned import LearnedModels, LearnedPerception  # noqa: E402
from tmm_prob.perception.learned.boxes import depth_to_rgb  # noqa: E402

MODEL_KINDS = ("full-size", "tiny")


def _true_boxes(frame) -> tuple[np.ndarray, np.ndarray | None]:
    """The frame's object boxes (N, 4) and the person's box (or None), from the instance image."""
    objects, person = [], None
    for r in instance_regions(frame.instance, frame.instance_labels):
        rows, cols = r.window
        box = [cols.start, rows.start, cols.stop, rows.stop]
        if r.cls == PERSON_CLASS:
            person = np.array([box], float)
        elif r.area_px >= 30:
            objects.append(box)
    return np.array(objects, float).reshape(-1, 4), person


def _median(x) -> float | None:
    return float(np.median(x)) if len(x) else None


def _params(module) -> int:
    return int(sum(p.numel() for p in module.parameters()))


def time_device(models: LearnedModels, frames: list, warmup: int = 1) -> dict:
    """Per-network and whole-frame timings of the back end on ``models.device``."""
    import torch

    t0 = time.perf_counter()
    perception = LearnedPerception(models)
    load_s = time.perf_counter() - t0
    sync = torch.cuda.synchronize if perception.device == "cuda" else (lambda: None)
    times: dict[str, list[float]] = {"detector": [], "segmenter": [], "pose": [], "perceive": []}
    n_boxes = []
    for k, frame in enumerate(frames):
        record = k >= warmup
        rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth)
        objects, person = _true_boxes(frame)
        prompts = objects if person is None else np.vstack([objects, person])

        def timed(name, fn, *args, record=record):
            sync()
            t = time.perf_counter()
            fn(*args)
            sync()
            if record:
                times[name].append(1e3 * (time.perf_counter() - t))

        timed("detector", perception.detector.detect, [rgb, depth_to_rgb(depth)])
        if perception.segmenter is not None and len(prompts):
            timed("segmenter", perception.segmenter.segment, rgb, prompts)
        if person is not None:
            timed("pose", perception.pose.estimate, rgb, person)
        timed("perceive", perception.perceive, frame)
        if record:
            n_boxes.append(len(prompts))
    per = {name: _median(v) for name, v in times.items()}
    return {
        "device": perception.device,
        "load_s": load_s,
        "median_ms": per,
        "frames_per_s": (1e3 / per["perceive"]) if per["perceive"] else None,
        "segmenter_prompts_per_frame": float(np.mean(n_boxes)) if n_boxes else 0.0,
        "n_timed_frames": len(times["perceive"]),
        "parameters": {"detector": _params(perception.detector.model),
                       "segmenter": _params(perception.segmenter.model) if perception.segmenter else 0,
                       "pose": _params(perception.pose.model)},
        "input_sizes": {"detector": [perception.detector.processor.image_processor.size["height"],
                                     perception.detector.processor.image_processor.size["width"]],
                        "segmenter": list(perception.segmenter.input_size) if perception.segmenter else None},
        "stats": dict(perception.stats),
    }


def devices_available() -> list[str]:
    """``cpu`` and every accelerator torch sees."""
    import torch

    out = ["cpu"]
    if torch.cuda.is_available():
        out.append("cuda")
    if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
        out.append("mps")
    return out


def run(quick: bool = False, seed: int = 0, model_dir: str | None = None, models: str | None = None,
        frames: int | None = None, devices: list[str] | None = None) -> dict:
    import torch

    from tmm_prob.sim import simulate

    models = models or ("tiny" if quick else "full-size")
    if models not in MODEL_KINDS:
        raise SystemExit(f"--models must be one of {MODEL_KINDS}, got {models!r}")
    full_size = models == "full-size"
    n_frames = frames or (2 if quick else 3)
    rate = 2.0
    episode = simulate("ParentsAreOut", seed=seed, duration_s=(n_frames + 1) / rate, rate_hz=rate)
    steps = episode.steps[:n_frames + 1]  # the first frame warms up
    shots = [dataclasses.replace(s.robot_frame, T_world_cam_true=s.robot_T_world_cam) for s in steps]
    tmp = None
    if model_dir is None:
        from tmm_prob.perception.learned.tiny import save_full_size_models, save_tiny_models

        tmp = tempfile.TemporaryDirectory(prefix="bench_learned_")
        t0 = time.perf_counter()
        model_dir = str((save_full_size_models if full_size else save_tiny_models)(tmp.name, seed))
        build_s = time.perf_counter() - t0
        kind = "full-size random (real architectures)" if full_size else "tiny random"
    else:
        build_s, kind = 0.0, f"weights from {model_dir}"
    try:
        results = {d: time_device(LearnedModels(model_dir=model_dir, device=d), shots)
                   for d in (devices or devices_available())}
    finally:
        if tmp is not None:
            tmp.cleanup()
    cam = shots[0].camera
    return {
        "benchmark": "bench_learned",
        "quick": quick,
        "seed": seed,
        "models": kind,
        "build_s": build_s,
        "image": [cam.width, cam.height],
        "n_frames": len(shots) - 1,
        "devices": results,
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "torch": torch.__version__, "torch_threads": torch.get_num_threads()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two frames, tiny models (smoke run)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model-dir", default=None, metavar="DIR", help="real weights: owlv2/, sam2/, vitpose/")
    parser.add_argument("--models", choices=MODEL_KINDS, default=None,
                        help="random models without --model-dir: full-size (the real architectures, ~250 M "
                             "parameters; default) or tiny (default with --quick)")
    parser.add_argument("--frames", type=int, default=None,
                        help="timed frames after one warm-up (default 3, --quick 2)")
    parser.add_argument("--device", action="append", default=None, dest="devices",
                        help="a device to time (repeatable; default cpu and every GPU torch sees)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_learned.json")
    args = parser.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    try:
        import torch  # noqa: F401
        import transformers  # noqa: F401
    except ImportError as exc:
        print(f"bench_learned skipped: {exc.name} is not installed (pip install 'tmm_prob[perception]')")
        args.out.write_text(json.dumps({"benchmark": "bench_learned", "quick": args.quick,
                                        "skipped": f"{exc.name} is not installed"}, indent=2))
        return 0
    result = run(args.quick, args.seed, args.model_dir, args.models, args.frames, args.devices)
    print(f"learned perception, {result['models']} models, {result['image'][0]}x{result['image'][1]}, "
          f"{result['n_frames']} frames:")
    for name, d in result["devices"].items():
        m = d["median_ms"]
        fmt = {k: ("–" if v is None else f"{v:.1f}") for k, v in m.items()}
        fps = "–" if d["frames_per_s"] is None else f"{d['frames_per_s']:.2f}"
        print(f"{name:>5}: detector {fmt['detector']} ms, segmenter {fmt['segmenter']} ms "
              f"({d['segmenter_prompts_per_frame']:.1f} boxes), pose {fmt['pose']} ms, "
              f"whole frame {fmt['perceive']} ms = {fps} frames/s")
    args.out.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

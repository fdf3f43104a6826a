"""Arguments shared by the experiment commands, and the progress bar."""

from __future__ import annotations

import argparse
import functools
import sys
from typing import Any

from ..experiments import ESTIMATORS, LEARNED, PERCEPTION_CHOICES, TRAJECTORY_MODES, RunConfig

SCENARIOS = ("ParentsAreOut", "StaticWalkthrough", "CleanUp")


def add_episode_args(p: argparse.ArgumentParser, seed: bool = True) -> None:
    """--scenario, --seed, --household, --duration, --rate."""
    p.add_argument("--scenario", default="ParentsAreOut", choices=SCENARIOS, help="scenario (default ParentsAreOut)")
    if seed:
        p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--household", default="default", help="built-in household name or a household JSON path")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="episode length, seconds")
    p.add_argument("--rate", type=float, default=10.0, metavar="HZ", help="frames per second (default 10)")
    p.add_argument("--metrics-every", type=int, default=5, metavar="K",
                   help="compute coverage/NEES/expected SMCC every K frames (default 5)")


def add_pipeline_args(p: argparse.ArgumentParser) -> None:
    """--perception, --pose, --trajectory, and the learned back end's model options."""
    p.add_argument("--perception", default="ground_truth", choices=PERCEPTION_CHOICES,
                   help="object detection back end (default ground_truth)")
    p.add_argument("--pose", default=None, choices=PERCEPTION_CHOICES,
                   help="person-pose back end (default: the --perception back end)")
    p.add_argument("--trajectory", default="astar", choices=TRAJECTORY_MODES,
                   help="human trajectory between sightings (default astar)")
    add_learned_args(p)


#: LearnedModels fields and the flags that set them.
_LEARNED_FLAGS = {"model_dir": "--model-dir", "detector": "--detector-model", "segmenter": "--segmenter-model",
                  "pose": "--pose-model", "device": "--device"}


def add_learned_args(p: argparse.ArgumentParser) -> None:
    """--model-dir, --detector-model, --segmenter-model, --pose-model, --device (the ``learned`` back end)."""
    g = p.add_argument_group(
        "learned perception (OWLv2 + SAM2 + ViTPose)",
        "where the weights of the 'learned' back end are: a Hugging Face model id already in the local cache "
        "(HF_HOME), or a folder written by save_pretrained / `hf download ID --local-dir DIR`; nothing is downloaded")
    g.add_argument("--model-dir", metavar="DIR", help="a folder with owlv2/, sam2/ and vitpose/ sub-folders")
    g.add_argument("--detector-model", metavar="ID|DIR",
                   help="OWLv2 weights (default DIR/owlv2, else google/owlv2-base-patch16-ensemble)")
    g.add_argument("--segmenter-model", metavar="ID|DIR",
                   help="SAM2 weights, or 'none' for box masks (default DIR/sam2, else facebook/sam2.1-hiera-tiny)")
    g.add_argument("--pose-model", metavar="ID|DIR",
                   help="ViTPose weights, COCO-17 (default DIR/vitpose, else usyd-community/vitpose-base-simple)")
    g.add_argument("--device", default="auto", help="auto (cuda, else mps, else cpu; default), cpu, cuda or mps")


def _learned_requested(args: argparse.Namespace) -> bool:
    specs: list = []
    for name in ("perception", "pose", "detection"):
        value = getattr(args, name, None)
        specs.extend(value if isinstance(value, list) else [value])
    return LEARNED in specs


def learned_models_from_args(args: argparse.Namespace):
    """The :class:`~tmm_prob.perception.learned.LearnedModels` of the arguments when a ``learned`` back end is
    asked for (else None); model options without one are refused."""
    from ..errors import ValidationError

    dests = {"model_dir": "model_dir", "detector": "detector_model", "segmenter": "segmenter_model",
             "pose": "pose_model"}
    given = {field: getattr(args, dest) for field, dest in dests.items() if getattr(args, dest, None) is not None}
    device = getattr(args, "device", "auto")
    if not _learned_requested(args):
        if given or device != "auto":
            flags = [_LEARNED_FLAGS[k] for k in given] + (["--device"] if device != "auto" else [])
            raise ValidationError(f"{', '.join(flags)} {'is' if len(flags) == 1 else 'are'} for the learned back end "
                                  "only: add --perception learned or --pose learned (ablation: --detection/--pose "
                                  "... learned)")
        return None
    from ..perception.learned import LearnedModels

    try:
        return LearnedModels(device=device, **given)
    except ValidationError as exc:
        msg = str(exc)
        for name, flag in _LEARNED_FLAGS.items():
            if msg.startswith(name + " "):
                msg = flag + msg[len(name):]
        raise ValidationError(msg) from None


#: RunConfig fields and the flags that set them (so that errors name the flag the user typed).
_FLAGS = {"duration_s": "--duration", "rate_hz": "--rate", "metrics_every": "--metrics-every", "seed": "--seed"}


def config_from_args(args: argparse.Namespace, seed: int | None = None) -> RunConfig:
    """The run config of the arguments, checked before any work (the household file is read).

    A bad value is reported under the flag's own name (``--duration``, not ``duration_s``)."""
    from ..errors import ValidationError
    from ..sim.household import load_household

    for hh in getattr(args, "households", None) or [args.household]:
        load_household(hh)
    learned_models = learned_models_from_args(args)
    try:
        return RunConfig(
            scenario=args.scenario,
            seed=args.seed if seed is None else seed,
            household=args.household,
            duration_s=args.duration,
            rate_hz=args.rate,
            metrics_every=args.metrics_every,
            learned_models=learned_models,
        )
    except ValidationError as exc:
        msg = str(exc)
        for name, flag in _FLAGS.items():
            if msg.startswith(name):
                msg = flag + msg[len(name):]
        raise ValidationError(msg) from None


#: ``tmm-prob --progress``: ``auto`` (bars only when stderr is a terminal), ``always`` or ``never``.
PROGRESS = "auto"


def progress_bar(desc: str, total: int | None = None, disable: bool | None = None, unit: str = "frame") -> Any:
    """A tqdm wrapper for an iterable, to stderr, with the total and an ETA where the length is known;
    off when stderr is not a terminal unless ``tmm-prob --progress always``."""
    from tqdm import tqdm

    if disable is None:
        disable = PROGRESS == "never" or (PROGRESS == "auto" and not sys.stderr.isatty())
    return functools.partial(tqdm, desc=desc, total=total, disable=disable, leave=False, unit=unit)


def add_output_args(p: argparse.ArgumentParser, what: str, default: str | None = None) -> None:
    """--out (required unless ``default``) and --overwrite."""
    p.add_argument("--out", required=default is None, default=default, metavar="DIR",
                   help=f"{what} (written when complete; default {default})" if default else
                   f"{what} (written when complete)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing non-empty --out folder (a complete one of the same run is always replaced)")


def check_out(args: argparse.Namespace, kinds: tuple[str, ...], config: RunConfig) -> None:
    """Refuse, before any work, an --out that cannot be written or that holds something else without --overwrite."""
    from ..io import check_output_dir, same_output

    check_output_dir(args.out, args.overwrite or same_output(args.out, kinds, config.to_dict()), field="--out")


def check_sweep_out(path: str) -> None:
    """A sweep folder: created, or resumed when it exists; refused when it is a file or cannot be written."""
    from ..io import check_output_dir

    check_output_dir(path, overwrite=True, field="--out")


def run_jobs(jobs: list, args: argparse.Namespace, desc: str, rows_dir=None) -> tuple[list, list]:
    """Run sweep jobs on ``args.scheduler`` / ``args.workers`` with an episode progress bar; ``(rows, errors)``.

    With ``rows_dir`` every finished job is saved at once and a re-run resumes (``args.force`` re-runs all)."""
    from ..experiments import run_sweep

    return run_sweep(jobs, scheduler=args.scheduler, max_workers=args.workers,
                     progress=progress_bar(desc, total=len(jobs), unit="episode"), rows_dir=rows_dir,
                     force=getattr(args, "force", False))


def parse_seeds(text: str) -> list[int]:
    """``"0-9"`` or ``"0,3,5"`` -> list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                lo, hi = part.split("-")
                seeds.extend(range(int(lo), int(hi) + 1))
            elif part.strip():
                seeds.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must look like 0-9 or 0,3,5, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"seeds must be non-negative integers, got {text!r}")
    return seeds


__all__ = ["ESTIMATORS", "SCENARIOS", "add_episode_args", "add_learned_args", "add_output_args", "add_pipeline_args",
           "check_out", "check_sweep_out", "config_from_args", "learned_models_from_args", "progress_bar",
           "parse_seeds", "run_jobs"]

"""Arguments shared by the experiment commands, and the progress bar."""

from __future__ import annotations

import argparse
import functools
import sys
from typing import Any

from ..experiments import ESTIMATORS, PERCEPTION_CHOICES, TRAJECTORY_MODES, RunConfig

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
    """--perception, --pose, --trajectory."""
    p.add_argument("--perception", default="ground_truth", choices=PERCEPTION_CHOICES,
                   help="object detection back end (default ground_truth)")
    p.add_argument("--pose", default=None, choices=PERCEPTION_CHOICES,
                   help="person-pose back end (default: the --perception back end)")
    p.add_argument("--trajectory", default="astar", choices=TRAJECTORY_MODES,
                   help="human trajectory between sightings (default astar)")


def config_from_args(args: argparse.Namespace, seed: int | None = None) -> RunConfig:
    return RunConfig(
        scenario=args.scenario,
        seed=args.seed if seed is None else seed,
        household=args.household,
        duration_s=args.duration,
        rate_hz=args.rate,
        metrics_every=args.metrics_every,
    )


def progress_bar(desc: str, total: int | None = None, disable: bool | None = None) -> Any:
    """A tqdm wrapper for an iterable (to stderr; off when stderr is not a terminal unless forced)."""
    from tqdm import tqdm

    if disable is None:
        disable = not sys.stderr.isatty()
    return functools.partial(tqdm, desc=desc, total=total, disable=disable, leave=False, unit="frame")


def run_jobs(jobs: list, args: argparse.Namespace, desc: str) -> tuple[list, list]:
    """Run sweep jobs on ``args.scheduler`` / ``args.workers`` with an episode progress bar; ``(rows, errors)``."""
    from tqdm import tqdm

    from ..experiments import run_sweep

    return run_sweep(jobs, scheduler=args.scheduler, max_workers=args.workers,
                     progress=functools.partial(tqdm, total=len(jobs), desc=desc, unit="episode"))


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


__all__ = ["ESTIMATORS", "SCENARIOS", "add_episode_args", "add_pipeline_args", "config_from_args",
           "progress_bar", "parse_seeds"]

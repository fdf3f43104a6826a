"""``tmm-prob simulate SCENARIO --seed N --out EPISODE``: simulate a household episode and write it to a folder.

An EPISODE folder holds what the simulator produced (poses, true states, the person's belief and, with
--save-frames, the RGB-D and instance images); it holds no estimates.  ``tmm-prob run --episode EPISODE`` (or
``compare --episode EPISODE``) runs the estimators on it and writes a RUN folder; that needs --save-frames here.
"""

from __future__ import annotations

import argparse

from ..errors import ValidationError


def register(sub: argparse._SubParsersAction) -> None:
    from ..sim.simulator import SCENARIOS

    p = sub.add_parser("simulate", description=__doc__,
                       help="simulate an episode and write an EPISODE folder (read back by `run/compare --episode`)")
    p.add_argument("scenario", choices=SCENARIOS, metavar="SCENARIO", help=f"one of {', '.join(SCENARIOS)}")
    p.add_argument("--seed", type=int, required=True, help="random seed (non-negative integer)")
    p.add_argument("--out", required=True, metavar="EPISODE",
                   help="EPISODE folder to write the episode to (appears when complete)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing non-empty --out folder")
    p.add_argument("--household", default="default", metavar="NAME|PATH",
                   help="a built-in household name or a household JSON file (default: default)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="episode length in seconds (default: per scenario, 60 s / 60 s / 300 s)")
    p.add_argument("--rate", type=float, default=10.0, metavar="HZ", help="steps per second (default 10)")
    p.add_argument("--save-frames", action="store_true",
                   help="also write every frame's RGB, depth and instance images (needed by `run/compare --episode`)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (same as tmm-prob --progress never)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..io import check_output_dir
    from ..sim import EpisodeWriter, iter_episode
    from .common import progress_bar

    if args.duration is not None and args.duration <= 0:
        raise ValidationError(f"--duration must be a positive number of seconds, got {args.duration!r}")
    check_output_dir(args.out, args.overwrite, field="--out")
    stream = iter_episode(args.scenario, args.seed, household=args.household, duration_s=args.duration,
                          rate_hz=args.rate, render=args.save_frames)
    with EpisodeWriter(args.out, stream.tidy_state.ids, save_frames=args.save_frames,
                       overwrite=args.overwrite) as writer:
        bar = progress_bar(f"{args.scenario} seed {args.seed}", total=stream.n_steps, unit="step",
                           disable=True if args.no_progress else None)
        for step in bar(stream):
            writer.add(step)
        out = writer.close(config=stream.config, household=stream.household, grid=stream.grid,
                           initial_robot_belief=stream.initial_robot_belief,
                           initial_person_belief=stream.initial_person_belief, tidy_state=stream.tidy_state,
                           events=stream.events, instance_labels=stream.instance_labels, stats=stream.stats)
    moved = sum(1 for e in stream.events if e.by == "setup")
    print(f"wrote {stream.n_steps} steps ({stream.duration_s:g} s, {len(stream.events)} relocations, "
          f"{moved} before the start) to {out}")
    return 0

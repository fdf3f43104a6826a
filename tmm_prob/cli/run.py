"""``tmm-prob run`` (one estimator) and ``tmm-prob compare`` (both, side by side) on one episode.

The episode is simulated from --scenario, --seed, --household, --duration and --rate, or read from an
EPISODE folder written by ``tmm-prob simulate --save-frames`` (``--episode EPISODE``; it replaces those five
options, and the result's config is the episode's).  ``run`` writes a result folder, ``compare`` a report
folder; either is a RUN folder that ``tmm-prob assist RUN`` reads.
"""

from __future__ import annotations

import argparse

from ..errors import ValidationError
from ..experiments import (ESTIMATORS, RESULT_KINDS, RunConfig, Variant, default_render_threads, default_sim_process,
                           run_variants)
from ..report import markdown_table, summary_table, write_report
from .common import (
    add_episode_args,
    add_output_args,
    add_pipeline_args,
    check_out,
    config_from_args,
    learned_models_from_args,
    progress_bar,
)

#: The options that --episode replaces: (option, args attribute, field of the episode's config).
EPISODE_OPTIONS = (("--scenario", "scenario", "scenario"), ("--seed", "seed", "seed"),
                   ("--household", "household", "household"), ("--duration", "duration", "duration_s"),
                   ("--rate", "rate", "rate_hz"))


def _add_episode_source(p: argparse.ArgumentParser) -> None:
    """--scenario ... --rate (what to simulate) or --episode EPISODE (a simulated episode to read)."""
    add_episode_args(p)
    # None = not given, so that --episode can tell a conflicting option from a default; run() fills the defaults
    p.set_defaults(simulate_defaults={dest: p.get_default(dest) for _, dest, _ in EPISODE_OPTIONS},
                   **{dest: None for _, dest, _ in EPISODE_OPTIONS})
    p.add_argument("--episode", metavar="EPISODE",
                   help="read this episode folder (written by `tmm-prob simulate --save-frames`) instead of "
                        "simulating one; it replaces --scenario, --seed, --household, --duration and --rate")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", description=__doc__,
                       help="one estimator on one episode (simulated, or --episode EPISODE); writes a RUN folder")
    p.add_argument("--estimator", default="factor_graph", choices=ESTIMATORS, help="default factor_graph")
    _add_episode_source(p)
    add_pipeline_args(p)
    add_output_args(p, "RUN folder to write the result to")
    p.set_defaults(func=run, estimators=None)
    q = sub.add_parser("compare", help="both estimators on identical inputs of one episode; writes a report (a RUN "
                                       "folder)", description=__doc__)
    _add_episode_source(q)
    add_pipeline_args(q)
    add_output_args(q, "RUN folder to write the report to")
    q.set_defaults(func=run, estimator=None, estimators=ESTIMATORS)


def _read_episode(args: argparse.Namespace):
    """The config (from the episode's own) and the loaded episode of ``--episode``, checked before loading frames."""
    from ..errors import FormatError
    from ..io import read_manifest
    from ..sim import load_episode

    try:
        files = read_manifest(args.episode, "episode", check_files=False)["files"]
    except FormatError as exc:
        if "holds a 'result'" in str(exc) or "holds a 'report'" in str(exc):
            raise ValidationError(f"--episode {args.episode}: this is a RUN folder (written by `tmm-prob run` or "
                                  "`compare`), not a simulated episode; give a folder written by `tmm-prob simulate`"
                                  ) from None
        raise FormatError(f"--episode: {exc}") from None
    if not any(f.startswith("frames/robot_") for f in files):
        raise ValidationError(f"--episode {args.episode} holds no frames (the perception back ends need the robot's "
                              "images); simulate it again with `tmm-prob simulate ... --save-frames`")
    header = load_episode(args.episode, load_frames=False).config
    for option, dest, key in EPISODE_OPTIONS:
        given = getattr(args, dest)
        if given is not None and given != header[key]:
            raise ValidationError(f"{option} {given!r} conflicts with the episode's {key} {header[key]!r}: "
                                  "--episode replaces --scenario, --seed, --household, --duration and --rate")
    config = RunConfig(scenario=header["scenario"], seed=int(header["seed"]), household=str(header["household"]),
                       duration_s=float(header["duration_s"]), rate_hz=float(header["rate_hz"]),
                       metrics_every=args.metrics_every, learned_models=learned_models_from_args(args))
    return config, lambda: load_episode(args.episode, agents=("robot",))


def run(args: argparse.Namespace) -> int:
    if args.episode is None:
        given = {dest: getattr(args, dest) for _, dest, _ in EPISODE_OPTIONS}
        filled = {d: args.simulate_defaults[d] if v is None else v for d, v in given.items()}
        config, load = config_from_args(argparse.Namespace(**{**vars(args), **filled})), (lambda: None)
    else:
        config, load = _read_episode(args)
    pose = args.pose or args.perception
    names = args.estimators or (args.estimator,)
    variants = [Variant(e, args.perception, pose, args.trajectory) for e in names]
    check_out(args, RESULT_KINDS, config)
    result = run_variants(config, variants, progress=progress_bar(args.command), episode=load(),
                          render_threads=default_render_threads(), sim_process=default_sim_process())
    if args.command == "compare":
        out = write_report(result, args.out, overwrite=args.overwrite)
    else:
        out = result.save(args.out, overwrite=args.overwrite)
    heads, cells = summary_table(result.summary())
    print(markdown_table(heads, cells))
    print(f"results in {out}")
    return 0

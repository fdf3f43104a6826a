"""``tmm-prob run-bag`` (a ROS 2 bag through perception and both beliefs) and ``tmm-prob export-bag``
(a simulated episode as a ROS 2 bag, to test a robot pipeline end to end without a robot).

Neither needs a ROS installation (the ``rosbags`` library: ``pip install 'tmm_prob[ros]'``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ValidationError
from .common import add_learned_args, learned_models_from_args, progress_bar


def register(sub: argparse._SubParsersAction) -> None:
    from ..experiments import ESTIMATORS, PERCEPTION_CHOICES
    from ..replay import STREAM_TRAJECTORIES

    p = sub.add_parser("run-bag", help="run perception and both beliefs on a ROS 2 bag (no ROS needed)",
                       description=__doc__)
    p.add_argument("bag", metavar="BAG", help="a rosbag2 folder (sqlite3 or mcap storage)")
    p.add_argument("--map", required=True, metavar="MAP.yaml", help="the house's occupancy map (map_server format)")
    p.add_argument("--initial", required=True, metavar="OBJECTS.json",
                   help="β_initial: the known objects as a belief JSON (where the robot starts)")
    p.add_argument("--person-initial", metavar="BELIEF.json",
                   help="what the person believes at the start (default: --initial)")
    p.add_argument("--estimator", default="factor_graph", choices=ESTIMATORS, help="default factor_graph")
    p.add_argument("--perception", default="ground_truth", choices=PERCEPTION_CHOICES,
                   help="object detection back end (ground_truth needs a bag from export-bag; a real robot's "
                        "bag needs learned)")
    p.add_argument("--pose", default=None, choices=PERCEPTION_CHOICES, help="person-pose back end (default: --perception)")
    p.add_argument("--trajectory", default="astar", choices=STREAM_TRAJECTORIES, help="default astar")
    p.add_argument("--topic", action="append", default=[], metavar="FIELD=VALUE",
                   help="override one field of BagTopics (defaults: a Stretch RE2's head camera, which is also what "
                        "export-bag writes), e.g. --topic rgb_topic=/head/rgb (repeatable)")
    p.add_argument("--checkpoint-every", type=float, default=5.0, metavar="S",
                   help="keep both beliefs every S seconds of bag time (default 5)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (written when complete)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing non-empty --out folder")
    add_learned_args(p)
    p.set_defaults(func=run_bag)

    q = sub.add_parser("export-bag", help="write a simulated episode as a ROS 2 bag with its map and β_initial",
                       description=__doc__)
    q.add_argument("episode", metavar="EPISODE", help="a folder written by `tmm-prob simulate --save-frames`")
    q.add_argument("--out", required=True, metavar="DIR",
                   help="folder for bag/ (the rosbag2), map.yaml + map.pgm, initial.json and person_initial.json")
    q.add_argument("--storage", default="sqlite3", choices=("sqlite3", "mcap"), help="rosbag2 storage (default sqlite3)")
    q.add_argument("--overwrite", action="store_true", help="replace an existing non-empty --out folder")
    q.set_defaults(func=export_bag)


def topics_from_args(overrides: list[str]):
    """The default :class:`~tmm_prob.io.rosbag.BagTopics` with the ``--topic FIELD=VALUE`` overrides."""
    import dataclasses

    from ..io.rosbag import BagTopics

    topics = BagTopics()  # a bag from export-bag has these topic names too; its camera pose with covariance
    # (``camera_pose_topic``) is read whenever a bag has it
    fields = {f.name: f for f in dataclasses.fields(BagTopics)}
    changes = {}
    for item in overrides:
        name, sep, value = item.partition("=")
        if not sep or name not in fields:
            raise ValidationError(f"--topic must be FIELD=VALUE with FIELD one of {sorted(fields)}, got {item!r}")
        current = getattr(topics, name)
        if value.lower() in ("none", ""):
            changes[name] = None
        elif isinstance(current, float) or name.endswith(("_s", "_m", "_rad")):
            try:
                changes[name] = float(value)
            except ValueError:
                raise ValidationError(f"--topic {name} must be a number, got {value!r}") from None
        else:
            changes[name] = value
    return dataclasses.replace(topics, **changes)


def run_bag(args: argparse.Namespace) -> int:
    from collections import Counter

    from ..belief import load_belief
    from ..io import check_output_dir
    from ..io.rosbag import bag_summary, read_bag
    from ..replay import run_frames
    from ..world.occupancy import load_map

    check_output_dir(args.out, args.overwrite, field="--out")
    learned_models = learned_models_from_args(args)
    topics = topics_from_args(args.topic)
    grid = load_map(args.map)
    initial = load_belief(args.initial)
    person = load_belief(args.person_initial) if args.person_initial else None
    summary = bag_summary(args.bag)
    n = _count(summary, topics)
    stats: Counter = Counter()
    result = run_frames(read_bag(args.bag, topics, stats=stats), initial, grid, initial_person=person,
                        estimator=args.estimator, perception=args.perception, pose=args.pose,
                        trajectory=args.trajectory, checkpoint_every_s=args.checkpoint_every,
                        learned_models=learned_models,
                        source={"bag": str(Path(args.bag).resolve()), "topics": args.topic},
                        progress=progress_bar("run-bag", total=n), stats=stats)
    out = result.save(args.out, overwrite=args.overwrite)
    skipped = {k: v for k, v in result.stats.items() if k.startswith("skipped") and v}
    print(f"{len(result.frames['t'])} frames, {sum(result.frames['n_sightings'])} sightings of the person, "
          f"{len(result.checkpoints)} checkpoints; beliefs in {out}/beliefs")
    if skipped:
        print("skipped frames: " + ", ".join(f"{k} {v}" for k, v in sorted(skipped.items())))
    return 0


def _count(summary: dict, topics) -> int | None:
    """The number of depth images in the bag (the progress bar's total), where the summary says."""
    entry = (summary.get("topics") or {}).get(topics.depth_topic)
    return entry["count"] if isinstance(entry, dict) and isinstance(entry.get("count"), int) else None


def export_bag(args: argparse.Namespace) -> int:
    from ..belief import save_belief
    from ..io import atomic_directory, check_output_dir
    from ..io.rosbag import export_bag as write_bag
    from ..sim import load_episode
    from ..world.occupancy import save_map

    check_output_dir(args.out, args.overwrite, field="--out")
    episode = load_episode(args.episode, agents=("robot",))
    if not all(s.robot_frame is not None for s in episode.steps):
        raise ValidationError(f"EPISODE {args.episode} lacks the robot's frames; simulate it with `tmm-prob simulate ... "
                              "--save-frames`")
    with atomic_directory(args.out, "bag_export", episode.config, overwrite=args.overwrite) as tmp:
        write_bag(episode, tmp / "bag", storage=args.storage)
        save_map(episode.grid, tmp / "map.yaml")
        save_belief(episode.initial_robot_belief, tmp / "initial.json")
        save_belief(episode.initial_person_belief, tmp / "person_initial.json")
    out = Path(args.out)
    print(f"wrote {len(episode.steps)} frames as a {args.storage} bag to {out / 'bag'}; run it with\n"
          f"  tmm-prob run-bag {out / 'bag'} --map {out / 'map.yaml'} --initial {out / 'initial.json'} "
          f"--person-initial {out / 'person_initial.json'} --out RUN")
    return 0

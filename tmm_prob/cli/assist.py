"""``tmm-prob assist`` (what to tell the person for an activity) and ``tmm-prob assist-eval`` (Table II).

Both read RUN folders: the result or report folders that ``tmm-prob run``, ``compare`` or ``demo`` write, with
the estimated beliefs under ``beliefs/``.  A simulated episode (``tmm-prob simulate``) holds no estimated
beliefs; ``tmm-prob run --episode EPISODE --out RUN`` turns it into a RUN folder.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from ..errors import ValidationError


def _add_reasoner_args(p: argparse.ArgumentParser, many: bool) -> None:
    from ..assist.assistance import REASONER_NAMES
    from ..assist.prompts import PROMPT_STYLES

    if many:
        p.add_argument("--reasoners", default="embedding,random",
                       help=f"comma-separated, from {', '.join(REASONER_NAMES)} (default: embedding,random)")
    else:
        p.add_argument("--reasoner", default="embedding", choices=REASONER_NAMES, help="default: embedding")
        p.add_argument("--threshold", type=float, help="decision threshold (default: the reasoner's)")
    p.add_argument("--nli-model", help="NLI model id or local directory (default: the paper's deBERTa-v3)")
    p.add_argument("--embedding-model", help="sentence-transformers directory (default: bundled all-MiniLM-L6-v2)")
    p.add_argument("--ollama-model", help="Ollama model tag (default: qwen2.5:32b)")
    p.add_argument("--ollama-url", help="Ollama server (default: http://127.0.0.1:11434)")
    p.add_argument("--ollama-timeout-s", type=float, help="seconds per request (default: 120)")
    p.add_argument("--style", default="list_cot", choices=PROMPT_STYLES, help="LLM prompt style (default list_cot)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random reasoner / LLM / query generator")


def _add_unaware_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rule", default="deterministic", choices=("deterministic", "probabilistic"),
                   help="O_unaware rule (default deterministic)")
    p.add_argument("--distance-m", type=float, default=1.0, help="distance threshold, metres (default 1.0)")
    p.add_argument("--p-wrong", type=float, default=0.5,
                   help="probabilistic rule: report when P(belief wrong) exceeds this (default 0.5)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("assist", help="what the person is unaware of that matters for an activity (reads a RUN folder)",
                       description="Print the unaware objects that matter for ACTIVITY, with scores, from the beliefs "
                                   "of RUN (a folder written by `tmm-prob run`, `compare` or `demo`).")
    p.add_argument("run", nargs="?", metavar="RUN",
                   help="a RUN folder written by `tmm-prob run/compare/demo` (with beliefs/*.json); not a simulated "
                        "episode (run `tmm-prob run --episode EPISODE --out RUN` on one first)")
    p.add_argument("--activity", required=True, help='e.g. "washing the dishes"')
    p.add_argument("--checkpoint", type=int, help="use checkpoint K instead of the final beliefs")
    p.add_argument("--robot-belief", metavar="FILE", help="β_robot JSON (instead of RUN)")
    p.add_argument("--human-belief", metavar="FILE", help="β̂_human JSON (instead of RUN)")
    p.add_argument("--all", action="store_true", help="also list the unaware objects not chosen")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    _add_reasoner_args(p, many=False)
    _add_unaware_args(p)
    p.set_defaults(func=run_assist)

    e = sub.add_parser("assist-eval", help="precision/recall/F1 of the relevance reasoners (Table II)",
                       description="Evaluate relevance reasoners on the belief checkpoints of RUN folders or on "
                                   "seeded synthetic queries; thresholds chosen by leave-one-activity-out "
                                   "cross-validation.")
    e.add_argument("--runs", "--episodes", dest="runs", nargs="*", default=[], metavar="RUN",
                   help="RUN folders written by `tmm-prob run/compare/demo` (--episodes is an older name)")
    e.add_argument("--synthetic-episodes", type=int, default=4,
                   help="without --runs: number of seeded synthetic episodes (default 4)")
    e.add_argument("--checkpoints", type=int, default=6, help="synthetic checkpoints per episode (default 6)")
    e.add_argument("--no-cv", action="store_true", help="use each reasoner's fixed threshold (not honest tuning)")
    e.add_argument("--per-activity", action="store_true", help="print the per-activity breakdown")
    e.add_argument("--out", metavar="FILE", help="write the results as JSON")
    _add_reasoner_args(e, many=True)
    _add_unaware_args(e)
    e.set_defaults(func=run_eval)


def _refuse_episode(path: str) -> None:
    """A simulated episode given where a RUN folder belongs: a one-line error pointing at ``run --episode``."""
    from ..io import MANIFEST_NAME, read_json

    d = Path(path)
    kind = None
    if (d / MANIFEST_NAME).is_file():
        manifest = read_json(d / MANIFEST_NAME, "manifest")
        kind = manifest.get("kind") if isinstance(manifest, dict) else None
    if kind == "episode" or (kind is None and (d / "episode.json").is_file() and (d / "steps.json").is_file()):
        raise ValidationError(f"{path} is a simulated episode, not a RUN folder (no estimated beliefs); run "
                              f"`tmm-prob run --episode {path} --out RUN` first, then `tmm-prob assist RUN`")


def _unaware_params(args):
    from ..assist.unaware import UnawareParams

    return UnawareParams(rule=args.rule, distance_threshold_m=args.distance_m, probability_threshold=args.p_wrong)


def _reasoner(name: str, args, threshold=None):
    from ..assist.assistance import make_reasoner

    model = {"nli": args.nli_model, "embedding": args.embedding_model, "ollama": args.ollama_model}.get(name)
    return make_reasoner(name, threshold=threshold, model=model, style=args.style, url=args.ollama_url,
                         timeout_s=args.ollama_timeout_s, seed=args.seed)


def run_assist(args: argparse.Namespace) -> int:
    from ..assist.assistance import advise
    from ..assist.episode_io import beliefs_dir, load_checkpoint_pairs, load_final_pair
    from ..belief import load_belief

    if args.robot_belief or args.human_belief:
        if not (args.robot_belief and args.human_belief) or args.run:
            raise ValidationError("give either RUN or both --robot-belief and --human-belief")
        robot, human = load_belief(args.robot_belief), load_belief(args.human_belief)
    elif args.run is None:
        raise ValidationError("give RUN or both --robot-belief and --human-belief")
    else:
        _refuse_episode(args.run)
        if args.checkpoint is None:
            robot, human = load_final_pair(args.run)
        else:
            pairs = {k: (r, h) for k, r, h in load_checkpoint_pairs(args.run)}
            if args.checkpoint not in pairs:
                raise ValidationError(f"--checkpoint: no checkpoint {args.checkpoint} in {beliefs_dir(args.run)}; "
                                      f"have {sorted(pairs)}")
            robot, human = pairs[args.checkpoint]
    advice = advise(robot, human, args.activity, _reasoner(args.reasoner, args, args.threshold),
                    _unaware_params(args))
    if args.json:
        print(json.dumps(advice.to_dict(), indent=1))
        return 0
    tell = advice.to_tell
    print(f"activity: {advice.activity}  ({len(advice.unaware)} unaware objects, reasoner {args.reasoner})")
    if not tell:
        print("nothing to tell: no unaware object matters for this activity")
    for u, s in tell:
        x, y, z = u.location
        print(f"  tell: {u.id:<24} {u.cls:<18} is at ({x:.2f}, {y:.2f}, {z:.2f})  score={s:.3f}  "
              f"p_wrong={u.p_wrong:.2f}")
    if args.all:
        for u, s, m in zip(advice.unaware, advice.selection.scores, advice.selection.mask):
            if not m:
                print(f"  skip: {u.id:<24} {u.cls:<18} score={s:.3f}")
    return 0


def run_eval(args: argparse.Namespace) -> int:
    from ..assist.activities import load_activity_map
    from ..assist.episode_io import load_checkpoint_pairs
    from ..assist.evaluation import SyntheticParams, evaluate, queries_from_checkpoints, synthetic_queries
    from ..assist.report import comparison_table, per_activity_table

    if args.out:  # before the work
        from ..io import check_output_dir

        target = Path(args.out)
        if target.is_dir():
            raise ValidationError(f"--out {args.out!r} is a folder; give a file name")
        check_output_dir(target.parent / f".{target.name}.check", field="--out")
    amap = load_activity_map()
    stats: Counter = Counter()
    unaware = _unaware_params(args)
    if args.runs:
        queries = []
        for run in args.runs:
            _refuse_episode(run)
            pairs = [(r, h) for _, r, h in load_checkpoint_pairs(run)]
            queries += queries_from_checkpoints(pairs, list(amap.activities), unaware, source=f"{run}/", stats=stats)
        source = {"runs": list(args.runs)}
    else:
        sp = SyntheticParams(n_episodes=args.synthetic_episodes, n_checkpoints=args.checkpoints)
        queries = synthetic_queries(amap, sp, seed=args.seed, unaware=unaware, stats=stats)
        source = {"synthetic": {"n_episodes": sp.n_episodes, "n_checkpoints": sp.n_checkpoints, "seed": args.seed}}
    if not queries:
        raise ValidationError("no queries: no checkpoint has an unaware object")
    names = [n.strip() for n in args.reasoners.split(",") if n.strip()]
    results = [evaluate(_reasoner(n, args), queries, amap, cross_validate=not args.no_cv) for n in names]
    print(comparison_table(results, amap.paper_reference))
    if args.per_activity:
        for r in results:
            print()
            print(per_activity_table(r))
    if args.out:
        payload = {"source": source, "unaware": vars(unaware), "n_queries": len(queries), "stats": dict(stats),
                   "results": [r.to_dict() for r in results]}
        from ..io import write_json_atomic

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(args.out, payload)
    return 0

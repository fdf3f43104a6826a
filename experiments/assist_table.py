"""Reproduce the active-assistance comparison (the paper's Table II) with this project's reasoners.

Queries come from episode runs (``--episodes RUN ...``, each with
``beliefs/checkpoint_<k>_{robot,human_inferred}.json``) or, by default, from
the seeded synthetic generator (``tmm_prob.assist.synthetic_queries``), once
per seed.  Every reasoner is scored with micro-averaged precision / recall /
F1; the threshold of a tunable reasoner is chosen leave-one-activity-out.
Reasoners whose model or server is not available are reported as skipped,
with the reason.  Also reported: the "vocabulary" view (one query per
activity holding every object class once) and the threshold fitted on all
activities (the shipped default; never used for scoring).

Writes ``results.json`` (config, per-seed and pooled results) and
``table.md`` to ``--out`` (default ``results/assist_table``).

    python experiments/assist_table.py            # 5 seeds x 4 episodes x 6 checkpoints
    python experiments/assist_table.py --quick    # 1 seed, 1 episode, 2 checkpoints
    python experiments/assist_table.py --sim-episodes 4 --out results/assist_table_sim   # simulated ParentsAreOut
    python experiments/assist_table.py --nli-model PATH --ollama-url http://127.0.0.1:11434
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from tmm_prob.assist import (
    PROMPT_STYLES,
    Query,
    ReasonerError,
    Scores,
    SyntheticParams,
    UnawareParams,
    comparison_table,
    evaluate,
    fit_threshold,
    load_activity_map,
    load_checkpoint_pairs,
    make_reasoner,
    per_activity_table,
    queries_from_checkpoints,
    synthetic_queries,
)
from tmm_prob.assist.evaluation import EvaluationResult

log = logging.getLogger("assist_table")


def _pool(results: list[EvaluationResult]) -> EvaluationResult:
    """Sum the counts of one reasoner's results over seeds (micro average over every query)."""
    acts = list(results[0].per_activity)
    per = {}
    for a in acts:
        s = [r.per_activity[a] for r in results]
        per[a] = Scores(sum(x.tp for x in s), sum(x.fp for x in s), sum(x.fn for x in s), sum(x.n_queries for x in s))
    o = [r.overall for r in results]
    overall = Scores(sum(x.tp for x in o), sum(x.fp for x in o), sum(x.fn for x in o), sum(x.n_queries for x in o))
    stats = sum((r.stats for r in results), Counter())
    th = {a: float(np.mean([r.thresholds[a] for r in results])) for a in acts}
    return EvaluationResult(results[0].reasoner, overall, per, th, results[0].cross_validated, stats)


def build_reasoners(args) -> list[tuple[str, dict]]:
    specs = [("embedding", {}), ("random", {})]
    if args.nli_model or args.try_default_nli:
        specs.append(("nli", {"model": args.nli_model}))
    if args.ollama_url:
        for style in args.styles:
            specs.append(("ollama", {"model": args.ollama_model, "style": style, "url": args.ollama_url}))
    return specs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="1 seed, 1 episode, 2 checkpoints, embedding + random")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--n-episodes", type=int, default=4)
    p.add_argument("--n-checkpoints", type=int, default=6)
    p.add_argument("--episodes", nargs="*", default=[], metavar="RUN", help="episode run directories")
    p.add_argument("--sim-episodes", type=int, default=0, metavar="N",
                   help="simulate N episodes (seeds 0..N-1) and use oracle beliefs: β_true as β_robot and the "
                        "person's ground-truth belief as β̂_human")
    p.add_argument("--scenario", default="ParentsAreOut", help="simulated scenario (default ParentsAreOut)")
    p.add_argument("--sim-rate-hz", type=float, default=2.0, help="simulation rate (default 2 Hz)")
    p.add_argument("--rule", default="deterministic", choices=("deterministic", "probabilistic"))
    p.add_argument("--distance-m", type=float, default=1.0)
    p.add_argument("--nli-model", help="NLI model id or directory")
    p.add_argument("--try-default-nli", action="store_true", help="try the paper's deBERTa-v3 from the local HF cache")
    p.add_argument("--ollama-url", help="evaluate the LLM rows against this Ollama server")
    p.add_argument("--ollama-model", default="qwen2.5:32b")
    p.add_argument("--styles", nargs="+", default=list(PROMPT_STYLES), choices=PROMPT_STYLES)
    p.add_argument("--out", default="results/assist_table")
    p.add_argument("--readme-block", metavar="NAME", help="also write the comparison table into this README block")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.quick:
        args.seeds, args.n_episodes, args.n_checkpoints = args.seeds[:1], 1, 2

    amap = load_activity_map()
    unaware = UnawareParams(rule=args.rule, distance_threshold_m=args.distance_m)
    stats: Counter = Counter()
    if args.sim_episodes:
        from tmm_prob.assist import checkpoint_indices
        from tmm_prob.sim import simulate

        runs = {"simulated": []}
        for seed in range(args.sim_episodes):
            ep = simulate(args.scenario, seed=seed, rate_hz=args.sim_rate_hz, render=False)
            ks = checkpoint_indices(len(ep.steps), args.n_checkpoints)
            pairs = [(ep.steps[k].true_state, ep.steps[k].person_belief) for k in ks]
            runs["simulated"] += queries_from_checkpoints(pairs, list(amap.activities), unaware,
                                                          f"{args.scenario}_seed{seed}/", stats)
    elif args.episodes:
        runs = {"episodes": []}
        for run in args.episodes:
            pairs = [(r, h) for _, r, h in load_checkpoint_pairs(run)]
            runs["episodes"] += queries_from_checkpoints(pairs, list(amap.activities), unaware, f"{run}/", stats)
    else:
        sp = SyntheticParams(n_episodes=args.n_episodes, n_checkpoints=args.n_checkpoints)
        runs = {f"seed_{s}": synthetic_queries(amap, sp, seed=s, unaware=unaware, stats=stats) for s in args.seeds}

    rows, skipped, per_seed = [], {}, {}
    for name, opts in build_reasoners(args):
        label = name if name != "ollama" else f"ollama_{opts['style']}"
        try:
            results = []
            for key, queries in runs.items():
                r = make_reasoner(name, activity_map=amap, seed=0, **opts)
                results.append(evaluate(r, queries, amap))
        except ReasonerError as exc:
            log.warning("skipping %s: %s", label, exc)
            skipped[label] = str(exc)
            continue
        per_seed[label] = {k: res.to_dict() for k, res in zip(runs, results)}
        rows.append(_pool(results))

    # The vocabulary view and the all-activity threshold of the embedding reasoner.
    emb = make_reasoner("embedding", activity_map=amap)
    vocab = [Query(a, tuple(amap.object_classes), "vocabulary") for a in amap.activities]
    vocab_res = evaluate(emb, vocab, amap)
    all_queries = [q for qs in runs.values() for q in qs]
    all_fit = fit_threshold([emb.score(q.activity, q.objects) for q in all_queries],
                            [np.array([amap.relevant(q.activity, c) for c in q.objects]) for q in all_queries])
    f1_spread = {lab: {"mean": float(np.mean([d["overall"]["f1"] for d in v.values()])),
                       "sd": float(np.std([d["overall"]["f1"] for d in v.values()]))} for lab, v in per_seed.items()}

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    md = ["# Active assistance: relevance reasoners (micro-averaged over all queries)", "",
          f"Queries: {', '.join(f'{k}: {len(v)}' for k, v in runs.items())}; unaware rule {args.rule}, "
          f"{args.distance_m} m. Thresholds: leave-one-activity-out CV.", "",
          comparison_table(rows, amap.paper_reference), "",
          (f"F1 over the {len(runs)} query sets (mean ± sd): " + ", ".join(
              f"{k} {v['mean']:.3f} ± {v['sd']:.3f}" for k, v in f1_spread.items())) if len(runs) > 1 else "", "",
          f"Vocabulary view (each activity vs all {len(amap.object_classes)} classes): embedding "
          f"P={vocab_res.overall.precision:.2f} R={vocab_res.overall.recall:.2f} F1={vocab_res.overall.f1:.2f}", "",
          f"Embedding threshold fitted on all activities (shipped default, not used for scoring): {all_fit:.4f}", ""]
    for r in rows:
        md += [per_activity_table(r), ""]
    for k, v in skipped.items():
        md.append(f"- skipped {k}: {v}")
    (out / "table.md").write_text("\n".join(md) + "\n")
    payload = {"config": {k: v for k, v in vars(args).items()}, "unaware": vars(unaware), "stats": dict(stats),
               "n_queries": {k: len(v) for k, v in runs.items()}, "pooled": [r.to_dict() for r in rows],
               "per_seed": per_seed, "f1_over_seeds": f1_spread, "skipped": skipped,
               "vocabulary": vocab_res.to_dict(), "embedding_threshold_all_activities": all_fit}
    (out / "results.json").write_text(json.dumps(payload, indent=1))
    print("\n".join(md))
    if args.readme_block:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from _readme import replace_block

        cmd = "python experiments/assist_table.py " + " ".join(argv if argv is not None else sys.argv[1:])
        replace_block(args.readme_block, "\n".join(md[2:5] + [
            f"Produced by `{cmd.strip()}`; the per-activity breakdown is in `{out}/table.md`. "
            "Paper rows are the published figures (`shared/data/activities.json`), not reruns."]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

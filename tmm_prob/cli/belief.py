"""``tmm-prob belief FILE [--object ID]``: print a saved belief, or one object's mean and covariance."""

from __future__ import annotations

import argparse

import numpy as np

from ..belief import load_belief
from ..errors import ValidationError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("belief", help="print a saved belief (JSON)", description=__doc__)
    p.add_argument("file", help="a belief JSON file written by tmm_prob")
    p.add_argument("--object", metavar="ID", help="print only this object's mean and covariance")
    p.set_defaults(func=run)


def _xyz(v) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in v) + ")"


def format_object(obj) -> str:
    """Multi-line text of one object belief, with what each number means."""
    seen = "never" if obj.last_seen is None else f"{obj.last_seen:.2f} s"
    lines = [
        f"{obj.id}  class={obj.cls}  status={obj.status}  n_obs={obj.n_obs}  last_seen={seen}",
        f"  mean [m]:            {_xyz(obj.mean)}",
    ]
    if obj.cov is None:
        lines.append("  cov: none (a deterministic belief: a point, no uncertainty)")
    else:
        sd = np.sqrt(np.clip(np.diag(obj.cov), 0.0, None))
        lines.append(f"  sigma x, y, z [m]:   {_xyz(sd)}   (1-sigma per axis: the square roots of cov's diagonal)")
        lines.extend(f"  cov [m^2] row {k}:    (" + ", ".join(f"{x:.4g}" for x in row) + ")"
                     for k, row in enumerate(obj.cov))
    if obj.p_seen is not None:
        lines.append(f"  p_seen: {obj.p_seen:.3f}   (probability that the person has seen the object since it last "
                     "moved)")
    if obj.components:
        lines.append(f"  a mixture of {len(obj.components)} places (mean/cov above summarise the most probable one):")
        for k, c in enumerate(obj.components):
            sd = "-" if c.cov is None else _xyz(np.sqrt(np.clip(np.diag(c.cov), 0.0, None)))
            lines.append(f"    {k}: weight {c.weight:.3f}  mean {_xyz(c.mean)}  sigma {sd}")
        if obj.p_seen is not None:
            lines.append("    (where the person last knew it, weight 1 - p_seen, and where the robot knows it is "
                         "now, weight p_seen)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    belief = load_belief(args.file)
    if args.object is not None:
        if args.object not in belief:
            raise ValidationError(f"--object: no object with id {args.object!r} in {args.file}")
        print(format_object(belief[args.object]))
        return 0
    t = "-" if belief.t is None else f"{belief.t:.2f} s"
    print(f"{args.file}: {len(belief)} objects, {len(belief.classes)} classes, t={t}")
    print(f"  {'id':<24} {'class':<18} {'mean x, y, z [m]':<27} {'max sigma [m]':<14} status")
    for obj in belief.objects():
        sd = "-" if obj.cov is None else f"{np.sqrt(max(float(np.max(np.diag(obj.cov))), 0.0)):.3f}"
        x, y, z = obj.mean
        print(f"  {obj.id:<24} {obj.cls:<18} ({x:7.3f}, {y:7.3f}, {z:6.3f})  {sd:<14} {obj.status}")
    print("  (max sigma: the largest per-axis 1-sigma; `--object ID` shows all of one object)")
    return 0

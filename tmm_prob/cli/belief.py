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


def format_object(obj) -> str:
    """Multi-line text of one object belief."""
    lines = [
        f"{obj.id}  class={obj.cls}  status={obj.status}  n_obs={obj.n_obs}  last_seen={obj.last_seen}",
        "  mean [m]: " + np.array2string(obj.mean, precision=4, suppress_small=True),
    ]
    if obj.cov is None:
        lines.append("  cov: none (deterministic belief)")
    else:
        sd = np.sqrt(np.diag(obj.cov))
        lines.append("  sigma [m]: " + np.array2string(sd, precision=4, suppress_small=True))
        lines.extend("  cov [m^2]: " + np.array2string(row, precision=6) for row in obj.cov)
    if obj.p_seen is not None:
        lines.append(f"  p_seen: {obj.p_seen:.3f}")
    for c in obj.components:
        lines.append(f"  component w={c.weight:.3f} mean=" + np.array2string(c.mean, precision=4))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    belief = load_belief(args.file)
    if args.object is not None:
        if args.object not in belief:
            raise ValidationError(f"--object: no object with id {args.object!r} in {args.file}")
        print(format_object(belief[args.object]))
        return 0
    print(f"{args.file}: {len(belief)} objects, {len(belief.classes)} classes, t={belief.t}")
    for obj in belief.objects():
        sd = "-" if obj.cov is None else f"{np.sqrt(np.trace(obj.cov)):.3f}"
        x, y, z = obj.mean
        print(f"  {obj.id:<24} {obj.cls:<18} ({x:7.3f}, {y:7.3f}, {z:6.3f})  sigma={sd:<6} {obj.status}")
    return 0

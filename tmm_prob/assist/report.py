"""Plain-text / markdown tables of evaluation results (no I/O)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .evaluation import EvaluationResult

__all__ = ["comparison_table", "per_activity_table"]


def comparison_table(results: Sequence[EvaluationResult], paper_reference: Mapping[str, Any] | None = None) -> str:
    """A markdown table in the layout of the paper's Table II, with the published rows below ours."""
    lines = ["| reasoner | precision | recall | F1 | queries | threshold |", "|---|---|---|---|---|---|"]
    for r in results:
        o = r.overall
        th = "LOAO-CV" if r.cross_validated else "fixed"
        lines.append(f"| {r.reasoner} (this work) | {o.precision:.2f} | {o.recall:.2f} | {o.f1:.2f} | "
                     f"{o.n_queries} | {th} |")
    table = (paper_reference or {}).get("active_assistance_table")
    if table:
        for name, row in table.get("rows", {}).items():
            lines.append(f"| {name} (paper) | {row['precision']:.2f} | {row['recall']:.2f} | {row['f1']:.2f} | "
                         f"{table.get('queries', '')} | |")
    return "\n".join(lines)


def per_activity_table(result: EvaluationResult) -> str:
    """A markdown table of one reasoner's per-activity figures and applied thresholds."""
    lines = [
        f"{result.reasoner}:",
        "| activity | precision | recall | F1 | TP | FP | FN | queries | threshold |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for a, s in result.per_activity.items():
        lines.append(f"| {a} | {s.precision:.2f} | {s.recall:.2f} | {s.f1:.2f} | {s.tp} | {s.fp} | {s.fn} | "
                     f"{s.n_queries} | {result.thresholds[a]:.3f} |")
    return "\n".join(lines)

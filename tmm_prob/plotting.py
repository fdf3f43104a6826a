"""Plots of results: the paper's SMCC curves, a top-down map, calibration.

Every function draws into a matplotlib ``ax`` the caller provides and returns
it, so notebooks compose figures freely; :func:`save_figure` writes PNG and
PDF.  matplotlib is imported only here (and only when a function is called
through ``tmm_prob.plotting``), never by estimation code.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .belief import BeliefState
from .world.occupancy import OccupancyGrid

__all__ = [
    "CURVES",
    "plot_smcc_curves",
    "plot_topdown",
    "plot_calibration",
    "covariance_ellipse",
    "save_figure",
]

#: The three curves of the paper's figure: column name -> label.
CURVES = {
    "smcc_inference": r"SMCC($\hat\beta_{human}$, $\beta_{human}$) — inference error",
    "smcc_human_truth": r"SMCC($\beta_{human}$, $\beta_{true}$) — how wrong the person is",
    "smcc_robot": r"SMCC($\beta_{robot}$, $\beta_{true}$) — how wrong the robot is",
}
_COLOURS = {"smcc_inference": "tab:red", "smcc_human_truth": "tab:grey", "smcc_robot": "tab:blue"}
_STYLES = {"factor_graph": "-", "deterministic": "--"}


def plot_smcc_curves(ax: Any, frames: Mapping[str, Any], band_from: str = "factor_graph") -> Any:
    """The three SMCC-per-object curves over time for each estimator.

    Parameters
    ----------
    ax : matplotlib Axes
    frames : mapping estimator name -> DataFrame
        Per-frame results with columns ``t`` and those of :data:`CURVES`
        (metres per object); ``predicted_smcc_inference_mean`` / ``_std`` (if present in
        ``frames[band_from]``) draw the inference error the probabilistic belief predicts
        for its own point estimate, ± 1 σ, as a band (a calibrated belief's realised curve
        lies inside it most of the time).
    band_from : str
        Estimator whose expected-SMCC spread gives the band.
    """
    for name, df in frames.items():
        ls = _STYLES.get(name, ":")
        for col, label in CURVES.items():
            if col == "smcc_human_truth" and name != next(iter(frames)):
                continue  # the person's own error does not depend on the estimator
            if col not in df:
                continue
            ax.plot(df["t"], df[col], ls, color=_COLOURS[col], lw=1.6,
                    label=f"{label} [{name}]" if col != "smcc_human_truth" else label)
        if name == band_from and "predicted_smcc_inference_std" in df:
            mean = df["predicted_smcc_inference_mean"].to_numpy(float)
            sd = df["predicted_smcc_inference_std"].to_numpy(float)
            ok = np.isfinite(mean) & np.isfinite(sd)
            if ok.any():
                t = df["t"].to_numpy(float)[ok]
                ax.fill_between(t, mean[ok] - sd[ok], mean[ok] + sd[ok], color=_COLOURS["smcc_inference"],
                                alpha=0.2, lw=0, label=f"predicted SMCC ± 1 σ [{name}]")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("SMCC per object [m]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return ax


def covariance_ellipse(mean: np.ndarray, cov: np.ndarray, level: float = 0.95, n: int = 48) -> np.ndarray:
    """Points (n, 2) of the ``level`` ellipse of the floor-plane marginal of a 3-D Gaussian."""
    from scipy.stats import chi2

    c2 = np.asarray(cov, float)[:2, :2]
    vals, vecs = np.linalg.eigh(c2)
    r = np.sqrt(chi2.ppf(level, df=2) * np.clip(vals, 0, None))
    a = np.linspace(0, 2 * np.pi, n)
    return np.asarray(mean, float)[:2] + (vecs @ (r[:, None] * np.stack([np.cos(a), np.sin(a)]))).T


def _draw_belief(ax: Any, belief: BeliefState, marker: str, colour: str, label: str, ellipses: bool, level: float):
    pos = belief.positions()
    if len(pos) == 0:
        return
    ax.scatter(pos[:, 0], pos[:, 1], marker=marker, s=18, color=colour, label=label, zorder=3)
    if ellipses:
        for o in belief.objects():
            for comp in o.mixture():
                if comp.cov is not None and comp.weight > 0.05:
                    e = covariance_ellipse(comp.mean, comp.cov, level)
                    ax.plot(e[:, 0], e[:, 1], color=colour, lw=0.6, alpha=0.3 + 0.7 * comp.weight)


def plot_topdown(
    ax: Any,
    grid: OccupancyGrid | None = None,
    truth: BeliefState | None = None,
    robot: BeliefState | None = None,
    human_inferred: BeliefState | None = None,
    human_true: BeliefState | None = None,
    person_path: np.ndarray | None = None,
    inferred_path: np.ndarray | None = None,
    level: float = 0.95,
) -> Any:
    """Top-down map: walls, true positions, β_robot, β̂_human and β_human with ``level`` ellipses, trajectories."""
    if grid is not None:
        x0, x1, y0, y1 = grid.extent
        ax.imshow(grid.blocked, origin="lower", extent=(x0, x1, y0, y1), cmap="Greys", alpha=0.6,
                  interpolation="nearest")
    if truth is not None:
        _draw_belief(ax, truth, "o", "black", r"$\beta_{true}$", False, level)
    if human_true is not None:
        _draw_belief(ax, human_true, "x", "tab:green", r"$\beta_{human}$", False, level)
    if robot is not None:
        _draw_belief(ax, robot, "+", "tab:blue", r"$\beta_{robot}$ (95 %)", True, level)
    if human_inferred is not None:
        _draw_belief(ax, human_inferred, "^", "tab:red", r"$\hat\beta_{human}$ (95 %)", True, level)
    if person_path is not None and len(person_path):
        p = np.asarray(person_path)
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:orange", lw=1.2, label="person (true)")
    if inferred_path is not None and len(inferred_path):
        p = np.asarray(inferred_path)
        ax.plot(p[:, 0], p[:, 1], ":", color="tab:purple", lw=1.2, label="person (inferred)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="upper right")
    return ax


def plot_calibration(ax: Any, curves: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> Any:
    """Nominal vs observed coverage for one or more beliefs (``name -> (nominal, observed)``)."""
    ax.plot([0, 1], [0, 1], color="0.5", lw=1, ls="--", label="ideal")
    for name, (nominal, observed) in curves.items():
        ax.plot(nominal, observed, "o-", ms=3, label=name)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("nominal coverage")
    ax.set_ylabel("observed coverage")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return ax


def save_figure(fig: Any, path: str | Path, formats: Sequence[str] = ("png", "pdf"), dpi: int = 130) -> list[Path]:
    """Save ``fig`` as ``path`` with each suffix in ``formats``; returns the written paths."""
    path = Path(path)
    out = []
    for fmt in formats:
        p = path.with_suffix("." + fmt)
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
        out.append(p)
    return out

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
from .errors import ValidationError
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
_LEGEND_LOCS = "None, 'outside', 'below' or a matplotlib location"


def _legend(ax: Any, loc: str | None, handles: Sequence[Any] | None = None, **kw: Any) -> Any:
    """``ax``'s legend: None draws none, ``"outside"`` right of the axes, ``"below"`` under them, any other
    string is a matplotlib ``loc`` inside the axes on a half-transparent frame."""
    if loc is None:
        return None
    if not isinstance(loc, str):
        raise ValidationError(f"legend_loc must be {_LEGEND_LOCS}, got {loc!r}")
    args = () if handles is None else (list(handles), [h.get_label() for h in handles])
    kw.setdefault("fontsize", 7)
    if loc == "outside":
        return ax.legend(*args, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)
    if loc == "below":
        return ax.legend(*args, loc="upper center", bbox_to_anchor=(0.5, -0.14), borderaxespad=0.0, **kw)
    return ax.legend(*args, loc=loc, framealpha=0.75, **kw)


def plot_smcc_curves(
    ax: Any,
    frames: Mapping[str, Any],
    band_from: str = "factor_graph",
    robot_ax: Any = None,
    legend_loc: str | None = "best",
) -> Any:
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
    robot_ax : matplotlib Axes, ``"inset"`` or None
        Where the robot's map error SMCC(β_robot, β_true) goes.  It is often a hundred times smaller
        than the other two curves and then lies on the x axis beside them, so an Axes (a panel of its
        own, e.g. under ``ax`` with a shared x axis) or ``"inset"`` (an inset in ``ax``'s upper right
        corner) draws it in millimetres on a scale of its own.  None (default): on ``ax`` with the others.
    legend_loc : str or None
        ``"best"`` (default) or another matplotlib location inside ``ax``; ``"outside"`` (right of
        ``ax``), ``"below"``; None for no legend (build one from ``ax.get_legend_handles_labels()``, and
        ``robot_ax``'s for the robot curves).

    Returns
    -------
    ax
    """
    inset = isinstance(robot_ax, str)
    if inset and robot_ax != "inset":
        raise ValidationError(f"robot_ax must be an Axes, 'inset' or None, got {robot_ax!r}")
    if inset:
        robot_ax = ax.inset_axes([0.64, 0.64, 0.34, 0.32])
    first = next(iter(frames), None)
    for name, df in frames.items():
        ls = _STYLES.get(name, ":")
        for col, label in CURVES.items():
            if col == "smcc_human_truth" and name != first:
                continue  # the person's own error does not depend on the estimator
            if col not in df:
                continue
            values = np.asarray(df[col], float)
            target = ax
            if col == "smcc_robot" and robot_ax is not None:
                target, values = robot_ax, 1e3 * values
            target.plot(df["t"], values, ls, color=_COLOURS[col], lw=1.6,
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
    if robot_ax is not None:
        robot_ax.set_ylim(bottom=0)
        robot_ax.grid(alpha=0.3)
        if inset:
            robot_ax.set_title("how wrong the robot is [mm]", fontsize=7)
            robot_ax.tick_params(labelsize=6)
        else:
            robot_ax.set_xlabel("time [s]")
            robot_ax.set_ylabel("robot map error\nSMCC per object [mm]")
    _legend(ax, legend_loc)
    return ax


def covariance_ellipse(mean: np.ndarray, cov: np.ndarray, level: float = 0.95, n: int = 48) -> np.ndarray:
    """Points (n, 2) of the ``level`` ellipse of the floor-plane marginal of a 3-D Gaussian."""
    from ._chi2 import chi2_ppf

    c2 = np.asarray(cov, float)[:2, :2]
    vals, vecs = np.linalg.eigh(c2)
    r = np.sqrt(chi2_ppf(level, 2) * np.clip(vals, 0, None))
    a = np.linspace(0, 2 * np.pi, n)
    return np.asarray(mean, float)[:2] + (vecs @ (r[:, None] * np.stack([np.cos(a), np.sin(a)]))).T


#: How each belief is drawn on the map: marker, colour, size, hollow, z-order.  Hollow markers of
#: different shapes and sizes keep a cluster of objects on one shelf readable where they overlap.
_BELIEF_STYLE = {
    "truth": ("o", "black", 60, True, 3),
    "human_true": ("x", "tab:green", 30, False, 4),
    "robot": ("+", "tab:blue", 52, False, 5),
    "human_inferred": ("^", "tab:red", 24, True, 6),
}


def _draw_belief(ax: Any, belief: BeliefState, style: str, label: str, ellipses: bool, level: float) -> None:
    pos = belief.positions()
    if len(pos) == 0:
        return
    marker, colour, size, hollow, z = _BELIEF_STYLE[style]
    drawn = False
    if ellipses:
        for o in belief.objects():
            for comp in o.mixture():
                if comp.cov is not None and comp.weight > 0.05:
                    e = covariance_ellipse(comp.mean, comp.cov, level)
                    ax.plot(e[:, 0], e[:, 1], color=colour, lw=0.6, alpha=0.25 + 0.6 * comp.weight, zorder=z - 0.5)
                    drawn = True
    if drawn:
        label = f"{label} ({100 * level:g} % ellipses)"
    if hollow:
        ax.scatter(pos[:, 0], pos[:, 1], marker=marker, s=size, facecolors="none", edgecolors=colour,
                   linewidths=1.0, alpha=0.9, label=label, zorder=z)
    else:
        ax.scatter(pos[:, 0], pos[:, 1], marker=marker, s=size, color=colour, linewidths=1.1, alpha=0.9,
                   label=label, zorder=z)


def _draw_path(ax: Any, path: np.ndarray | None, ls: str, colour: str, label: str, endpoints: bool) -> None:
    if path is None or not len(path):
        return
    p = np.asarray(path, float)
    ax.plot(p[:, 0], p[:, 1], ls, color=colour, lw=1.2, label=label, zorder=2)
    if endpoints:
        ax.scatter(p[:1, 0], p[:1, 1], marker="D", s=42, facecolors="white", edgecolors=colour, linewidths=1.5,
                   zorder=7)
        ax.scatter(p[-1:, 0], p[-1:, 1], marker="s", s=42, color=colour, edgecolors="black", linewidths=0.6,
                   zorder=7)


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
    legend_loc: str | None = "outside",
    endpoints: bool = True,
) -> Any:
    """Top-down map: walls, true positions, β_robot, β̂_human and β_human with ``level`` ellipses, trajectories.

    Parameters
    ----------
    ax : matplotlib Axes
    grid : OccupancyGrid, optional
        Walls and furniture, drawn grey.
    truth, robot, human_inferred, human_true : BeliefState, optional
        β_true (hollow black circles), β_robot (blue +), β̂_human (hollow red triangles) and β_human
        (green ×); the ``level`` ellipses of the floor-plane marginals where a belief has covariances.
    person_path, inferred_path : ndarray, shape (N, 2), optional
        The person's true path (orange) and the robot's inference of it (purple, dotted), metres.
    level : float
        Credible level of the ellipses.
    legend_loc : str or None
        ``"outside"`` (default: right of the map, hiding nothing), ``"below"``, a matplotlib location
        inside the map, or None (no legend).
    endpoints : bool
        Mark each path's start (hollow diamond) and end (filled square); the legend explains them.

    Returns
    -------
    ax
    """
    from matplotlib.lines import Line2D

    if grid is not None:
        x0, x1, y0, y1 = grid.extent
        ax.imshow(grid.blocked, origin="lower", extent=(x0, x1, y0, y1), cmap="Greys", alpha=0.3,
                  interpolation="nearest", zorder=0)
    if truth is not None:
        _draw_belief(ax, truth, "truth", r"$\beta_{true}$", False, level)
    if human_true is not None:
        _draw_belief(ax, human_true, "human_true", r"$\beta_{human}$", False, level)
    if robot is not None:
        _draw_belief(ax, robot, "robot", r"$\beta_{robot}$", True, level)
    if human_inferred is not None:
        _draw_belief(ax, human_inferred, "human_inferred", r"$\hat\beta_{human}$", True, level)
    _draw_path(ax, person_path, "-", "tab:orange", "person (true path)", endpoints)
    _draw_path(ax, inferred_path, ":", "tab:purple", "person (inferred path)", endpoints)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    handles, _ = ax.get_legend_handles_labels()
    has_path = any(p is not None and len(p) for p in (person_path, inferred_path))
    if endpoints and has_path:
        handles += [
            Line2D([], [], ls="", marker="D", ms=6, mfc="white", mec="0.3", mew=1.5, label="path start"),
            Line2D([], [], ls="", marker="s", ms=6, color="0.3", mec="black", mew=0.6, label="path end"),
        ]
    if handles:
        _legend(ax, legend_loc, handles)
    return ax


def plot_calibration(
    ax: Any,
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    title: str | None = None,
    legend_loc: str | None = "below",
) -> Any:
    """Nominal vs observed coverage for one or more beliefs (``name -> (nominal, observed)``).

    Above the diagonal a belief is conservative (its regions are larger than they need to be), below it
    is overconfident.  Each curve has its own marker and line style, so curves that coincide stay visible.

    Parameters
    ----------
    ax : matplotlib Axes
    curves : mapping name -> (nominal, observed)
        E.g. from :func:`tmm_prob.metrics.calibration_curve`.
    title : str, optional
    legend_loc : str or None
        ``"below"`` (default: under the axes, hiding nothing), ``"outside"`` (right of them), a matplotlib
        location inside the axes, or None.

    Returns
    -------
    ax
    """
    ax.plot([0, 1], [0, 1], color="0.5", lw=1, ls="--", label="ideal (calibrated)", zorder=1)
    styles = [("o", "-"), ("s", "--"), ("^", "-."), ("D", ":")]
    for i, (name, (nominal, observed)) in enumerate(curves.items()):
        marker, ls = styles[i % len(styles)]
        ax.plot(nominal, observed, marker=marker, ls=ls, ms=4, lw=1.5, alpha=0.85, label=name, zorder=2 + i)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_aspect("equal")
    ax.set_xlabel("nominal coverage (credible level)")
    ax.set_ylabel("observed coverage")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    _legend(ax, legend_loc, fontsize=8)
    return ax


def save_figure(fig: Any, path: str | Path, formats: Sequence[str] = ("png", "pdf"), dpi: int = 130,
                tight: bool | None = None) -> list[Path]:
    """Save ``fig`` as ``path`` with each suffix in ``formats``; returns the written paths.

    ``tight`` crops to the drawn artists (``bbox_inches="tight"``, a second layout pass per file); by default
    only figures without a constrained layout are cropped, since that layout already fills the canvas.
    """
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    path = Path(path)
    engine = fig.get_layout_engine()
    constrained = isinstance(engine, ConstrainedLayoutEngine)
    if tight is None:
        tight = not constrained
    if constrained and len(formats) > 1:
        # lay the figure out once (figure coordinates, the same for every format), not again for each file
        engine.execute(fig)
        fig.set_layout_engine("none")
    out = []
    try:
        for fmt in formats:
            p = path.with_suffix("." + fmt)
            fig.savefig(p, dpi=dpi, bbox_inches="tight" if tight else None)
            out.append(p)
    finally:
        if constrained and len(formats) > 1:
            fig.set_layout_engine(engine)
    return out

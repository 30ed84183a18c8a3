"""The figures of the paper (Figs. 1-5), drawn from the experiments' tidy tables.

Matplotlib is an optional extra (``spd-dmp[plot]``), imported only when a
figure is drawn; the object-oriented API (:class:`matplotlib.figure.Figure`)
is used, so no GUI backend and no global pyplot state are involved.
Every figure is drawn from the CSV tables alone, so it can be redrawn later.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evaluation.episode import stiffness_columns
from evaluation.parallel import MissingExtraError
from spd_envs import manifold

__all__ = [
    "FIGURES",
    "draw_ellipses",
    "figure_compare_errors",
    "figure_goal_switch_distances",
    "figure_goal_switch_ellipses",
    "figure_reproduce_distances",
    "figure_reproduce_ellipses",
    "require_matplotlib",
    "write_figures",
]

_COLORS = {
    "demonstration": "0.55",
    "reproduce": "tab:green",
    "episode": "tab:olive",
    "switch": "tab:blue",
    "new_goal": "tab:red",
}


def require_matplotlib() -> Any:
    """Import matplotlib's Figure class, or say what to install.

    Raises
    ------
    MissingExtraError
        When matplotlib is not installed (``pip install 'spd-dmp[plot]'``).
    """
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingExtraError(
            "figures need matplotlib; install it with pip install 'spd-dmp[plot]' "
            "(the CSV tables were written anyway)"
        ) from None
    return Figure


def _first_seed(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["seed"] == df["seed"].iloc[0]] if "seed" in df else df


def _matrices(frame: pd.DataFrame) -> np.ndarray:
    n = sum(1 for c in frame.columns if c.startswith("stiffness_mandel_"))
    m = int(round((np.sqrt(8 * n + 1) - 1) / 2))
    return manifold.mat(frame[stiffness_columns(m)].to_numpy())


def draw_ellipses(
    ax: Any, centers: np.ndarray, matrices: np.ndarray, scale: float, **style: Any
) -> None:
    """Draw the (x, y) block of each SPD matrix as an ellipse at its center.

    The semi-axes lie along the eigenvectors, with lengths ``scale`` times the
    eigenvalues (the stiffness ellipse of Fig. 1 of the paper).
    """
    from matplotlib.patches import Ellipse

    label = style.pop("label", None)
    w, v = np.linalg.eigh(matrices[:, :2, :2])
    for k, ((cx, cy), lam, vec) in enumerate(zip(centers, w, v)):
        angle = np.degrees(np.arctan2(vec[1, 1], vec[0, 1]))
        ax.add_patch(Ellipse((cx, cy), 2 * scale * lam[1], 2 * scale * lam[0], angle=angle,
                             fill=False, label=label if k == 0 else None, **style))


def _ellipse_panels(
    profiles: pd.DataFrame, every: int, title: str, extra: Callable[..., None] | None = None
) -> Any:
    Figure = require_matplotlib()
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax_xy, ax_t = fig.subplots(2, 1, height_ratios=(4, 1))
    demo = profiles[profiles["source"] == "demonstration"]
    rep = profiles[profiles["source"] == "reproduce"]
    X_demo, X_rep = _matrices(demo), _matrices(rep)
    idx = np.unique(np.r_[np.arange(0, len(demo), every), len(demo) - 1])
    biggest = float(np.linalg.eigvalsh(np.concatenate([X_demo, X_rep])[:, :2, :2]).max())
    if "position_0" in demo and demo["position_0"].notna().all():
        xy = demo[["position_0", "position_1"]].to_numpy()
        extent = float(np.ptp(xy, axis=0).max()) or 1.0
        scale = 0.06 * extent / biggest
        ax_xy.plot(xy[:, 0], xy[:, 1], color="k", lw=0.8, label="mass trajectory")
        draw_ellipses(ax_xy, xy[idx], X_demo[idx], scale, color=_COLORS["demonstration"], lw=2.5,
                      label="demonstration")
        draw_ellipses(ax_xy, xy[idx], X_rep[idx], scale, color=_COLORS["reproduce"], lw=1.0,
                      label="SPD-DMP")
        if extra is not None:
            extra(ax_xy, xy, scale)
        reach = scale * biggest
        lo, hi = xy.min(axis=0) - 1.2 * reach, xy.max(axis=0) + 1.2 * reach
        ax_xy.set_xlim(lo[0], hi[0])
        ax_xy.set_ylim(lo[1], hi[1])
        ax_xy.set_aspect("equal", adjustable="box")
        ax_xy.set_xlabel("x position [m]")
        ax_xy.set_ylabel("y position [m]")
        ax_xy.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    else:
        ax_xy.text(0.5, 0.5, "no positions recorded with the demonstration",
                   ha="center", va="center", transform=ax_xy.transAxes)
        ax_xy.set_axis_off()
    t = demo["time"].to_numpy()
    spacing = (t[-1] - t[0]) / max(len(idx) - 1, 1)
    scale_t = 0.45 * spacing / biggest
    centers = np.column_stack([t[idx], np.zeros(idx.size)])
    draw_ellipses(ax_t, centers, X_demo[idx], scale_t, color=_COLORS["demonstration"], lw=2.5)
    draw_ellipses(ax_t, centers, X_rep[idx], scale_t, color=_COLORS["reproduce"], lw=1.0)
    if extra is not None:
        extra(ax_t, np.column_stack([t, np.zeros_like(t)]), scale_t)
    ax_t.set_xlim(t[0] - spacing, t[-1] + spacing)
    ax_t.set_ylim(-0.6 * spacing, 0.6 * spacing)
    ax_t.set_aspect("equal", adjustable="box")
    ax_t.set_yticks([])
    ax_t.set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def figure_reproduce_ellipses(tables: dict[str, pd.DataFrame], every: int = 20) -> Any:
    """Fig. 1: demonstrated (gray) and reproduced (green) stiffness ellipses,
    along the Cartesian trajectory of the mass (top) and over time (bottom)."""
    return _ellipse_panels(_first_seed(tables["reproduce_profiles"]), every,
                           "Stiffness profile: demonstration and SPD-DMP reproduction")


def _distance_axes(fig: Any) -> tuple[Any, Any]:
    ax_le, ax_j = fig.subplots(2, 1, sharex=True)
    ax_le.set_ylabel("Log-Euclidean distance")
    ax_j.set_ylabel("JBLD divergence")
    ax_j.set_xlabel("time [s]")
    return ax_le, ax_j


def figure_reproduce_distances(tables: dict[str, pd.DataFrame]) -> Any:
    """Fig. 2: Log-Euclidean distance and JBLD divergence to the demonstration over time."""
    Figure = require_matplotlib()
    fig = Figure(figsize=(8, 5), layout="constrained")
    ax_le, ax_j = _distance_axes(fig)
    per_time = _first_seed(tables["reproduce_per_time"])
    for setting, style in (("reproduce", "-"), ("episode", "--")):
        part = per_time[per_time["setting"] == setting]
        ax_le.plot(part["time"], part["log_euclidean_distance"], style, label=setting)
        ax_j.plot(part["time"], part["jbld_divergence"], style, label=setting)
    ax_le.legend(fontsize="small")
    fig.suptitle("SPD-DMP: distance to the demonstration")
    return fig


def figure_goal_switch_ellipses(tables: dict[str, pd.DataFrame], every: int = 20) -> Any:
    """Fig. 3: the goal-switched profile (green), the ellipse at the switch
    (blue) and the new goal (red), along the trajectory and over time."""
    profiles = _first_seed(tables["goal_switch_profiles"])
    t_switch = float(profiles["t_switch"].iloc[0])
    rep = profiles[profiles["source"] == "reproduce"]
    at = int(np.argmin(np.abs(rep["time"].to_numpy() - t_switch)))
    X_switch = _matrices(rep.iloc[[at]])
    X_goal = _matrices(profiles[profiles["source"] == "new_goal"])

    def extra(ax: Any, centers: np.ndarray, scale: float) -> None:
        draw_ellipses(ax, centers[[at]], X_switch, scale, color=_COLORS["switch"], lw=2,
                      label="goal switch")
        draw_ellipses(ax, centers[[-1]], X_goal, scale, color=_COLORS["new_goal"], lw=2,
                      label="new goal")

    return _ellipse_panels(profiles, every, "Goal switching at the middle of the movement", extra)


def figure_goal_switch_distances(tables: dict[str, pd.DataFrame]) -> Any:
    """Fig. 4: d1 (to the demonstration, before the switch, blue) and d2 (to
    the new goal, after it, red) over time."""
    Figure = require_matplotlib()
    fig = Figure(figsize=(8, 5), layout="constrained")
    ax_le, ax_j = _distance_axes(fig)
    per_time = _first_seed(tables["goal_switch_per_time"])
    per_time = per_time[per_time["setting"] == "reproduce"]
    for phase, color in (("d1", _COLORS["switch"]), ("d2", _COLORS["new_goal"])):
        part = per_time[per_time["distance"] == phase]
        ax_le.plot(part["time"], part["log_euclidean_distance"], color=color, label=phase)
        ax_j.plot(part["time"], part["jbld_divergence"], color=color, label=phase)
    ax_le.legend(fontsize="small")
    fig.suptitle("Goal switching: d1 to the demonstration, d2 to the new goal")
    return fig


def figure_compare_errors(tables: dict[str, pd.DataFrame]) -> Any:
    """Fig. 5: Log-Euclidean error over time of GMM/GMR (1, 4, 7, 10 states) and SPD-DMP."""
    Figure = require_matplotlib()
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    per_time = _first_seed(tables["compare_per_time"])
    for method, part in per_time.groupby("method", sort=False):
        values = np.maximum(part["log_euclidean_distance"].to_numpy(), 1e-16)
        ax.semilogy(part["time"], values, label=method)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("Log-Euclidean distance to the demonstration")
    ax.legend(fontsize="small", ncols=3)
    fig.suptitle("GMM/GMR vs SPD-DMP")
    return fig


#: Figure files by experiment: (file stem, function, takes ``every``).
FIGURES: dict[str, list[tuple[str, Callable[..., Any], bool]]] = {
    "reproduce": [
        ("fig1_reproduce_ellipses", figure_reproduce_ellipses, True),
        ("fig2_reproduce_distances", figure_reproduce_distances, False),
    ],
    "goal-switch": [
        ("fig3_goal_switch_ellipses", figure_goal_switch_ellipses, True),
        ("fig4_goal_switch_distances", figure_goal_switch_distances, False),
    ],
    "compare": [("fig5_compare_errors", figure_compare_errors, False)],
    "lasa": [
        ("lasa_ellipses", lambda tables: _lasa_figure("figure_lasa_ellipses", tables), False),
        ("lasa_errors", lambda tables: _lasa_figure("figure_lasa_errors", tables), False),
    ],
}


def _lasa_figure(name: str, tables: dict[str, pd.DataFrame]) -> Any:
    from evaluation import lasa_experiment

    return getattr(lasa_experiment, name)(tables)


def write_figures(
    experiment: str, tables: dict[str, pd.DataFrame], folder: str | os.PathLike, every: int = 20
) -> list[Path]:
    """Draw the experiment's figures and save them as PNG in ``folder``.

    Raises
    ------
    MissingExtraError
        When matplotlib is not installed.
    """
    require_matplotlib()
    written = []
    for stem, fn, takes_every in FIGURES[experiment]:
        fig = fn(tables, every) if takes_every else fn(tables)
        path = Path(folder) / f"{stem}.png"
        fig.savefig(path, dpi=120)
        written.append(path)
    return written


def _rlasa_figure(name: str, tables: dict[str, pd.DataFrame]) -> Any:
    from evaluation import plots_rlasa

    return getattr(plots_rlasa, name)(tables)


FIGURES["rlasa"] = [
    ("rlasa_summary", lambda tables: _rlasa_figure("figure_rlasa_summary", tables), False),
    ("rlasa_shapes", lambda tables: _rlasa_figure("figure_rlasa_shapes", tables), False),
]

"""Figures of the ``generalize`` experiment, drawn from its tidy tables.

Registered with the experiment (:mod:`evaluation.experiments.generalize`);
matplotlib (extra ``plot``) is imported only when a figure is drawn.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from evaluation.plots import draw_ellipses, require_matplotlib, stiffness_matrices
from methods import registry

__all__ = ["figure_generalize_ellipses", "figure_generalize_non_spd"]

_METHOD_COLORS = {
    "spd-dmp": "tab:green",
    "euclidean-dmp": "tab:orange",
    "cholesky-dmp": "tab:purple",
    "log-euclidean-dmp": "tab:blue",
}
_CONDITION_TITLES = {
    "goal": "new goal 20 I N/m from the start",
    "switch": "goal switched to 20 I N/m at mid-movement",
}


def _absolute(x: np.ndarray) -> np.ndarray:
    """:math:`V |\\Lambda| V^T`: the ellipse of an indefinite matrix's axes."""
    w, v = np.linalg.eigh(x)
    return (v * np.abs(w)[..., None, :]) @ np.swapaxes(v, -1, -2)


def figure_generalize_ellipses(tables: dict[str, pd.DataFrame], every: int = 20) -> Any:
    """Stiffness ellipses over time of the four DMPs sent to the paper's soft goal.

    One row per method, one column per condition (``goal``, ``switch``) of
    the paper's case; the goal :math:`20 I` N/m is drawn in red at the end.
    Samples that are not SPD are drawn dashed in red with the absolute values
    of their eigenvalues (an indefinite matrix has no ellipse).
    """
    Figure = require_matplotlib()
    profiles = tables["generalize_profiles"]
    method_names = list(dict.fromkeys(profiles["method"]))
    conditions = [c for c in ("goal", "switch") if c in set(profiles["condition"])]
    fig = Figure(figsize=(6.5 * len(conditions), 1.1 * len(method_names) + 0.8),
                 layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(method_names), len(conditions), squeeze=False))
    biggest = float(np.abs(np.linalg.eigvalsh(stiffness_matrices(profiles))).max())
    for j, condition in enumerate(conditions):
        for i, method in enumerate(method_names):
            ax = axes[i, j]
            part = profiles[(profiles["method"] == method) & (profiles["condition"] == condition)]
            X = stiffness_matrices(part)
            t = part["time"].to_numpy()
            idx = np.unique(np.r_[np.arange(0, len(t), every), len(t) - 1])
            spacing = (t[-1] - t[0]) / max(len(idx) - 1, 1)
            scale = 0.45 * spacing / biggest
            centers = np.column_stack([t[idx], np.zeros(idx.size)])
            bad = part["min_eigenvalue"].to_numpy()[idx] <= 0
            color = _METHOD_COLORS.get(method, "k")
            if (~bad).any():
                draw_ellipses(ax, centers[~bad], X[idx][~bad], scale, color=color, lw=1.2)
            if bad.any():
                draw_ellipses(ax, centers[bad], _absolute(X[idx][bad]), scale, color="tab:red",
                              lw=1.0, ls="--")
            draw_ellipses(ax, np.array([[t[-1] + spacing, 0.0]]), 20.0 * np.eye(2)[None],
                          scale, color="tab:red", lw=1.5)
            share = float((part["min_eigenvalue"] <= 0).mean())
            ax.set_xlim(t[0] - spacing, t[-1] + 2 * spacing)
            ax.set_ylim(-0.6 * spacing, 0.6 * spacing)
            ax.set_aspect("equal", adjustable="box")
            ax.set_yticks([])
            ax.set_ylabel(registry.label(method), fontsize="small")
            ax.text(0.99, 0.95, f"non-SPD {share:.0%} of samples", ha="right", va="top",
                    transform=ax.transAxes, fontsize="x-small")
            if i == 0:
                ax.set_title(_CONDITION_TITLES.get(condition, condition), fontsize="medium")
            if i == len(method_names) - 1:
                ax.set_xlabel("time [s]")
    fig.suptitle("The paper's demonstration sent to a soft isotropic goal (red: 20 I N/m; "
                 "dashed red: not SPD)", fontsize="medium")
    return fig


def figure_generalize_non_spd(tables: dict[str, pd.DataFrame]) -> Any:
    """Non-SPD fraction per method and condition, and the paper's case over time.

    Left: over the random draws and seeds, the fraction of profiles with a
    non-SPD sample (bars) and of samples that are not SPD (hatched bars).
    Right: the smallest eigenvalue over time of each DMP towards :math:`20 I`
    (the ``goal`` condition of the paper's case), on a symmetric-log axis.
    """
    Figure = require_matplotlib()
    table = tables["generalize"]
    random = table[table["case"] == "random"]
    method_names = list(dict.fromkeys(random["method"]))
    conditions = list(dict.fromkeys(random["condition"]))
    fig = Figure(figsize=(12, 4.5), layout="constrained")
    ax_bar, ax_eig = fig.subplots(1, 2, width_ratios=(1.2, 1))
    width = 0.8 / max(len(method_names), 1)
    x = np.arange(len(conditions))
    for k, method in enumerate(method_names):
        part = random[random["method"] == method].groupby("condition", sort=False)
        profiles = part["left_cone"].mean().reindex(conditions).to_numpy(dtype=float)
        samples = part["non_spd_fraction"].mean().reindex(conditions).to_numpy(dtype=float)
        color = _METHOD_COLORS.get(method, None)
        offset = x - 0.4 + (k + 0.5) * width
        ax_bar.bar(offset, profiles, width * 0.9, color=color, label=registry.label(method))
        ax_bar.bar(offset, samples, width * 0.9, color="none", edgecolor="k", hatch="//",
                   lw=0.5)
        for xi, value in zip(offset, profiles):
            if np.isfinite(value):
                ax_bar.text(xi, value + 0.01, f"{value:.0%}", ha="center", va="bottom",
                            fontsize="x-small")
    ax_bar.set_xticks(x, conditions)
    ax_bar.set_ylim(0, 1)
    ax_bar.set_ylabel("fraction (bars: profiles leaving the cone; hatched: samples)")
    ax_bar.set_title("New goals, switches and starts drawn from the action space",
                     fontsize="medium")
    ax_bar.legend(fontsize="small")
    profiles = tables["generalize_profiles"]
    goal = profiles[profiles["condition"] == "goal"]
    for method, part in goal.groupby("method", sort=False):
        ax_eig.plot(part["time"], part["min_eigenvalue"], color=_METHOD_COLORS.get(method),
                    label=registry.label(method))
    ax_eig.axhline(0.0, color="k", lw=0.8)
    ax_eig.set_yscale("symlog", linthresh=1.0)
    ax_eig.set_xlabel("time [s]")
    ax_eig.set_ylabel("smallest eigenvalue [N/m]")
    ax_eig.set_title("Towards 20 I N/m from the start (the paper's case)", fontsize="medium")
    ax_eig.legend(fontsize="small")
    return fig

"""Figures of the ``adapt`` experiment: learning curves and adapted stiffness ellipses.

Registered with the experiment (:mod:`evaluation.experiments.adapt`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from evaluation.episode import stiffness_columns
from evaluation.plots import draw_ellipses, require_matplotlib
from spd_envs import manifold

__all__ = ["figure_adapt_learning_curves", "figure_adapt_ellipses"]

_STYLE = {
    "pibb": ("tab:green", "PI^BB (SPD-DMP)"),
    "cma": ("tab:blue", "CMA-ES (SPD-DMP)"),
    "ppo": ("tab:purple", "PPO (SpectralAction)"),
    "imitated": ("0.4", "imitated SPD-DMP"),
    "constant": ("tab:orange", "best constant"),
    "force-aligned": ("tab:red", "force-aligned"),
    "task-aligned": ("tab:red", "task-aligned"),
    "imitated (friction 0.3)": ("0.7", "imitated, demonstrated friction"),
}


def figure_adapt_learning_curves(tables: dict[str, pd.DataFrame]) -> Any:
    """Training return per iteration (mean and min-max over seeds), held-out references."""
    Figure = require_matplotlib()
    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.subplots()
    curves, rows = tables["adapt_curves"], tables["adapt"]
    for method, group in curves.groupby("method", sort=False):
        color, label = _STYLE.get(method, ("k", method))
        stats = group.groupby("iteration")["return"].agg(["mean", "min", "max"])
        ax.plot(stats.index, stats["mean"], color=color, label=f"{label} (training)")
        ax.fill_between(stats.index, stats["min"], stats["max"], color=color, alpha=0.2)
        final = rows.loc[rows["method"] == method, "return"].mean()
        ax.plot(stats.index[-1], final, "o", color=color, label=f"{label} (held-out, final)")
    arm = "success_rate" in rows.columns
    for method in ("imitated", "constant", "force-aligned", "task-aligned",
                   "imitated (friction 0.3)"):
        if method not in set(rows["method"]):
            continue
        value = rows.loc[rows["method"] == method, "return"].mean()
        color, label = _STYLE[method]
        ax.axhline(value, color=color, ls="--", lw=1.0, label=f"{label} (held-out)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("episode return")
    ax.set_title("Adapting the imitated slide on the Panda to friction 0.6" if arm else
                 "Adapting the imitated stiffness to a stronger disturbance along x",
                 fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    return fig


def _matrices(frame: pd.DataFrame) -> np.ndarray:
    cols = [c for c in stiffness_columns(3) if c in frame.columns]
    m = {1: 1, 3: 2, 6: 3}[len(cols)]
    return manifold.mat(frame[stiffness_columns(m)].to_numpy())


def figure_adapt_ellipses(tables: dict[str, pd.DataFrame], every: int = 40) -> Any:
    """Stiffness ellipses along time of the first seed: imitated, adapted, references."""
    Figure = require_matplotlib()
    profiles = tables["adapt_profiles"]
    seed = profiles["seed"].min()
    profiles = profiles[profiles["seed"] == seed]
    methods = [m for m in ("imitated", "pibb", "cma", "ppo (seed 0 episode)", "constant",
                           "force-aligned", "task-aligned") if m in set(profiles["method"])]
    fig = Figure(figsize=(10, 0.9 + 0.42 * len(methods)), layout="constrained")
    ax = fig.subplots()
    biggest = max(float(np.linalg.eigvalsh(_matrices(profiles)[:, :2, :2]).max()), 1.0)
    t_all = np.unique(profiles["t"].to_numpy())
    spacing = every * float(np.median(np.diff(t_all))) if t_all.size > 1 else 1.0
    # the largest semi-axis fills 45 % of the gap between two ellipses, rows as far apart
    scale = 0.45 * spacing / biggest
    for row, method in enumerate(methods):
        frame = profiles[profiles["method"] == method]
        X = _matrices(frame)
        idx = np.unique(np.r_[np.arange(0, len(X), every), len(X) - 1])
        t = frame["t"].to_numpy()[idx]
        centers = np.stack([t, np.full(len(idx), -float(row) * spacing)], axis=1)
        color, label = _STYLE.get(method.split(" ")[0], ("k", method))
        draw_ellipses(ax, centers, X[idx], scale, color=color, label=label)
    ax.set_yticks(-spacing * np.arange(len(methods)),
                  [_STYLE.get(m.split(" ")[0], ("k", m))[1] for m in methods], fontsize=8)
    ax.set_xlabel("t (s)")
    ax.set_xlim(t_all[0] - spacing, t_all[-1] + spacing)
    ax.set_ylim(-spacing * (len(methods) - 0.4), 0.6 * spacing)
    ax.set_aspect("equal")
    ax.set_title(f"Stiffness ellipses (semi-axes proportional to the eigenvalues; seed {seed})",
                 fontsize=10)
    return fig


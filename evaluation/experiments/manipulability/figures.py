"""Figures of the ``manipulability`` experiment, drawn from its tables alone.

``manipulability_ellipses``: the Panda's tip path in the drawing plane for the
first shape, with the projections on that plane (the y-z blocks) of the
demonstrated ellipsoids and of those the arm reaches under each tracking
controller, every 100 steps. ``manipulability_distances``: the affine-invariant
distance to the demonstrated ellipsoids against time, averaged over shapes, per
controller (left) and per method's learned profile tracked end to end (right).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from evaluation.plots import require_matplotlib

__all__ = ["figure_manipulability_distances", "figure_manipulability_ellipses"]


def _ellipse(block: np.ndarray, scale: float, n: int = 60) -> np.ndarray:
    w, v = np.linalg.eigh(block)
    angle = np.linspace(0.0, 2.0 * np.pi, n)
    return scale * (v * np.sqrt(np.maximum(w, 0.0))) @ np.stack([np.cos(angle), np.sin(angle)])


def figure_manipulability_ellipses(tables: dict[str, pd.DataFrame]) -> Any:
    """Tip path and ellipsoid projections (y-z) along it, per tracking controller."""
    Figure = require_matplotlib()
    ell = tables["manipulability_ellipsoids"]
    shape = ell["shape"].iloc[0]
    ell = ell[ell["shape"] == shape]
    sources = [s for s in dict.fromkeys(ell["source"]) if s != "demonstration"]
    fig = Figure(figsize=(3.0 * len(sources), 3.4), layout="constrained")
    axes = fig.subplots(1, len(sources), sharex=True, sharey=True, squeeze=False)[0]
    demo = ell[ell["source"] == "demonstration"]
    for ax, source in zip(axes, sources):
        run = ell[ell["source"] == source]
        ax.plot(demo["x1"], demo["x2"], color="0.6", lw=0.8)
        for frame, style in ((demo, {"color": "0.35", "ls": "--", "lw": 1.0}),
                             (run, {"color": "C0", "lw": 1.2})):
            for k in np.linspace(0, len(frame) - 1, 10).round().astype(int):
                row = frame.iloc[k]
                block = np.array([[row["M11"], row["M12"]], [row["M12"], row["M22"]]])
                pts = _ellipse(block, 0.05)
                ax.plot(row["x1"] + pts[0], row["x2"] + pts[1], **style)
        ax.set_title(source, fontsize="small")
        ax.set_aspect("equal")
        ax.set_xlabel("y (m)")
    axes[0].set_ylabel("z (m)")
    fig.suptitle(f"{shape}: demonstrated (dashed) and tracked ellipsoids, y-z projection x 0.05",
                 fontsize="small")
    return fig


def figure_manipulability_distances(tables: dict[str, pd.DataFrame]) -> Any:
    """Distance to the demonstrated ellipsoids over time, per controller and per method."""
    Figure = require_matplotlib()
    series = tables["manipulability_distance_per_time"]
    controllers = set(tables["manipulability_tracking"]["controller"])
    fig = Figure(figsize=(10, 3.6), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    for ax, chosen, title in ((axes[0], True, "tracking the demonstrated profile"),
                              (axes[1], False, "tracking each method's learned profile")):
        sel = series[series["source"].isin(controllers) == chosen]
        for source, g in sel.groupby("source", sort=False):
            mean = g.groupby("t")["distance"].mean()
            ax.plot(mean.index, mean.to_numpy(), lw=1.2, label=source)
        ax.set_title(title, fontsize="small")
        ax.set_xlabel("t (s)")
        ax.legend(fontsize="x-small")
    axes[0].set_ylabel("affine-invariant distance")
    return fig

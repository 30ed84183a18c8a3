"""The figures of the ``lasa`` experiment: ellipses of the LASA skills and errors
along the phase."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.experiments.lasa import runner as lasa_experiment
from evaluation.plots import (
    method_label,
    require_matplotlib,
)
from spd_envs import manifold

__all__ = ["figure_lasa_ellipses", "figure_lasa_errors", "lasa_sources"]


def _lasa_matrices(frame: pd.DataFrame) -> np.ndarray:
    X = np.empty((len(frame), 2, 2))
    X[:, 0, 0] = frame["x00"].to_numpy()
    X[:, 0, 1] = X[:, 1, 0] = frame["x01"].to_numpy()
    X[:, 1, 1] = frame["x11"].to_numpy()
    return X


def _lasa_row_label(row: str) -> str:
    spec, variant = lasa_experiment.row_method(row)
    suffix = {"single": ", one demonstration", "all": "", "adapt": ", adapted"}.get(variant, "")
    return method_label(spec) + suffix


def lasa_sources(profiles: pd.DataFrame, limit: int = 3) -> list[str]:
    """Leave-one-out reproductions drawn by :func:`figure_lasa_ellipses` by default.

    Each method's row that uses what it knows at run time (``-all-adapt`` for
    a method with a goal, the method itself otherwise), not the reference;
    at most ``limit`` of them, the first and evenly spaced ones after it.
    """
    rows = [src.removesuffix("/loo") for src in dict.fromkeys(profiles["source"])
            if src.endswith("/loo")]
    rows = [r for r in rows if r != lasa_experiment.REFERENCE
            and lasa_experiment.row_method(r)[1] in ("adapt", "own")]
    if len(rows) > limit:
        rows = [rows[int(k)] for k in np.round(np.linspace(0, len(rows) - 1, limit))]
    return [f"{r}/loo" for r in rows]


def figure_lasa_ellipses(
    tables: dict[str, pd.DataFrame],
    shapes: Sequence[str] | None = None,
    n_ellipses: int = 14,
    sources: Sequence[str] | None = None,
) -> Any:
    """Ellipses along the letters: demonstration 0 and its leave-one-out reproductions.

    One row per shape, one column per kind. Each ellipse is
    :math:`\\{c + s\\, X^{1/2} u : \\|u\\| = 1\\}`, drawn at the pen position,
    with a scale ``s`` per panel so that the largest one spans 12 % of the letter.
    ``sources`` are ``"<row>/loo"`` names of ``lasa_profiles``
    (:func:`lasa_sources` by default).
    """
    Figure = require_matplotlib()
    from matplotlib.lines import Line2D

    profiles = tables["lasa_profiles"]
    available = list(dict.fromkeys(profiles["shape"]))
    if shapes is None:
        shapes = [s for s in lasa_experiment.DEFAULT_FIGURE_SHAPES if s in available]
        shapes = shapes or available[:3]
    sources = lasa_sources(profiles) if sources is None else list(sources)
    styles = {"demonstration": {"color": "0.55", "lw": 2.5, "label": "demonstration (left out)"}}
    for k, src in enumerate(sources):
        styles[src] = {"color": f"C{(k + 2) % 10}", "lw": 1.0, "ls": ("-", "--", ":")[k % 3],
                       "label": f"{_lasa_row_label(src.removesuffix('/loo'))} (LOO)"}
    kinds = list(dict.fromkeys(profiles["kind"]))
    fig = Figure(figsize=(4.2 * len(kinds), 3.8 * len(shapes)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(shapes), len(kinds), squeeze=False))
    angles = np.linspace(0, 2 * np.pi, 60)
    circle = np.stack([np.cos(angles), np.sin(angles)])
    for r, shape in enumerate(shapes):
        for c, kind in enumerate(kinds):
            ax = axes[r, c]
            sel = profiles[(profiles["shape"] == shape) & (profiles["kind"] == kind)]
            demo = sel[sel["source"] == "demonstration"]
            xy = demo[["position_0", "position_1"]].to_numpy()
            ax.plot(xy[:, 0], xy[:, 1], color="k", lw=0.6)
            idx = np.unique(np.linspace(0, len(demo) - 1, n_ellipses).astype(int))
            roots = {src: manifold.sqrtm(_lasa_matrices(sel[sel["source"] == src]))
                     for src in styles if (sel["source"] == src).any()}
            biggest = max(float(np.linalg.eigvalsh(R).max()) for R in roots.values())
            scale = 0.06 * float(np.ptp(xy, axis=0).max()) / biggest
            for src, R in roots.items():
                style = {k: v for k, v in styles[src].items() if k != "label"}
                for i in idx:
                    pts = xy[i][:, None] + scale * R[i] @ circle
                    ax.plot(pts[0], pts[1], **style)
            ax.plot(*xy[0], "o", color="k", ms=3)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{shape}: {kind}", fontsize="medium")
            ax.set_xlabel("x [LASA units]")
    handles = [Line2D([], [], **style) for style in styles.values()]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 3)
               if len(kinds) > 1 else 1, fontsize="small")
    return fig


def figure_lasa_errors(tables: dict[str, pd.DataFrame]) -> Any:
    """Log-Euclidean error along the phase, averaged over shapes, per method and kind.

    One color per method spec, one line style per row variant (one
    demonstration, all, all adapted; a method without a goal solid), the
    pointwise-mean reference in black; the legend below the panels.
    """
    Figure = require_matplotlib()
    from matplotlib.lines import Line2D

    per_time = tables["lasa_per_time"]
    col = lasa_experiment.METRICS["log_euclidean"]
    kinds = list(dict.fromkeys(per_time["kind"]))
    rows = list(dict.fromkeys(per_time["method"]))
    specs = list(dict.fromkeys(lasa_experiment.row_method(r)[0] for r in rows
                               if r != lasa_experiment.REFERENCE))
    colors = {spec: f"C{k % 10}" for k, spec in enumerate(specs)}
    variants = {"single": (":", "one demonstration"), "all": ("--", "all demonstrations"),
                "adapt": ("-", "all, adapted (or a method without a goal)"), "own": ("-", "")}
    reference = {"color": "k", "ls": "-.", "lw": 1.0}
    fig = Figure(figsize=(5.0 * len(kinds), 7.0), layout="constrained")
    axes = fig.subplots(2, len(kinds), squeeze=False, sharex=True)
    for c, kind in enumerate(kinds):
        for r, split in enumerate(("fit", "loo")):
            ax = axes[r, c]
            sel = per_time[(per_time["kind"] == kind) & (per_time["split"] == split)]
            for method, group in sel.groupby("method", sort=False):
                curve = group.groupby("step")[[col, "phase"]].mean()
                if method == lasa_experiment.REFERENCE:
                    style = reference
                else:
                    spec, variant = lasa_experiment.row_method(method)
                    style = {"color": colors[spec], "ls": variants[variant][0], "lw": 1.2}
                ax.semilogy(curve["phase"], curve[col], **style)
            ax.set_ylim(bottom=1e-6)
            ax.set_title(f"{kind}, split {split}", fontsize="medium")
            ax.set_ylabel("Log-Euclidean error")
            ax.grid(True, which="both", alpha=0.3)
            if r == 1:
                ax.set_xlabel("phase t / duration")
    used = {lasa_experiment.row_method(r)[1] for r in rows}
    handles = [Line2D([], [], color=colors[spec], lw=2, label=method_label(spec)) for spec in specs]
    handles += [Line2D([], [], color="0.4", ls=ls, lw=1.2, label=text)
                for variant, (ls, text) in variants.items() if text and variant in used]
    if lasa_experiment.REFERENCE in rows:
        handles.append(Line2D([], [], label=lasa_experiment.REFERENCE, **reference))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4),
               fontsize="small")
    fig.suptitle("LASA: error along the movement, mean over shapes and demonstrations")
    return fig

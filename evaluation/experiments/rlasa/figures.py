"""Figures of the ``rlasa`` experiment, drawn from its tables alone.

``rlasa_shapes``: one panel per shape, the demonstrations and each method's
reproductions as curves of the tangent coordinates at the goal
(:math:`vec(\\mathrm{Log}_G X)`, Mandel, LASA units; :math:`V_{11}` against
:math:`V_{22}` draws the letter, the colour of a curve is its method).
``rlasa_summary``: per shape, RiemannianFlow's published mean error beside
each method's, under RiemannianFlow's protocol, and the held-out error.
:func:`figure_rlasa_shape` draws one shape's three coordinates against time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.experiments.rlasa.protocols import published_riemannianflow
from evaluation.plots import require_matplotlib

__all__ = ["figure_rlasa_shape", "figure_rlasa_shapes", "figure_rlasa_summary"]

_DEMO_STYLE = {"color": "0.35", "lw": 1.4, "ls": "--"}
_COORDINATES = (("v11", "$V_{11}$"), ("v22", "$V_{22}$"), ("v12_sqrt2", "$\\sqrt{2}\\,V_{12}$"))


def _figure_class() -> Any:
    return require_matplotlib()


def _methods(profiles: pd.DataFrame) -> list[str]:
    return [s for s in dict.fromkeys(profiles["source"]) if s != "demonstration"]


def _colors(methods: Sequence[str]) -> dict[str, str]:
    return {m: f"C{k % 10}" for k, m in enumerate(methods)}


def _legend(fig: Any, methods: Sequence[str], colors: dict[str, str]) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], label="demonstration", **_DEMO_STYLE)]
    handles += [Line2D([], [], color=colors[m], lw=1.2, label=m) for m in methods]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(6, len(handles)),
               fontsize="small")


def figure_rlasa_shapes(tables: dict[str, pd.DataFrame]) -> Any:
    """One panel per shape: :math:`V_{11}` against :math:`V_{22}` of demos and reproductions."""
    Figure = _figure_class()
    profiles = tables["rlasa_profiles"]
    shapes = list(dict.fromkeys(profiles["shape"]))
    methods = _methods(profiles)
    colors = _colors(methods)
    ncols = min(6, len(shapes))
    nrows = math.ceil(len(shapes) / ncols)
    fig = Figure(figsize=(2.6 * ncols, 2.5 * nrows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, shape in zip(axes, shapes):
        sel = profiles[profiles["shape"] == shape]
        for (source, _), curve in sel.groupby(["source", "demo"], sort=False):
            style = _DEMO_STYLE if source == "demonstration" else {"color": colors[source],
                                                                   "lw": 1.0}
            ax.plot(curve["v11"], curve["v22"], **style)
        ax.plot(0.0, 0.0, "k*", ms=6)
        ax.set_title(shape, fontsize="small")
        ax.tick_params(labelsize="x-small")
        ax.set_aspect("equal", adjustable="datalim")
    for ax in axes[len(shapes):]:
        ax.set_visible(False)
    _legend(fig, methods, colors)
    fig.suptitle("R-LASA SPD: $V_{11}$ vs $V_{22}$ of $\\mathrm{Log}_G X$ (LASA units), "
                 "goal at the star")
    return fig


def figure_rlasa_shape(tables: dict[str, pd.DataFrame], shape: str) -> Any:
    """One shape: the three tangent coordinates at the goal against time."""
    Figure = _figure_class()
    profiles = tables["rlasa_profiles"]
    sel = profiles[profiles["shape"] == shape]
    if not len(sel):
        raise ValueError(f"shape {shape!r} is not in the tables; found "
                         f"{list(dict.fromkeys(profiles['shape']))}")
    methods = _methods(profiles)
    colors = _colors(methods)
    fig = Figure(figsize=(10.0, 3.4), layout="constrained")
    axes = fig.subplots(1, 3, sharex=True)
    for ax, (col, name) in zip(axes, _COORDINATES):
        for (source, _), curve in sel.groupby(["source", "demo"], sort=False):
            style = _DEMO_STYLE if source == "demonstration" else {"color": colors[source],
                                                                   "lw": 1.0}
            ax.plot(curve["t"], curve[col], **style)
        ax.set_xlabel("time [s]")
        ax.set_title(name)
    axes[0].set_ylabel("LASA units")
    _legend(fig, methods, colors)
    fig.suptitle(f"R-LASA SPD, {shape}: Mandel coordinates of $\\mathrm{{Log}}_G X$")
    return fig


def figure_rlasa_summary(tables: dict[str, pd.DataFrame]) -> Any:
    """Per shape, RiemannianFlow's published mean error beside ours, and the held-out error."""
    Figure = _figure_class()

    rows = tables["rlasa"]
    shapes = list(dict.fromkeys(rows["shape"]))
    methods = list(dict.fromkeys(rows["method"]))
    colors = _colors(methods)
    published = published_riemannianflow().set_index("shape")["avg_log_euclidean"]
    fig = Figure(figsize=(max(7.0, 0.42 * len(shapes) + 2.5), 6.4), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    x = np.arange(len(shapes))
    width = 0.8 / (len(methods) + 1)
    top.bar(x - 0.4 + width / 2, published.loc[shapes].to_numpy(), width, color="0.6",
            label="RiemannianFlow (published)")
    for k, (protocol, ax) in enumerate((("riemannianflow", top), ("held-out", bottom))):
        sel = rows[rows["protocol"] == protocol]
        for j, m in enumerate(methods):
            values = sel[sel["method"] == m].groupby("shape")["mean_log_euclidean"].mean()
            offset = (j + 1) * width if protocol == "riemannianflow" else j * width
            ax.bar(x - 0.4 + width / 2 + offset, values.reindex(shapes).to_numpy(), width,
                   color=colors[m], label=m)
        ax.set_ylabel("mean Log-Euclidean error")
        ax.grid(True, axis="y", alpha=0.3)
        ax.set_title("RiemannianFlow's protocol (training demonstrations)" if k == 0
                     else "held-out protocol (3 demonstrations learn, the 4th scores)",
                     fontsize="medium")
        ax.legend(fontsize="x-small")
    bottom.set_xticks(x, shapes, rotation=60, ha="right", fontsize="small")
    return fig

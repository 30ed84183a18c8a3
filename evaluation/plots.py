"""What the figures of every experiment share: matplotlib on demand, colors, line
styles, labels and stiffness ellipses.

Matplotlib is an optional extra (``plot``), imported only when a
figure is drawn; the object-oriented API (:class:`matplotlib.figure.Figure`)
is used, so no GUI backend and no global pyplot state are involved.
Every figure is drawn from the CSV tables alone, so it can be redrawn later.
The figures themselves live with their experiments
(``evaluation/experiments/<name>/figures.py``) and are registered with them
(:func:`evaluation.registry.register_experiment`); this module imports no
experiment.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evaluation import registry
from evaluation.episode import stiffness_columns
from evaluation.parallel import MissingExtraError
from methods import registry as method_registry
from spd_envs import manifold
from spd_envs._extras import install_hint

__all__ = [
    "COLORS",
    "by_method",
    "coinciding",
    "draw_ellipses",
    "first_seed",
    "method_color",
    "method_family",
    "method_label",
    "require_matplotlib",
    "shared_dashes",
    "stiffness_matrices",
    "write_figures",
]

COLORS = {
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
        When matplotlib is not installed (extra ``plot``).
    """
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingExtraError(
            f"figures need matplotlib; install it with {install_hint('plot')} "
            "(the CSV tables were written anyway)"
        ) from None
    return Figure


def first_seed(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["seed"] == df["seed"].iloc[0]] if "seed" in df else df


def method_label(spec: str) -> str:
    """The registry's label of a method spec; the spec itself for an unregistered one."""
    try:
        return method_registry.label(spec)
    except ValueError:
        return str(spec)


def method_family(spec: str) -> str:
    """The label of the method family of ``spec`` (``"GMM/GMR"`` for ``"gmr-4"``)."""
    try:
        return method_registry.label(method_registry.parse_spec(spec)[0])
    except ValueError:
        return str(spec)


def by_method(df: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """The rows of each method, in table order (one group without a ``method`` column)."""
    if "method" not in df:
        return [("", df)]
    return [(str(m), part) for m, part in df.groupby("method", sort=False)]


METHOD_COLORS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:cyan")


def method_color(k: int) -> str:
    """The color of the k-th method's reproduction (the first one green, as in the paper)."""
    return METHOD_COLORS[k % len(METHOD_COLORS)]


def shared_dashes(k: int, n: int) -> Any:
    """Line style of the k-th of ``n`` curves that may lie on top of each other.

    Solid when alone; else dashes offset so that the ``n`` curves take turns
    along a common path, so that every one of them stays visible where they
    coincide (the four DMPs reproduce the demonstration within 1e-4).
    """
    return "-" if n == 1 else (2.5 * k, (2.5, 2.5 * (n - 1)))


def coinciding(curves: Sequence[np.ndarray], rtol: float = 0.5) -> list[tuple[int, int]]:
    """``(k, n)`` of each curve: its place in its group of coinciding curves and the group's size.

    Curves of the same length coincide when they differ by less than
    ``rtol`` relative at 90 % of the samples, the first of a group standing for it.
    """
    groups: list[list[int]] = []
    for i, curve in enumerate(curves):
        for group in groups:
            first = curves[group[0]]
            if first.shape == curve.shape:
                with np.errstate(divide="ignore", invalid="ignore"):
                    close = np.abs(curve - first) <= rtol * np.abs(first)
                if np.mean(close | (curve == first)) >= 0.9:
                    group.append(i)
                    break
        else:
            groups.append([i])
    place = {}
    for group in groups:
        for k, i in enumerate(group):
            place[i] = (k, len(group))
    return [place[i] for i in range(len(curves))]


def stiffness_matrices(frame: pd.DataFrame) -> np.ndarray:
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


def write_figures(
    experiment: str, tables: dict[str, pd.DataFrame], folder: str | os.PathLike, every: int = 20
) -> list[Path]:
    """Draw the figures registered with ``experiment`` and save them as PNG in ``folder``.

    The figures are those of ``register_experiment(..., figures=...)``: ``(file
    stem, fn, takes_every)``, ``fn(tables)`` or, when ``takes_every``,
    ``fn(tables, every)`` returning a matplotlib Figure, saved as ``<stem>.png``.

    Raises
    ------
    MissingExtraError
        When matplotlib is not installed.
    """
    require_matplotlib()
    written = []
    for stem, fn, takes_every in registry.experiment(experiment).figures:
        fig = fn(tables, every) if takes_every else fn(tables)
        path = Path(folder) / f"{stem}.png"
        fig.savefig(path, dpi=120)
        written.append(path)
    return written

"""The figures of the experiments (the paper's Figs. 1-5, LASA), drawn from their tidy tables.

Matplotlib is an optional extra (``plot``), imported only when a
figure is drawn; the object-oriented API (:class:`matplotlib.figure.Figure`)
is used, so no GUI backend and no global pyplot state are involved.
Every figure is drawn from the CSV tables alone, so it can be redrawn later.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evaluation import lasa_experiment
from evaluation.episode import stiffness_columns
from evaluation.parallel import MissingExtraError
from methods import registry
from spd_envs import manifold
from spd_envs._extras import install_hint

__all__ = [
    "FIGURES",
    "draw_ellipses",
    "figure_compare_errors",
    "figure_goal_switch_distances",
    "figure_goal_switch_ellipses",
    "figure_lasa_ellipses",
    "figure_lasa_errors",
    "figure_reproduce_distances",
    "figure_reproduce_ellipses",
    "lasa_sources",
    "register_figures",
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


def _first_seed(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["seed"] == df["seed"].iloc[0]] if "seed" in df else df


def _label(spec: str) -> str:
    """The registry's label of a method spec; the spec itself for an unregistered one."""
    try:
        return registry.label(spec)
    except ValueError:
        return str(spec)


def _family(spec: str) -> str:
    """The label of the method family of ``spec`` (``"GMM/GMR"`` for ``"gmr-4"``)."""
    try:
        return registry.label(registry.parse_spec(spec)[0])
    except ValueError:
        return str(spec)


def _by_method(df: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """The rows of each method, in table order (one group without a ``method`` column)."""
    if "method" not in df:
        return [("", df)]
    return [(str(m), part) for m, part in df.groupby("method", sort=False)]


_METHOD_COLORS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:cyan")


def _method_color(k: int) -> str:
    """The color of the k-th method's reproduction (the first one green, as in the paper)."""
    return _METHOD_COLORS[k % len(_METHOD_COLORS)]


def _shared_dashes(k: int, n: int) -> Any:
    """Line style of the k-th of ``n`` curves that may lie on top of each other.

    Solid when alone; else dashes offset so that the ``n`` curves take turns
    along a common path, so that every one of them stays visible where they
    coincide (the four DMPs reproduce the demonstration within 1e-4).
    """
    return "-" if n == 1 else (2.5 * k, (2.5, 2.5 * (n - 1)))


def _coinciding(curves: Sequence[np.ndarray], rtol: float = 0.5) -> list[tuple[int, int]]:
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
    groups = _by_method(profiles)
    demo = groups[0][1][groups[0][1]["source"] == "demonstration"]
    X_demo = _matrices(demo)
    reps = [(method, _matrices(part[part["source"] == "reproduce"]))
            for method, part in groups if (part["source"] == "reproduce").any()]
    idx = np.unique(np.r_[np.arange(0, len(demo), every), len(demo) - 1])
    biggest = float(np.linalg.eigvalsh(
        np.concatenate([X_demo] + [X for _, X in reps])[:, :2, :2]).max())
    if "position_0" in demo and demo["position_0"].notna().all():
        xy = demo[["position_0", "position_1"]].to_numpy()
        extent = float(np.ptp(xy, axis=0).max()) or 1.0
        scale = 0.06 * extent / biggest
        ax_xy.plot(xy[:, 0], xy[:, 1], color="k", lw=0.8, label="mass trajectory")
        draw_ellipses(ax_xy, xy[idx], X_demo[idx], scale, color=_COLORS["demonstration"], lw=2.5,
                      label="demonstration")
        for k, (method, X_rep) in enumerate(reps):
            draw_ellipses(ax_xy, xy[idx], X_rep[idx], scale, color=_method_color(k), lw=1.2,
                          ls=_shared_dashes(k, len(reps)), label=_label(method))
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
    for k, (_, X_rep) in enumerate(reps):
        draw_ellipses(ax_t, centers, X_rep[idx], scale_t, color=_method_color(k), lw=1.2,
                      ls=_shared_dashes(k, len(reps)))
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
    """Fig. 1: demonstrated (gray) and reproduced (green, then one color per
    method) stiffness ellipses, along the Cartesian trajectory of the mass
    (top) and over time (bottom)."""
    profiles = _first_seed(tables["reproduce_profiles"])
    labels = [_label(m) for m, _ in _by_method(profiles)]
    names = " and ".join(labels) if len(labels) <= 2 else "each method's"
    return _ellipse_panels(profiles, every,
                           f"Stiffness profile: demonstration and {names} reproduction")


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
    groups = _by_method(per_time)
    if len(groups) == 1:  # the paper's figure: linear axes, the episode dashed
        rows = groups[0][1]
        for setting, style in (("reproduce", "-"), ("episode", "--")):
            part = rows[rows["setting"] == setting]
            for ax, col in ((ax_le, "log_euclidean_distance"), (ax_j, "jbld_divergence")):
                ax.plot(part["time"], part[col], style, color="C0", label=setting)
    else:  # log axes (the errors span decades); coinciding curves share their path
        for ax, col in ((ax_le, "log_euclidean_distance"), (ax_j, "jbld_divergence")):
            parts = [{setting: rows[rows["setting"] == setting]
                      for setting in ("reproduce", "episode")} for _, rows in groups]
            values = [np.where(p["reproduce"][col] > 0, p["reproduce"][col], np.nan)
                      for p in parts]
            for k, ((method, _), part, y, (i, n)) in enumerate(
                    zip(groups, parts, values, _coinciding(values))):
                ax.semilogy(part["reproduce"]["time"], y, color=f"C{k}",
                            ls=_shared_dashes(i, n), label=f"{_label(method)}, reproduce")
                episode = part["episode"].iloc[k::len(groups) * 5]
                ax.semilogy(episode["time"], episode[col].where(episode[col] > 0), "x",
                            ms=3.5, color=f"C{k}", label=f"{_label(method)}, episode")
    ax_le.legend(fontsize="small", ncols=1 if len(groups) == 1 else 2)
    title = _label(groups[0][0]) if len(groups) == 1 else "Each method"
    fig.suptitle(f"{title}: distance to the demonstration")
    return fig


def figure_goal_switch_ellipses(tables: dict[str, pd.DataFrame], every: int = 20) -> Any:
    """Fig. 3: the goal-switched profile (green), the ellipse at the switch
    (blue) and the new goal (red), along the trajectory and over time."""
    profiles = _first_seed(tables["goal_switch_profiles"])
    t_switch = float(profiles["t_switch"].iloc[0])
    rep = profiles[profiles["source"] == "reproduce"]
    rep = _by_method(rep)[0][1] if len(rep) else rep  # the switch of the first method run
    X_goal = _matrices(_by_method(profiles)[0][1].query("source == 'new_goal'"))

    def extra(ax: Any, centers: np.ndarray, scale: float) -> None:
        if len(rep):
            at = int(np.argmin(np.abs(rep["time"].to_numpy() - t_switch)))
            draw_ellipses(ax, centers[[at]], _matrices(rep.iloc[[at]]), scale,
                          color=_COLORS["switch"], lw=2, label="goal switch")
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
    if len(per_time):
        per_time = per_time[per_time["setting"] == "reproduce"]
    groups = _by_method(per_time) if len(per_time) else []
    styles = ("-", "--", ":", "-.")
    for k, (method, rows) in enumerate(groups):
        for phase, color in (("d1", _COLORS["switch"]), ("d2", _COLORS["new_goal"])):
            part = rows[rows["distance"] == phase]
            name = phase if len(groups) == 1 else f"{_label(method)}, {phase}"
            for ax, col in ((ax_le, "log_euclidean_distance"), (ax_j, "jbld_divergence")):
                ax.plot(part["time"], part[col], styles[k % 4], color=color, label=name)
    if groups:
        ax_le.legend(fontsize="small")
    else:
        ax_le.text(0.5, 0.5, "no method with goal switching was run", ha="center",
                   va="center", transform=ax_le.transAxes)
    fig.suptitle("Goal switching: d1 to the demonstration, d2 to the new goal")
    return fig


def figure_compare_errors(tables: dict[str, pd.DataFrame]) -> Any:
    """Fig. 5: Log-Euclidean error over time of each method (GMM/GMR with 1, 4, 7, 10
    states and SPD-DMP by default)."""
    Figure = require_matplotlib()
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    per_time = _first_seed(tables["compare_per_time"])
    parts = list(per_time.groupby("method", sort=False))
    # an exact zero (the start of a DMP) has no place on log axes
    values = [np.where(p["log_euclidean_distance"] > 0, p["log_euclidean_distance"], np.nan)
              for _, p in parts]
    for (method, part), y, (i, n) in zip(parts, values, _coinciding(values)):
        ax.semilogy(part["time"], y, ls=_shared_dashes(i, n), label=_label(method))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("Log-Euclidean distance to the demonstration")
    ax.legend(fontsize="small", ncols=3)
    families = list(dict.fromkeys(_family(m) for m in per_time["method"].unique()))
    fig.suptitle(" vs ".join(families) if len(families) <= 3
                 else f"{families[0]} vs " + ", ".join(families[1:]))
    return fig


# --------------------------------------------------------------------------- LASA


def _lasa_matrices(frame: pd.DataFrame) -> np.ndarray:
    X = np.empty((len(frame), 2, 2))
    X[:, 0, 0] = frame["x00"].to_numpy()
    X[:, 0, 1] = X[:, 1, 0] = frame["x01"].to_numpy()
    X[:, 1, 1] = frame["x11"].to_numpy()
    return X


def _lasa_row_label(row: str) -> str:
    spec, variant = lasa_experiment.row_method(row)
    suffix = {"single": ", one demonstration", "all": "", "adapt": ", adapted"}.get(variant, "")
    return _label(spec) + suffix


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
    handles = [Line2D([], [], color=colors[spec], lw=2, label=_label(spec)) for spec in specs]
    handles += [Line2D([], [], color="0.4", ls=ls, lw=1.2, label=text)
                for variant, (ls, text) in variants.items() if text and variant in used]
    if lasa_experiment.REFERENCE in rows:
        handles.append(Line2D([], [], label=lasa_experiment.REFERENCE, **reference))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4),
               fontsize="small")
    fig.suptitle("LASA: error along the movement, mean over shapes and demonstrations")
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
        ("lasa_ellipses", figure_lasa_ellipses, False),
        ("lasa_errors", figure_lasa_errors, False),
    ],
}


def register_figures(
    experiment: str,
    figures: list[tuple[str, Callable[..., Any], bool]],
    *,
    overwrite: bool = False,
) -> None:
    """Register the figures ``spd-eval`` draws for ``experiment``.

    Parameters
    ----------
    experiment : str
        The experiment's registered name.
    figures : list of (str, callable, bool)
        ``(file stem, fn, takes_every)``: ``fn(tables)`` or, when
        ``takes_every``, ``fn(tables, every)`` returns a matplotlib Figure,
        saved as ``<stem>.png``.
    overwrite : bool
        Replace figures registered earlier for ``experiment``.

    Raises
    ------
    ValueError
        On figures already registered for ``experiment``, or malformed entries.
    """
    if experiment in FIGURES and not overwrite:
        raise ValueError(
            f"figures of experiment {experiment!r} are already registered; pass "
            "overwrite=True to replace them"
        )
    for item in figures:
        if not (isinstance(item, tuple) and len(item) == 3 and isinstance(item[0], str)
                and callable(item[1])):
            raise ValueError(
                "figures must be (file stem, function, takes_every) tuples; "
                f"found {item!r}"
            )
    FIGURES[experiment] = list(figures)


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
    for stem, fn, takes_every in FIGURES.get(experiment, []):
        fig = fn(tables, every) if takes_every else fn(tables)
        path = Path(folder) / f"{stem}.png"
        fig.savefig(path, dpi=120)
        written.append(path)
    return written

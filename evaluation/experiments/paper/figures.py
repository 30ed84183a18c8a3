"""The paper's Figs. 1-5, drawn from the tables of ``reproduce``, ``goal-switch``
and ``compare``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from evaluation.plots import (
    COLORS,
    by_method,
    coinciding,
    draw_ellipses,
    first_seed,
    method_color,
    method_family,
    method_label,
    require_matplotlib,
    shared_dashes,
    stiffness_matrices,
)

__all__ = [
    "figure_compare_errors",
    "figure_goal_switch_distances",
    "figure_goal_switch_ellipses",
    "figure_reproduce_distances",
    "figure_reproduce_ellipses",
]


def _ellipse_panels(
    profiles: pd.DataFrame, every: int, title: str, extra: Callable[..., None] | None = None
) -> Any:
    Figure = require_matplotlib()
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax_xy, ax_t = fig.subplots(2, 1, height_ratios=(4, 1))
    groups = by_method(profiles)
    demo = groups[0][1][groups[0][1]["source"] == "demonstration"]
    X_demo = stiffness_matrices(demo)
    reps = [(method, stiffness_matrices(part[part["source"] == "reproduce"]))
            for method, part in groups if (part["source"] == "reproduce").any()]
    idx = np.unique(np.r_[np.arange(0, len(demo), every), len(demo) - 1])
    biggest = float(np.linalg.eigvalsh(
        np.concatenate([X_demo] + [X for _, X in reps])[:, :2, :2]).max())
    if "position_0" in demo and demo["position_0"].notna().all():
        xy = demo[["position_0", "position_1"]].to_numpy()
        extent = float(np.ptp(xy, axis=0).max()) or 1.0
        scale = 0.06 * extent / biggest
        ax_xy.plot(xy[:, 0], xy[:, 1], color="k", lw=0.8, label="mass trajectory")
        draw_ellipses(ax_xy, xy[idx], X_demo[idx], scale, color=COLORS["demonstration"], lw=2.5,
                      label="demonstration")
        for k, (method, X_rep) in enumerate(reps):
            draw_ellipses(ax_xy, xy[idx], X_rep[idx], scale, color=method_color(k), lw=1.2,
                          ls=shared_dashes(k, len(reps)), label=method_label(method))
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
    draw_ellipses(ax_t, centers, X_demo[idx], scale_t, color=COLORS["demonstration"], lw=2.5)
    for k, (_, X_rep) in enumerate(reps):
        draw_ellipses(ax_t, centers, X_rep[idx], scale_t, color=method_color(k), lw=1.2,
                      ls=shared_dashes(k, len(reps)))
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
    profiles = first_seed(tables["reproduce_profiles"])
    labels = [method_label(m) for m, _ in by_method(profiles)]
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
    per_time = first_seed(tables["reproduce_per_time"])
    groups = by_method(per_time)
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
                    zip(groups, parts, values, coinciding(values))):
                ax.semilogy(part["reproduce"]["time"], y, color=f"C{k}",
                            ls=shared_dashes(i, n), label=f"{method_label(method)}, reproduce")
                episode = part["episode"].iloc[k::len(groups) * 5]
                ax.semilogy(episode["time"], episode[col].where(episode[col] > 0), "x",
                            ms=3.5, color=f"C{k}", label=f"{method_label(method)}, episode")
    ax_le.legend(fontsize="small", ncols=1 if len(groups) == 1 else 2)
    title = method_label(groups[0][0]) if len(groups) == 1 else "Each method"
    fig.suptitle(f"{title}: distance to the demonstration")
    return fig


def figure_goal_switch_ellipses(tables: dict[str, pd.DataFrame], every: int = 20) -> Any:
    """Fig. 3: the goal-switched profile (green), the ellipse at the switch
    (blue) and the new goal (red), along the trajectory and over time."""
    profiles = first_seed(tables["goal_switch_profiles"])
    t_switch = float(profiles["t_switch"].iloc[0])
    rep = profiles[profiles["source"] == "reproduce"]
    rep = by_method(rep)[0][1] if len(rep) else rep  # the switch of the first method run
    X_goal = stiffness_matrices(by_method(profiles)[0][1].query("source == 'new_goal'"))

    def extra(ax: Any, centers: np.ndarray, scale: float) -> None:
        if len(rep):
            at = int(np.argmin(np.abs(rep["time"].to_numpy() - t_switch)))
            draw_ellipses(ax, centers[[at]], stiffness_matrices(rep.iloc[[at]]), scale,
                          color=COLORS["switch"], lw=2, label="goal switch")
        draw_ellipses(ax, centers[[-1]], X_goal, scale, color=COLORS["new_goal"], lw=2,
                      label="new goal")

    return _ellipse_panels(profiles, every, "Goal switching at the middle of the movement", extra)


def figure_goal_switch_distances(tables: dict[str, pd.DataFrame]) -> Any:
    """Fig. 4: d1 (to the demonstration, before the switch, blue) and d2 (to
    the new goal, after it, red) over time."""
    Figure = require_matplotlib()
    fig = Figure(figsize=(8, 5), layout="constrained")
    ax_le, ax_j = _distance_axes(fig)
    per_time = first_seed(tables["goal_switch_per_time"])
    if len(per_time):
        per_time = per_time[per_time["setting"] == "reproduce"]
    groups = by_method(per_time) if len(per_time) else []
    styles = ("-", "--", ":", "-.")
    for k, (method, rows) in enumerate(groups):
        for phase, color in (("d1", COLORS["switch"]), ("d2", COLORS["new_goal"])):
            part = rows[rows["distance"] == phase]
            name = phase if len(groups) == 1 else f"{method_label(method)}, {phase}"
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
    per_time = first_seed(tables["compare_per_time"])
    parts = list(per_time.groupby("method", sort=False))
    # an exact zero (the start of a DMP) has no place on log axes
    values = [np.where(p["log_euclidean_distance"] > 0, p["log_euclidean_distance"], np.nan)
              for _, p in parts]
    for (method, part), y, (i, n) in zip(parts, values, coinciding(values)):
        ax.semilogy(part["time"], y, ls=shared_dashes(i, n), label=method_label(method))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("Log-Euclidean distance to the demonstration")
    ax.legend(fontsize="small", ncols=3)
    families = list(dict.fromkeys(method_family(m) for m in per_time["method"].unique()))
    fig.suptitle(" vs ".join(families) if len(families) <= 3
                 else f"{families[0]} vs " + ", ".join(families[1:]))
    return fig

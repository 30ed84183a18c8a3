"""The figure of ``spd-eval contact``: force traces and stiffness ellipses along the path."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

__all__ = ["figure_contact_forces", "figure_peg_forces"]


def figure_contact_forces(tables: dict[str, pd.DataFrame]) -> Any:
    """Filtered normal force along the slide at +1 cm (the demonstrated 45 degrees and the
    steepest new angle), and the stiffness ellipses (x-z plane) along the tip path, for
    the methods and references (first seed)."""
    import matplotlib.pyplot as plt

    traces = tables["contact_traces"]
    if traces.empty:
        fig, _ = plt.subplots()
        return fig
    seed = traces["seed"].min()
    traces = traces[traces["seed"] == seed]
    settings = [s for s in ("demonstrated", "new angle") if s in set(traces["setting"])]
    fig, axes = plt.subplots(2, len(settings), figsize=(5.5 * len(settings), 7.5),
                             squeeze=False)
    names = list(dict.fromkeys(traces["method"]))
    colours = plt.cm.tab20(np.linspace(0, 1, max(len(names), 2)))
    for col, setting in enumerate(settings):
        rows = traces[traces["setting"] == setting]
        rows = rows[rows["angle_deg"] == rows["angle_deg"].max()]  # one surface per panel
        ax = axes[0, col]
        for name, colour in zip(names, colours):
            r = rows[rows["method"] == name]
            if r.empty:
                continue
            angle = r["angle_deg"].iloc[0]
            ax.plot(r["t"], r["normal_force"], color=colour, lw=1, label=name)
        ax.axhspan(3, 20, color="0.9", zorder=0)
        ax.axvspan(0.75, 2.75, color="0.95", zorder=0)
        ax.set_title(f"{setting}: {angle:g} deg surface, +10 mm offset", fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("normal force, 25 ms mean (N)")
        ax.set_ylim(-2, 60)
        ax = axes[1, col]
        circle = np.stack([np.cos(np.linspace(0, 2 * np.pi, 49)),
                           np.sin(np.linspace(0, 2 * np.pi, 49))])
        for name, colour in zip(names, colours):
            r = rows[rows["method"] == name]
            if r.empty:
                continue
            ax.plot(r["x"], r["z"], color=colour, lw=0.8)
            for _, row in r.iloc[::12].iterrows():
                k = np.array([[row["K00"], row["K02"]], [row["K20"], row["K22"]]])
                w, v = np.linalg.eigh(k)
                pts = (v * (0.012 * w / 3000.0)) @ circle
                ax.plot(row["x"] + pts[0], row["z"] + pts[1], color=colour, lw=0.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.set_title("tip path and stiffness ellipses (x-z)", fontsize=9)
    axes[0, -1].legend(fontsize=6, loc="upper right", ncol=2)
    fig.tight_layout()
    return fig


def figure_peg_forces(tables: dict[str, pd.DataFrame]) -> Any:
    """Filtered contact force along the insertion (the demonstrated 20 degree hole and the
    new one, first misalignment), and the stiffness ellipses along the path in the hole's
    plane (across the hole, u, and along its axis), for the methods and references."""
    import matplotlib.pyplot as plt

    from spd_envs.robot.peg_in_hole import hole_frame

    traces = tables.get("contact_peg_traces", pd.DataFrame())
    if traces.empty:
        fig, _ = plt.subplots()
        return fig
    traces = traces[traces["seed"] == traces["seed"].min()]
    settings = [s for s in ("demonstrated", "new angle") if s in set(traces["setting"])]
    fig, axes = plt.subplots(2, len(settings), figsize=(5.5 * len(settings), 7.5),
                             squeeze=False)
    names = list(dict.fromkeys(traces["method"]))
    colours = plt.cm.tab20(np.linspace(0, 1, max(len(names), 2)))
    circle = np.stack([np.cos(np.linspace(0, 2 * np.pi, 49)),
                       np.sin(np.linspace(0, 2 * np.pi, 49))])
    for col, setting in enumerate(settings):
        rows = traces[traces["setting"] == setting]
        tilt = rows["tilt_deg"].max()
        rows = rows[rows["tilt_deg"] == tilt]
        frame = hole_frame(np.radians(tilt))
        basis = np.stack([frame[:, 0], frame[:, 2]])
        top, bottom = axes[0, col], axes[1, col]
        for name, colour in zip(names, colours):
            r = rows[rows["method"] == name]
            if r.empty:
                continue
            top.plot(r["t"], r["contact_force"], color=colour, lw=1, label=name)
            path = r[["x", "y", "z"]].to_numpy() @ basis.T
            bottom.plot(path[:, 0], path[:, 1], color=colour, lw=0.8)
            for i in range(0, len(r), 12):
                k = r.iloc[i][[f"K{a}{b}" for a in range(3) for b in range(3)]]
                k2 = basis @ k.to_numpy(float).reshape(3, 3) @ basis.T
                w, v = np.linalg.eigh(k2)
                pts = (v * (0.01 * w / 3000.0)) @ circle
                bottom.plot(path[i, 0] + pts[0], path[i, 1] + pts[1], color=colour, lw=0.5)
        top.axhline(25.0, color="tab:red", lw=0.8, ls="--")
        top.set_title(f"{setting}: hole tilted {tilt:g} deg", fontsize=9)
        top.set_xlabel("t (s)")
        top.set_ylabel("contact force, 25 ms mean (N)")
        bottom.set_aspect("equal")
        bottom.set_xlabel("across the hole, u (m)")
        bottom.set_ylabel("along the hole axis (m)")
        bottom.set_title("peg path and stiffness ellipses (u-axis plane)", fontsize=9)
    axes[0, -1].legend(fontsize=6, loc="upper left", ncol=2)
    fig.tight_layout()
    return fig

"""Which constant stiffnesses insert the peg: the measurement behind the peg task's design.

``python -m evaluation.experiments.contact.sweep [--radii MM ...] [--directions N]
[--tilts DEG ...] [--friction MU] [--chamfer MM] [--n-jobs N]`` runs every
stiffness of :data:`STIFFNESSES` on :class:`~spd_envs.robot.peg_in_hole.PandaPegInHoleEnv`
at each misalignment radius, in ``N`` directions evenly spaced around the hole
axis, for each hole tilt, and prints the successes (task metric of the
environment) per stiffness and radius, with the mean deepest point and the
largest peak force.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.parallel import Trial, run_trials

__all__ = ["STIFFNESSES", "sweep", "main"]

#: name -> (eigenvalues across, across, along the hole axis, aligned with the hole?)
STIFFNESSES = {
    "300 I": ((300.0, 300.0, 300.0), False),
    "500 I": ((500.0, 500.0, 500.0), False),
    "800 I": ((800.0, 800.0, 800.0), False),
    "1200 I": ((1200.0, 1200.0, 1200.0), False),
    "2000 I": ((2000.0, 2000.0, 2000.0), False),
    "diag(300, 300, 2000)": ((300.0, 300.0, 2000.0), False),
    "aligned (300, 300, 2000)": ((300.0, 300.0, 2000.0), True),
    "aligned (300, 300, 3000)": ((300.0, 300.0, 3000.0), True),
    "aligned (600, 600, 2000)": ((600.0, 600.0, 2000.0), True),
}


def _stiffness(name: str, tilt: float) -> np.ndarray:
    from spd_envs.robot.peg_in_hole import hole_frame

    values, with_hole = STIFFNESSES[name]
    frame = hole_frame(tilt) if with_hole else np.eye(3)
    return frame @ np.diag(values) @ frame.T


def _trial(seed_seq: Any, *, name: str, tilt: float, radius: float, directions: int,
           env_kwargs: dict[str, Any]) -> list[dict[str, Any]]:
    from evaluation.experiments.contact.peg import run_peg
    from spd_envs.robot.peg_in_hole import PandaPegInHoleEnv

    env = PandaPegInHoleEnv(**env_kwargs)
    profile = np.repeat(_stiffness(name, tilt)[None], env.horizon, axis=0)
    rows = []
    for k in range(directions):
        phi = 2.0 * math.pi * k / directions
        out = run_peg(env, profile, tilt, (radius * math.cos(phi), radius * math.sin(phi)))
        rows.append({"stiffness": name, "tilt_deg": math.degrees(tilt),
                     "radius_mm": 1000 * radius, "direction_deg": math.degrees(phi), **out})
    env.close()
    return rows


def sweep(radii: Sequence[float] = (0.006, 0.008, 0.009, 0.010, 0.011), directions: int = 4,
          tilts: Sequence[float] = (math.radians(20.0), math.radians(40.0)),
          names: Sequence[str] | None = None, n_jobs: int = 1,
          **env_kwargs: Any) -> pd.DataFrame:
    """One row per episode (see the module)."""
    names = list(STIFFNESSES) if names is None else list(names)
    trials = [Trial(f"peg-sweep/{n}/{t:.4f}/{r:.4f}", 0, _trial,
                    {"name": n, "tilt": t, "radius": r, "directions": directions,
                     "env_kwargs": env_kwargs})
              for n in names for t in tilts for r in radii]
    return pd.DataFrame([row for rows in run_trials(trials, n_jobs=n_jobs) for row in rows])


def table(rows: pd.DataFrame) -> pd.DataFrame:
    """Successes / episodes per stiffness (rows) and misalignment radius (columns)."""
    grouped = rows.groupby(["stiffness", "radius_mm"], sort=False)["success"]
    counts = grouped.agg(lambda s: f"{int(s.sum())}/{len(s)}").unstack("radius_mm")
    counts.columns = [f"{c:g} mm" for c in counts.columns]
    extra = rows.groupby("stiffness", sort=False).agg(
        depth_mm=("max_depth", lambda x: round(1000 * x.mean(), 1)),
        peak_force_max=("peak_force", lambda x: round(x.max(), 1)))
    return counts.join(extra)


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    parser = argparse.ArgumentParser(prog="python -m evaluation.experiments.contact.sweep",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--radii", type=float, nargs="+", default=[6, 8, 9, 10, 11],
                        help="misalignment radii (mm)")
    parser.add_argument("--directions", type=int, default=4)
    parser.add_argument("--tilts", type=float, nargs="+", default=[20, 40], help="degrees")
    parser.add_argument("--friction", type=float, default=0.6)
    parser.add_argument("--chamfer", type=float, default=6.0, help="mm")
    parser.add_argument("--n-jobs", type=int, default=1)
    args = parser.parse_args(argv)
    rows = sweep([r / 1000 for r in args.radii], args.directions,
                 [math.radians(t) for t in args.tilts], n_jobs=args.n_jobs,
                 friction=args.friction, chamfer=args.chamfer / 1000)
    for tilt, part in rows.groupby("tilt_deg"):
        print(f"\nhole tilted {tilt:g} deg, friction {args.friction:g}, chamfer "
              f"{args.chamfer:g} mm: successes over {args.directions} directions")
        print(table(part).to_markdown())
    return rows


if __name__ == "__main__":  # pragma: no cover
    main()

"""The peg-in-hole task of ``spd-eval contact``.

:class:`spd_envs.robot.peg_in_hole.PandaPegInHoleEnv`: a peg inserted into a
chamfered square hole tilted off the base axes, displaced laterally by 8 to
10 mm in an unknown direction, friction 0.6; success (fixed in the
environment before any tuning) is the peg's end 2.5 cm deep within the 3 s
episode with the peak filtered contact force at most 25 N.

Demonstrations, made as the slide's: six demonstrations of the insertion into
the 20 degree hole, each into a hole displaced by 9 mm (the middle of the
misalignment range) in its own direction (evenly spaced around the axis, the
first one drawn from the seed) and at its own pace (the insertion's duration
scaled by up to +-1 %). They spread across the hole axis, where the hole's
position is unknown, and agree along it, so their variability stiffness
(:func:`~evaluation.experiments.contact.runner.variability_stiffness`, the
slide's ``k_min`` and ``k_max``, and ``sigma_0`` = 1 mm, the hole's clearance:
motions that differ by less agree) is compliant laterally and stiff
axially, aligned with the hole: learned, not put in by hand. Six jackknife
demonstrations, as for the slide.

Settings: ``demonstrated`` (the 20 degree hole), ``new angle`` (a 40 degree
hole, the demonstrated goal rotated with the hole axis), ``goal switch`` (the
40 degree hole, the goal switched to the rotated one at 0.5 s), each at
misalignments drawn from the seed; the references as for the slide, with the
task-aligned ``R diag(300, 300, 2000) R^T`` rotated with the actual hole.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.experiments.contact.trials import ContactTask, by_setting, tuning_trial
from evaluation.parallel import Trial
from spd_envs import Demonstration

__all__ = ["peg_demonstrations", "peg_misalignments", "run_peg", "peg_conditions"]

DEMO_TILT = math.radians(20.0)
NEW_TILTS = (math.radians(40.0),)
DEMO_RADIUS = 0.009
N_MOTIONS = 6
PACE_JITTER = 0.01
ALIGNED = (300.0, 300.0, 2000.0)
#: sigma_0 of the variability stiffness (m): the hole's clearance, the spread within
#: which demonstrations agree.
AGREEMENT = 0.001
#: The peg's per-axis grid: the slide's {300, 800, 2000}^3 (27 candidates).
AXIS_GRID = (300.0, 800.0, 2000.0)
#: Misalignments per setting and seed (default, ``quick``), and for the grid searches.
N_MISALIGNMENTS, N_QUICK, N_TUNE = 4, 1, 2
MEASURES = ("success", "max_depth", "time_to_insert", "peak_force", "mean_force",
            "lateral_error", "energy_injected", "torque_saturated_steps", "fault")


def _env() -> Any:
    from spd_envs.robot.peg_in_hole import PandaPegInHoleEnv

    return PandaPegInHoleEnv()


def peg_demonstrations(seed: int, times: np.ndarray) -> list[Demonstration]:
    """Six jackknife stiffness demonstrations of the 20 degree insertion (see the module)."""
    from evaluation.experiments.contact.runner import K_MAX, K_MIN, variability_stiffness
    from spd_envs.robot.peg_in_hole import HOLE_ENTRANCE, hole_frame, insertion_path

    rng = np.random.default_rng(seed)
    u, v, a = hole_frame(DEMO_TILT).T
    first = rng.uniform(0.0, 2.0 * math.pi)
    paces = 1.0 + rng.uniform(-PACE_JITTER, PACE_JITTER, N_MOTIONS)
    directions = first + 2.0 * math.pi * np.arange(N_MOTIONS) / N_MOTIONS
    motions = np.array([
        insertion_path(times, np.array(HOLE_ENTRANCE)
                       + DEMO_RADIUS * (math.cos(phi) * u + math.sin(phi) * v), a, pace)[0]
        for phi, pace in zip(directions, paces)
    ])
    demos = []
    for k in range(N_MOTIONS):
        subset = [j for j in range(N_MOTIONS) if j != k]
        demos.append(Demonstration(
            t=times, X=variability_stiffness(motions[subset], K_MIN, K_MAX, AGREEMENT),
            positions=motions[subset].mean(axis=0),
            meta={"task": "peg in hole", "left_out": k},
        ))
    return demos


def peg_misalignments(seed: int, n: int, stream: int = 0) -> list[tuple[float, float]]:
    """``n`` lateral offsets (m) drawn as the environment draws them (uniform over the
    8-10 mm annulus), from ``seed`` and ``stream`` (0: evaluation, 1: grid search)."""
    from spd_envs.robot.peg_in_hole import PandaPegInHoleEnv

    low, high = PandaPegInHoleEnv.DEFAULT_MISALIGNMENT
    rng = np.random.default_rng([seed, 22, stream])
    radius = np.sqrt(rng.uniform(low**2, high**2, n))
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    return [(float(r * math.cos(p)), float(r * math.sin(p))) for r, p in zip(radius, phi)]


def peg_conditions(seed: int, quick: bool) -> list[tuple[str, float, tuple[float, float]]]:
    """``(setting, tilt, misalignment)`` of one seed's evaluation (``quick``: one
    misalignment, no goal switch)."""
    offsets = peg_misalignments(seed, N_QUICK if quick else N_MISALIGNMENTS)
    out = [("demonstrated", DEMO_TILT, o) for o in offsets]
    out += [("new angle", t, o) for t in NEW_TILTS for o in offsets]
    if not quick:
        out += [("goal switch", NEW_TILTS[-1], o) for o in offsets]
    return out


def rotation(tilt: float) -> np.ndarray:
    """The rotation taking the demonstrated hole's frame onto the hole at ``tilt``."""
    from spd_envs.robot.peg_in_hole import hole_frame

    return hole_frame(tilt) @ hole_frame(DEMO_TILT).T


def aligned(tilt: float) -> np.ndarray:
    """The task-aligned stiffness, compliant across the hole at ``tilt``, stiff along it."""
    from spd_envs.robot.peg_in_hole import hole_frame

    frame = hole_frame(tilt)
    return frame @ np.diag(ALIGNED) @ frame.T


def run_peg(env: Any, profile: np.ndarray, tilt: float, misalignment: Sequence[float],
            trace: bool = False) -> dict[str, Any]:
    """One insertion of a stiffness profile ``(T, 3, 3)``
    (:func:`~evaluation.experiments.contact.runner.run_episode`)."""
    from evaluation.experiments.contact.runner import run_episode

    return run_episode(env, profile, {"tilt": tilt, "misalignment": tuple(misalignment)},
                       MEASURES, "contact_force", trace)


def _misalignment_columns(misalignment: tuple[float, float]) -> dict[str, float]:
    return {"misalignment_mm": round(1000 * math.hypot(*misalignment), 3),
            "direction_deg": round(math.degrees(math.atan2(misalignment[1],
                                                           misalignment[0])), 1)}


def _traced(misalignment: tuple[float, float],
            conditions: Sequence[tuple[str, float, tuple[float, float]]]) -> bool:
    return misalignment == conditions[0][2]


def _rank(score: dict[str, float]) -> tuple[float, ...]:
    """Highest success rate, then depth reached (up to the target), then lowest peak force."""
    return score["success_rate"], min(score["max_depth"], 0.025), -score["peak_force"]


#: The peg in hole, for the trials of :mod:`~evaluation.experiments.contact.trials`.
PEG = ContactTask(
    name="peg", make_env=_env, demonstrations=peg_demonstrations, demo_angle=DEMO_TILT,
    rotation=rotation, aligned=aligned, run=run_peg, angle_column="tilt_deg",
    force_column="contact_force", condition_columns=_misalignment_columns, traced=_traced,
    tuning_measures=("max_depth", "peak_force"), rank=_rank, label={"task": "peg"},
)


def tuning_trials(constant_grid: Sequence[float], axis_grid: Sequence[float],
                  quick: bool) -> tuple[list[np.ndarray], list[np.ndarray], list[Trial]]:
    """The candidates of the two grid searches and their trials."""
    misalignments = peg_misalignments(0, 1 if quick else N_TUNE, stream=1)
    constants = [k * np.eye(3) for k in constant_grid]
    diagonals = [np.diag(v) for v in itertools.product(axis_grid, repeat=3)]
    trials = [Trial(f"contact/peg/tune/{i}", 0, tuning_trial,
                    {"task": PEG, "stiffness": k, "conditions": misalignments})
              for i, k in enumerate(constants + diagonals)]
    return constants, diagonals, trials


def summary(episodes: pd.DataFrame, order: list[str]) -> pd.DataFrame:
    """Per method: success per setting and the continuous measures."""
    if episodes.empty:
        return episodes
    grouped = episodes.groupby(["method", "setting"], sort=False)
    table = grouped.agg(
        success=("success", "mean"),
        depth_mm=("max_depth", lambda x: 1000 * x.mean()),
        time_to_insert=("time_to_insert", "mean"),
        peak_force=("peak_force", "max"),
        mean_force=("mean_force", "mean"),
        energy_mJ=("energy_injected", lambda x: 1000 * x.mean()),
        refused=("refused", "sum"),
        goal_used=("goal_used", "all"),
    ).reset_index()
    return by_setting(table, ["depth_mm", "time_to_insert", "peak_force", "mean_force",
                              "energy_mJ"], ["depth_mm", "peak_force"], order)


def stiffness_of(name: str, best_constant: np.ndarray, best_diagonal: np.ndarray
                 ) -> np.ndarray | None:
    """The references' stiffness (None: the task-aligned one, rotated per hole)."""
    from evaluation.experiments.contact.runner import SOFT, STIFF

    return {"constant stiff": STIFF * np.eye(3), "constant soft": SOFT * np.eye(3),
            "best constant": best_constant, "best diagonal": best_diagonal,
            "task-aligned": None}[name]

"""The ``manipulability`` experiment: learning and tracking the Panda's 3x3 ellipsoids.

On the Panda-LASA benchmark (:mod:`evaluation.datasets.panda_lasa`), four parts:

``curvature``
    per shape, the benchmark's :func:`~evaluation.datasets.panda_lasa.curvature`
    beside the same statistics on R-LASA (exactly zero there).
``learning``
    every method, per shape: the training fit (learned from the 7
    demonstrations, reproduced from each one's start, and goal where the method
    takes one, scored against it) and leave-one-out (learned from 6, the 7th's
    start and goal given, scored against the 7th). Each reproduction is scored
    by RiemannianFlow's monotone pairing (:func:`evaluation.experiments.rlasa.
    protocols.monotone_pairing` as in R-LASA's protocol, on the tangent coordinates at the
    demonstration's own goal, standardized over the shape) with the mean
    Log-Euclidean and affine-invariant errors of the pairs, and sample by sample
    on the time grid (mean affine-invariant error, and at the last sample). The
    methods learn on
    ``samples`` samples of each demonstration (100 evenly spaced of the 1,000
    by default), the same grid for every method.
``tuning``
    the gain :math:`K_m` of each ellipsoid controller chosen from the same grid
    (:data:`GAIN_GRID`) by the same rule, on a tracking case kept apart from the
    evaluation (:data:`TUNING_PAIR` on :data:`TUNING_SHAPES`): the smallest mean
    distance to the demonstrated ellipsoids among the gains that keep the tip on
    its path (:data:`TIP_RMSE_LIMIT_MM`).
``tracking``
    the Panda tracks a demonstrated profile with its redundancy while its tip
    follows that demonstration's path, from the path's first point with another
    demonstration's rest posture (a different posture at the same point), for each
    pair of :data:`TRACKING_PAIRS`; kinematic control at the sample period, joint
    limits clamped: the geometric law in the null space of the path (the
    published projected form and the task-priority form), the Euclidean law,
    and the nullspace posture alone, each ellipsoid law at its tuned gain. Beside
    them the main task (no path) from an affine-invariant distance of 2.0 on the
    Panda, and the published planar 4-link example (:math:`K_m` = 3, dt = 0.01,
    64 steps).
``end-to-end``
    the profile each method learned without the tracked demonstration, reproduced
    from its start and goal on the full 1,000-sample grid, tracked as above
    (:data:`END_TO_END_CONTROLLER` at its tuned gain), for each pair of
    :data:`TRACKING_PAIRS`: how close the arm's ellipsoids come to the held-out
    demonstration's.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.datasets import panda_lasa as data
from evaluation.experiments.manipulability.cli import (
    DEFAULT_SAMPLES,
    QUICK_SAMPLES,
    add_arguments,
    default_methods,
    options,
)
from evaluation.experiments.rlasa.protocols import (
    held_out_splits,
    monotone_pairing,
    pairing_scale,
)
from evaluation.experiments.rlasa.runner import _label, _non_spd, rollout
from evaluation.harness import check_methods, make_policy
from evaluation.parallel import Trial, run_trials
from evaluation.registry import ExperimentResult
from evaluation.settings import Settings
from methods import registry
from spd_envs import Demonstration, manifold
from spd_envs._validation import positive_int
from spd_envs.robot import manipulability as mm

__all__ = [
    "CONTROLLERS",
    "DEFAULT_SHAPES",
    "END_TO_END_CONTROLLER",
    "GAIN_GRID",
    "MAIN_GAIN_GRID",
    "QUICK_SHAPES",
    "QUICK_TRACKING_PAIRS",
    "TIP_RMSE_LIMIT_MM",
    "TRACKING_PAIRS",
    "TUNING_PAIR",
    "TUNING_SHAPES",
    "add_arguments",
    "default_methods",
    "manipulability",
    "options",
    "planar_example",
    "track_profile",
]

#: Shapes of the default run: all 30.
DEFAULT_SHAPES: tuple[str, ...] = data.SHAPES
#: Shapes of ``quick=True``.
QUICK_SHAPES: tuple[str, ...] = ("Sshape",)
#: (demonstration tracked, and held out end to end; demonstration whose rest posture
#: the arm starts in) of the tracking and end-to-end parts.
TRACKING_PAIRS: tuple[tuple[int, int], ...] = ((5, 1), (1, 5), (3, 0))
QUICK_TRACKING_PAIRS: tuple[tuple[int, int], ...] = ((5, 1),)
#: The gains K_m (1/s) tried for every ellipsoid controller, and where: a pair no
#: evaluation uses, on every sixth shape.
GAIN_GRID: tuple[float, ...] = (10.0, 25.0, 50.0, 100.0, 200.0)
TUNING_PAIR: tuple[int, int] = (6, 2)
TUNING_SHAPES: tuple[str, ...] = data.SHAPES[::6]
#: The tip task comes first: a gain is eligible if the tip's RMS path error stays within
#: this (mm, mean over the tuning runs, at the 3 ms sample period; in proportion to the
#: control period when fewer steps are run); the eligible gain nearest the demonstrated
#: ellipsoids (mean distance) is chosen, the one with the smallest tip error if none is.
TIP_RMSE_LIMIT_MM = 1.0
#: Gains and damping of the tracking controllers (1/s; lambda in m^2/rad and m/rad);
#: ``gain`` (K_m) is the tuned one's default.
GAINS = {"gain": 50.0, "position_gain": 8.0, "damping": 0.03, "position_damping": 1e-3}
#: The controllers of the tracking table: name -> ManipulabilityController keywords.
CONTROLLERS: dict[str, dict[str, Any]] = {
    "geometric, projected (published)": {"mode": "secondary", "error": "geometric",
                                         "nullspace": "projected"},
    "geometric, task-priority": {"mode": "secondary", "error": "geometric",
                                 "nullspace": "task-priority"},
    "Euclidean, projected": {"mode": "secondary", "error": "euclidean",
                             "nullspace": "projected"},
    "Euclidean, task-priority": {"mode": "secondary", "error": "euclidean",
                                 "nullspace": "task-priority"},
    "posture only": {"mode": "posture"},
}
#: The controller that tracks the learned profiles.
END_TO_END_CONTROLLER = "geometric, task-priority"
#: Main task on the Panda: a configuration whose ellipsoid is 2.0 from home's, and the
#: gains K_m (1/s) both laws run at (3 is the published examples').
Q_MAIN_TASK = (-0.641, -0.050, 0.165, -1.031, 0.882, 1.672, 0.058)
MAIN_GAIN_GRID: tuple[float, ...] = (1.0, 3.0, 10.0, 30.0)


# --------------------------------------------------------------------------- data


def _subsample(demo: Demonstration, samples: int) -> Demonstration:
    idx = np.unique(np.linspace(0, demo.n_samples - 1, samples).round().astype(int))
    return Demonstration(t=demo.t[idx], X=demo.X[idx], positions=demo.positions[idx],
                         meta=dict(demo.meta))


def _tangent(X: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Mandel coordinates of :math:`\\mathrm{Log}_G X` at the demonstration's goal."""
    return manifold.vec(manifold.log_map(base=goal, point=X))


# --------------------------------------------------------------------------- tracking


def _arm():
    return data.arm()[0]


def start_configuration(demo: Demonstration, posture_of: Demonstration) -> np.ndarray:
    """The arm at ``demo``'s first tip position, resting towards ``posture_of``'s posture."""
    _, kinematics = data.arm()
    return data.inverse_kinematics(demo.meta["path"][:1], posture_of.meta["rest_posture"][None],
                                   kinematics)[0]


def start_configurations(
    shapes: Sequence[str], pairs: Sequence[tuple[int, int]]
) -> dict[tuple[str, int, int], np.ndarray]:
    """:func:`start_configuration` of every shape and (tracked, posture) pair, in one batch.

    The batched inverse kinematics, evaluated once here rather than in every trial
    (each shape's tracking and end-to-end trials share these starts).
    """
    panda, kinematics = data.arm()
    rest = data.rest_postures(panda.q_home)
    keys = [(shape, k, j) for shape in shapes for k, j in pairs]
    if not keys:
        return {}
    first = {shape: data.paths(shape)[:, 0] for shape in shapes}
    points = np.stack([first[shape][k] for shape, k, _ in keys])
    q = data.inverse_kinematics(points, np.stack([rest[j] for _, _, j in keys]), kinematics)
    return dict(zip(keys, q))


def track_profile(
    arm: Any, demo: Demonstration, start: np.ndarray, desired: np.ndarray,
    controller: str, *, lower: np.ndarray, upper: np.ndarray, steps: int | None = None,
    gain: float | None = None,
) -> dict[str, Any]:
    """Track ``desired`` (n, 3, 3) while the tip follows ``demo``'s path from ``start``.

    Kinematic control at the demonstration's sample period (``steps`` samples of
    the profile evenly spaced, all by default), the controller of
    :data:`CONTROLLERS` named ``controller`` with :data:`GAINS` (``gain``, if given,
    in place of its :math:`K_m`); the posture-only baseline rests at ``start``.

    Returns
    -------
    dict
        ``distance`` to the demonstration's ellipsoids (affine-invariant, per step),
        its ``mean``/``final``, the distance to ``desired`` likewise, the tip error
        (``path_rmse``/``path_max``, m) and the run's ``wall_s``.
    """
    n = demo.n_samples
    idx = np.arange(n) if steps is None else np.unique(
        np.linspace(0, n - 1, steps).round().astype(int))
    dt = float(demo.t[idx[1]] - demo.t[idx[0]])
    path = demo.meta["path"][idx]
    velocity = np.gradient(path, dt, axis=0)
    gains = dict(GAINS) if gain is None else {**GAINS, "gain": float(gain)}
    ctrl = mm.ManipulabilityController(**CONTROLLERS[controller], **gains,
                                       rest_posture=start, lower=lower, upper=upper)
    tic = time.perf_counter()
    run = mm.track(arm.tip_kinematics, start, ctrl, n_steps=idx.size, dt=dt,
                   desired=desired[idx], target=path, target_velocity=velocity)
    wall = time.perf_counter() - tic
    to_demo = manifold.affine_invariant(demo.X[idx], run.manipulability)
    return {
        "t": run.t, "distance": to_demo, "manipulability": run.manipulability,
        "position": run.position, "mean_distance": float(to_demo.mean()),
        "final_distance": float(to_demo[-1]),
        "mean_distance_to_desired": float(run.distance.mean()),
        "final_distance_to_desired": float(run.distance[-1]),
        "initial_distance": float(to_demo[0]),
        "path_rmse": float(np.sqrt(np.mean(run.position_error**2))),
        "path_max": float(run.position_error.max()), "wall_s": wall, "steps": int(idx.size),
        "gain": ctrl.gain if ctrl.mode != "posture" else np.nan,
    }


def planar_example(n_steps: int = 64) -> pd.DataFrame:
    """The published planar main-task example: 4 links of 4, K_m = 3, dt = 0.01.

    ``ManipulabilityTrackingMainTask.m`` (task 1) of Jaquier et al.'s code, with
    their undamped pseudo-inverse: the distance per step.
    """
    from spd_envs.robot.planar import PlanarArm

    arm = PlanarArm((4.0, 4.0, 4.0, 4.0))
    desired = mm.manipulability(
        arm.geometric_jacobian([np.pi / 16, np.pi / 4, np.pi / 8, -np.pi / 8]), task="planar")
    ctrl = mm.ManipulabilityController(mode="main", gain=3.0, damping=0.0, task="planar")
    run = mm.track(arm.kinematics, [np.pi / 2, -np.pi / 6, -np.pi / 2, -np.pi / 2], ctrl,
                   n_steps=n_steps, dt=0.01, desired=desired)
    return pd.DataFrame({"case": "planar 4-link, main task", "t": run.t,
                         "distance": run.distance})


def _panda_main_task(arm: Any, n_steps: int) -> pd.DataFrame:
    """Both laws as the main task on the Panda, at every gain of :data:`MAIN_GAIN_GRID`."""
    desired = mm.manipulability(arm.jacobian(np.asarray(Q_MAIN_TASK)))
    frames = []
    for error in ("geometric", "euclidean"):
        for gain in MAIN_GAIN_GRID:
            ctrl = mm.ManipulabilityController(mode="main", error=error, gain=gain,
                                               damping=1e-3, lower=arm.q_min, upper=arm.q_max)
            run = mm.track(arm.tip_kinematics, arm.q_home, ctrl, n_steps=n_steps, dt=1e-3,
                           desired=desired)
            frames.append(pd.DataFrame({"case": f"Panda main task, {error}, K_m = {gain:g}",
                                        "t": run.t, "distance": run.distance}))
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------- one trial


def _score(demo: Demonstration, out: dict, center: np.ndarray, scale: np.ndarray) -> dict:
    goal = demo.X[-1]
    bad = max(_non_spd(out["paired"]), _non_spd(out["grid"]))
    if bad:
        return {"non_spd_samples": bad, "paired_log_euclidean": np.nan,
                "paired_affine_invariant": np.nan, "aligned_affine_invariant": np.nan,
                "final_affine_invariant": np.nan}
    paired = out["paired"]
    pairs = monotone_pairing((_tangent(paired, goal) - center) / scale,
                             (_tangent(demo.X, goal) - center) / scale)
    aligned = manifold.affine_invariant(demo.X, out["grid"])
    return {"non_spd_samples": 0,
            "paired_log_euclidean": float(manifold.log_euclidean(demo.X, paired[pairs]).mean()),
            "paired_affine_invariant": float(manifold.affine_invariant(
                demo.X, paired[pairs]).mean()),
            "aligned_affine_invariant": float(aligned.mean()),
            "final_affine_invariant": float(aligned[-1])}


def _trial(
    ss: np.random.SeedSequence, *, shape: str, method: str, samples: int,
    folds: Sequence[int], settings: Settings, seed: int, track_steps: int | None,
    end_to_end: Sequence[tuple[int, int, np.ndarray]], gain: float | None = None,
) -> dict[str, pd.DataFrame]:
    """One method on one shape: the training fit, the held-out ``folds``, end to end.

    ``end_to_end`` lists (held-out demonstration, posture demonstration, start
    configuration) of the tracked cases (empty: none), tracked with ``gain``.
    """
    full = data.load(shape)
    demos = [_subsample(d, samples) for d in full]
    tangents = np.concatenate([_tangent(d.X, d.X[-1]) for d in demos])
    center, scale = pairing_scale(tangents)
    random_state = int(ss.generate_state(1, dtype=np.uint32)[0])
    base = {"shape": shape, "method": method, "label": _label(method), "seed": seed}
    rows: list[dict] = []
    policy = make_policy(method, settings, random_state)
    tic = time.perf_counter()
    policy.fit(demos)
    train_s = time.perf_counter() - tic
    for k, demo in enumerate(demos):
        rows.append({**base, "protocol": "training fit", "demo": k, "train_s": train_s,
                     **_score(demo, rollout(policy, demo, goal=True), center, scale)})
    track_rows, series = [], []
    for train, k in held_out_splits(len(demos)):
        if k not in folds:
            continue
        policy = make_policy(method, settings, random_state)
        tic = time.perf_counter()
        policy.fit([demos[j] for j in train])
        fit_s = time.perf_counter() - tic
        rows.append({**base, "protocol": "held out", "demo": k, "train_s": fit_s,
                     **_score(demos[k], rollout(policy, demos[k], goal=True), center, scale)})
        cases = [(j, q0) for tracked, j, q0 in end_to_end if tracked == k]
        if not cases:
            continue
        arm = _arm()
        learned = np.asarray(rollout(policy, full[k], goal=True)["grid"])
        for j, q0 in cases:
            case = {**base, "controller": END_TO_END_CONTROLLER, "demo": k, "start_demo": j}
            if _non_spd(learned):
                track_rows.append({**case, "non_spd_samples": _non_spd(learned)})
                continue
            out = track_profile(arm, full[k], q0, learned, END_TO_END_CONTROLLER,
                                lower=arm.q_min, upper=arm.q_max, steps=track_steps, gain=gain)
            track_rows.append({**case, "gain": out["gain"],
                               "profile_mean_distance": float(manifold.affine_invariant(
                                   full[k].X, learned).mean()),
                               **{key: out[key] for key in (
                                   "mean_distance", "final_distance", "initial_distance",
                                   "path_rmse", "path_max", "wall_s", "steps")}})
            series.append(pd.DataFrame({"shape": shape, "source": method, "demo": k,
                                        "start_demo": j, "t": out["t"],
                                        "distance": out["distance"]}))
    return {"rows": pd.DataFrame(rows), "end_to_end": pd.DataFrame(track_rows),
            "series": pd.concat(series, ignore_index=True) if series else pd.DataFrame()}


def _ellipsoid_frame(shape: str, source: str, t: np.ndarray, x: np.ndarray,
                     M: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame({
        "shape": shape, "source": source, "t": t, **{f"x{i}": x[:, i] for i in range(3)},
        **{f"M{i}{j}": M[:, i, j] for i in range(3) for j in range(i, 3)},
    })


def _tuning_trial(ss: np.random.SeedSequence, *, shapes: Sequence[str], controller: str,
                  gain: float, starts: dict, track_steps: int | None) -> pd.DataFrame:
    """One controller at one gain of :data:`GAIN_GRID` on the tuning case of each shape."""
    k, j = TUNING_PAIR
    return pd.concat([_tracking_trial(ss, shape=shape, controller=controller,
                                      cases=[(k, j, starts[shape, k, j])], gain=gain,
                                      track_steps=track_steps, ellipsoids=False)["rows"]
                      for shape in shapes], ignore_index=True)


def _tracking_trial(ss: np.random.SeedSequence, *, shape: str, controller: str,
                    cases: Sequence[tuple[int, int, np.ndarray]], gain: float | None,
                    track_steps: int | None, ellipsoids: bool = True,
                    ) -> dict[str, pd.DataFrame]:
    """One controller on one shape, for each (tracked demo, posture demo, start) case.

    The ellipsoids along the path are kept for the first case (``ellipsoids``).
    """
    arm = _arm()
    full = data.load(shape)
    rows, series, frames = [], [], []
    for i, (k, j, q0) in enumerate(cases):
        demo = full[k]
        out = track_profile(arm, demo, q0, demo.X, controller, lower=arm.q_min,
                            upper=arm.q_max, steps=track_steps, gain=gain)
        rows.append({"shape": shape, "controller": controller, "demo": k, "start_demo": j,
                     **{key: out[key] for key in (
                         "gain", "initial_distance", "mean_distance", "final_distance",
                         "path_rmse", "path_max", "wall_s", "steps")}})
        series.append(pd.DataFrame({"shape": shape, "source": controller, "demo": k,
                                    "start_demo": j, "t": out["t"],
                                    "distance": out["distance"]}))
        if ellipsoids and i == 0:
            frames.append(_ellipsoid_frame(shape, controller, out["t"], out["position"],
                                           out["manipulability"]))
            if controller == next(iter(CONTROLLERS)):
                idx = np.unique(np.linspace(0, demo.n_samples - 1,
                                            out["steps"]).round().astype(int))
                frames.append(_ellipsoid_frame(shape, "demonstration", demo.t[idx],
                                               demo.positions[idx], demo.X[idx]))
    return {"rows": pd.DataFrame(rows), "series": pd.concat(series, ignore_index=True),
            "ellipsoids": pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()}


# --------------------------------------------------------------------------- summaries


def _learning_table(rows: pd.DataFrame, methods: list[str]) -> pd.DataFrame:
    out = []
    for m in methods:
        group = rows[rows["method"] == m]
        row: dict[str, Any] = {"method": m, "label": _label(m)}
        for protocol, key in (("held out", "held_out"), ("training fit", "fit")):
            sel = group[group["protocol"] == protocol]
            per_shape = sel.groupby("shape")
            for col in ("paired_log_euclidean", "paired_affine_invariant",
                        "aligned_affine_invariant", "final_affine_invariant"):
                # skipna=False: a shape with a rollout that left the cone has no score
                row[f"{key}_{col}"] = float(per_shape[col].agg(
                    lambda x: x.mean(skipna=False)).mean(skipna=False)) if len(sel) else np.nan
        row["non_spd_rollouts"] = int((group["non_spd_samples"] > 0).sum())
        row["train_s_median"] = float(group["train_s"].median())
        out.append(row)
    table = pd.DataFrame(out)
    return table.sort_values("held_out_paired_affine_invariant", kind="stable",
                             ignore_index=True)


def _per_shape(rows: pd.DataFrame, methods: list[str], shapes: list[str]) -> pd.DataFrame:
    held = rows[rows["protocol"] == "held out"]
    mean = held.groupby(["shape", "method"])["paired_affine_invariant"].mean().unstack("method")
    table = pd.DataFrame({"shape": shapes})
    for m in methods:
        table[m] = mean[m].reindex(shapes).to_numpy() if m in mean else np.nan
    best = table[methods].idxmin(axis=1, skipna=True)
    table["best"] = best
    if "spd-dmp" in methods:
        for other in ("log-euclidean-dmp", "cholesky-dmp", "euclidean-dmp"):
            if other in methods:
                table[f"spd-dmp_vs_{other}_pct"] = 100.0 * (table["spd-dmp"] / table[other] - 1)
    return table


def _spread(values: pd.Series) -> float:
    """Standard deviation over runs (0 for a single run)."""
    return float(values.std(ddof=1)) if len(values) > 1 else 0.0


def _tracking_summary(rows: pd.DataFrame) -> pd.DataFrame:
    out = []
    for name in CONTROLLERS:
        g = rows[rows["controller"] == name]
        if not len(g):
            continue
        out.append({"controller": name, "gain": float(g["gain"].iloc[0]),
                    "n_shapes": int(g["shape"].nunique()), "n_runs": len(g),
                    "initial_distance": float(g["initial_distance"].mean()),
                    "mean_distance": float(g["mean_distance"].mean()),
                    "mean_distance_sd": _spread(g["mean_distance"]),
                    "final_distance": float(g["final_distance"].mean()),
                    "final_distance_sd": _spread(g["final_distance"]),
                    "path_rmse_mm": 1e3 * float(g["path_rmse"].mean()),
                    "path_max_mm": 1e3 * float(g["path_max"].max()),
                    "wall_s_per_step_median": float((g["wall_s"] / g["steps"]).median())})
    return pd.DataFrame(out)


def _tuning_summary(rows: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, float]]:
    """Mean over the tuning runs per controller and gain, and each controller's best gain."""
    limit = TIP_RMSE_LIMIT_MM * data.N_SAMPLES / float(rows["steps"].min())
    table = (rows.groupby(["controller", "gain"], sort=False)
             .agg(n_runs=("mean_distance", "size"), mean_distance=("mean_distance", "mean"),
                  final_distance=("final_distance", "mean"), path_rmse=("path_rmse", "mean"))
             .reset_index())
    table["path_rmse_mm"] = 1e3 * table.pop("path_rmse")
    best = {}
    for name, g in table.groupby("controller", sort=False):
        eligible = g[g["path_rmse_mm"] <= limit]
        best[name] = float(eligible.loc[eligible["mean_distance"].idxmin(), "gain"]
                           if len(eligible) else g.loc[g["path_rmse_mm"].idxmin(), "gain"])
    table["chosen"] = [best[c] == g for c, g in zip(table["controller"], table["gain"])]
    table["tip_rmse_limit_mm"] = limit
    return table, best


def _end_to_end_summary(rows: pd.DataFrame, methods: list[str]) -> pd.DataFrame:
    out = []
    for m in methods:
        g = rows[rows["method"] == m] if len(rows) else rows
        if not len(g):
            continue
        ok = g["mean_distance"].notna() if "mean_distance" in g else pd.Series(False, g.index)
        out.append({"method": m, "label": _label(m), "n_shapes": int(g.loc[ok, "shape"].nunique()),
                    "n_runs": int(ok.sum()),
                    "profile_mean_distance": float(g.loc[ok, "profile_mean_distance"].mean()),
                    "tracked_mean_distance": float(g.loc[ok, "mean_distance"].mean()),
                    "tracked_mean_distance_sd": _spread(g.loc[ok, "mean_distance"]),
                    "tracked_final_distance": float(g.loc[ok, "final_distance"].mean()),
                    "path_rmse_mm": 1e3 * float(g.loc[ok, "path_rmse"].mean()),
                    "non_spd_profiles": int((~ok).sum())})
    table = pd.DataFrame(out)
    return table.sort_values("tracked_mean_distance", ignore_index=True) if len(table) else table


# --------------------------------------------------------------------------- the experiment


def manipulability(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    shapes: Sequence[str] | None = None,
    samples: int | None = None,
    seeds: Sequence[int] = (0,),
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    quick: bool = False,
    first_seed_only: bool = True,
) -> ExperimentResult:
    """Panda-LASA manipulability: curvature, learning, tracking, end to end (module docstring).

    Parameters
    ----------
    settings : Settings, optional
        The methods' hyper-parameters (defaults when empty).
    methods : sequence of str, optional
        Method specs; every registered method by default.
    shapes : sequence of str, optional
        Panda-LASA shapes (:data:`DEFAULT_SHAPES`; :data:`QUICK_SHAPES` with ``quick``);
        the curvature table covers all 30 (the run's shapes with ``quick``).
    samples : int, optional
        Samples per demonstration the methods learn on (100; 50 with ``quick``).
    seeds : sequence of int
        One learning trial per shape x method x seed (the data are fixed; a seed only
        reaches methods with random initializations); the first only when
        ``first_seed_only``.
    n_jobs, backend, scheduler, progress
        As :func:`evaluation.parallel.run_trials`.
    quick : bool
        One shape, 50 samples, one held-out fold, one tracking pair, tracking (and
        tuning, on that shape) on 300 of the 1,000 steps.

    Returns
    -------
    ExperimentResult
        ``tables``: ``manipulability_learning`` (one row per reproduction),
        ``manipulability_tuning``, ``manipulability_tracking``, ``manipulability_end_to_end``,
        ``manipulability_distance_per_time`` (per step), ``manipulability_ellipsoids``
        (the tracked ellipsoids along the path), ``manipulability_main_task``;
        ``summary``: ``manipulability_curvature``, ``manipulability_table`` (the
        README table), ``manipulability_per_shape``, ``manipulability_tuning_table``,
        ``manipulability_tracking_table``,
        ``manipulability_end_to_end_table``, ``manipulability_convergence``.
    """
    settings = settings or Settings.default()
    methods = check_methods(methods, default_methods())
    for spec in methods:
        registry.make(spec)
    if shapes is None:
        shapes = list(QUICK_SHAPES if quick else DEFAULT_SHAPES)
    elif list(shapes) == ["all"]:
        shapes = list(data.SHAPES)
    else:
        shapes = list(shapes)
        for s in shapes:
            data._check_shape(s)
        if len(set(shapes)) != len(shapes):
            raise ValueError(f"shapes must be distinct; found {shapes}")
    samples = positive_int(samples if samples is not None else
                           (QUICK_SAMPLES if quick else DEFAULT_SAMPLES), "samples", minimum=10,
                           maximum=data.N_SAMPLES)
    seeds = [int(s) for s in seeds][: 1 if first_seed_only else None]
    if not seeds:
        raise ValueError("seeds must hold at least one seed; found none")
    pairs = QUICK_TRACKING_PAIRS if quick else TRACKING_PAIRS
    folds = tuple(sorted({k for k, _ in pairs})) if quick else tuple(range(data.N_DEMOS))
    tuning_shapes = list(shapes if quick else TUNING_SHAPES)
    track_steps = 300 if quick else None
    tic = time.perf_counter()
    generate_s = data.prepare(sorted(set(shapes) | set(tuning_shapes)) if quick
                              else data.SHAPES)
    starts = start_configurations(shapes, pairs)
    starts.update(start_configurations(tuning_shapes, [TUNING_PAIR]))
    ellipsoid_laws = [c for c, kw in CONTROLLERS.items() if kw["mode"] != "posture"]
    tuning = [Trial(f"manipulability/tune/{c}/{g}", 0, _tuning_trial,
                    {"shapes": tuning_shapes, "controller": c, "gain": g,
                     "starts": starts, "track_steps": track_steps})
              for c in ellipsoid_laws for g in GAIN_GRID]
    tuning_rows = pd.concat(run_trials(tuning, n_jobs=n_jobs, backend=backend,
                                       scheduler=scheduler), ignore_index=True)
    tuning_table, tuned = _tuning_summary(tuning_rows)

    def cases(shape: str) -> list[tuple[int, int, np.ndarray]]:
        return [(k, j, starts[shape, k, j]) for k, j in pairs]

    learning_trials = [Trial(f"manipulability/{shape}/{m}", seed, _trial,
                             {"shape": shape, "method": m, "samples": samples, "folds": folds,
                              "settings": settings, "seed": seed, "track_steps": track_steps,
                              "end_to_end": cases(shape) if seed == seeds[0] else [],
                              "gain": tuned[END_TO_END_CONTROLLER]})
                       for shape in shapes for m in methods for seed in seeds]
    tracking_trials = [Trial(f"manipulability/track/{shape}/{c}", 0, _tracking_trial,
                             {"shape": shape, "controller": c, "cases": cases(shape),
                              "gain": tuned.get(c), "track_steps": track_steps})
                       for shape in shapes for c in CONTROLLERS]
    # the slowest trials (the EM fits of the mixture models) first, so that the
    # parallel jobs end together
    trials = learning_trials + tracking_trials
    order = sorted(range(len(trials)), key=lambda i: (
        not trials[i].kwargs.get("method", "").startswith(("gmr", "sds-rm")), i))
    done = run_trials([trials[i] for i in order], n_jobs=n_jobs, backend=backend,
                      scheduler=scheduler, progress=progress)
    results: list[Any] = [None] * len(trials)
    for i, result in zip(order, done):
        results[i] = result
    wall = time.perf_counter() - tic
    learning, tracking = results[:len(learning_trials)], results[len(learning_trials):]
    out = ExperimentResult("manipulability")
    out.tables["manipulability_tuning"] = tuning_rows
    out.summary["manipulability_tuning_table"] = tuning_table
    out.notes["manipulability_tuning_table"] = (
        f"K_m of each ellipsoid controller from the grid {list(GAIN_GRID)} (the same for "
        f"every law), chosen by the mean distance to the demonstrated ellipsoids among the "
        f"gains with a tip RMSE of at most {TIP_RMSE_LIMIT_MM:g} mm (the smallest tip error "
        f"if none): demonstration "
        f"{TUNING_PAIR[0]} tracked from demonstration {TUNING_PAIR[1]}'s posture (a pair the "
        f"evaluation does not use) on {len(tuning_shapes)} shape(s), mean over them")
    rows = pd.concat([r["rows"] for r in learning], ignore_index=True)
    e2e = pd.concat([r["end_to_end"] for r in learning if len(r["end_to_end"])],
                    ignore_index=True) if any(len(r["end_to_end"]) for r in learning) \
        else pd.DataFrame()
    track_rows = pd.concat([r["rows"] for r in tracking], ignore_index=True)
    out.tables["manipulability_learning"] = rows
    out.tables["manipulability_tracking"] = track_rows
    out.tables["manipulability_end_to_end"] = e2e
    out.tables["manipulability_distance_per_time"] = pd.concat(
        [r["series"] for r in tracking] + [r["series"] for r in learning if len(r["series"])],
        ignore_index=True)
    out.tables["manipulability_ellipsoids"] = pd.concat([r["ellipsoids"] for r in tracking
                                                         if len(r["ellipsoids"])],
                                                        ignore_index=True)
    arm = _arm()
    convergence = pd.concat([planar_example(), _panda_main_task(arm, 300 if quick else 3000)],
                            ignore_index=True)
    out.tables["manipulability_main_task"] = convergence
    curv = data.curvature_table(shapes if quick else data.SHAPES)
    out.summary["manipulability_curvature"] = curv
    out.notes["manipulability_curvature"] = (
        "distance_gap: mean |d_AI - d_LE| / d_AI from each sample to its demonstration's "
        "goal; commutator: mean ||X G - G X||_F / (||X||_F ||G||_F); rlasa_*: the same on "
        f"R-LASA (goal 100 I); benchmark generated in {generate_s:.1f} s (0 if cached)")
    out.summary["manipulability_table"] = _learning_table(rows, methods)
    out.notes["manipulability_table"] = (
        f"{len(shapes)} shape(s), {samples} samples per demonstration; held_out: learned "
        "from 6 demonstrations, reproduced from the 7th's start (and goal where the method "
        "takes one), all 7 folds" + (" (quick: fold 5 only)" if quick else "") +
        "; fit: learned from all 7; paired_*: RiemannianFlow's monotone pairing, mean "
        "Log-Euclidean / affine-invariant error of the pairs; aligned: sample by sample; "
        f"final: at the last sample; mean over shapes; {wall:.0f} s wall, n_jobs={n_jobs}")
    out.summary["manipulability_per_shape"] = _per_shape(rows, methods, shapes)
    out.notes["manipulability_per_shape"] = (
        "held-out paired affine-invariant error per shape; spd-dmp_vs_*_pct: SPD-DMP's error "
        "relative to the other DMP's, percent (negative: SPD-DMP better)")
    out.summary["manipulability_tracking_table"] = _tracking_summary(track_rows)
    described = ", ".join(f"{k} from {j}'s" for k, j in pairs)
    out.notes["manipulability_tracking_table"] = (
        f"the Panda tracks a demonstration's profile while its tip follows that "
        f"demonstration's path, starting at its first point in another demonstration's "
        f"posture (demonstrations {described} posture), on each shape; distances "
        "affine-invariant to the demonstrated ellipsoids, mean over the runs (shapes x "
        "pairs), *_sd their standard deviation; K_m tuned per controller "
        f"(manipulability_tuning_table), K_p = {GAINS['position_gain']} /s, lambda = "
        f"{GAINS['damping']} (J_m) and {GAINS['position_damping']} (tip); kinematic control "
        "at the 3 ms sample period, joint limits clamped")
    out.summary["manipulability_end_to_end_table"] = _end_to_end_summary(e2e, methods)
    out.notes["manipulability_end_to_end_table"] = (
        "each method's profile learned without the tracked demonstration (from its start "
        f"and goal, on 1000 samples), tracked by '{END_TO_END_CONTROLLER}' (K_m = "
        f"{tuned[END_TO_END_CONTROLLER]:g}, tuned) as in the tracking table, for the same "
        "pairs; profile_mean_distance: the learned profile's own distance to the "
        "demonstration; tracked_*: the arm's ellipsoids' distance to the demonstration's, "
        "mean and standard deviation over the runs")
    conv = []
    for case, g in convergence.groupby("case", sort=False):
        d = g["distance"].to_numpy()
        below = np.flatnonzero(d <= 0.01)
        at_1s = g["t"].to_numpy() >= 1.0
        conv.append({"case": case, "steps": len(d), "initial_distance": float(d[0]),
                     "distance_at_1s": float(d[at_1s][0]) if at_1s.any() else np.nan,
                     "final_distance": float(d[-1]),
                     "t_to_0.01_s": float(g["t"].iloc[below[0]]) if below.size else np.nan})
    out.summary["manipulability_convergence"] = pd.DataFrame(conv)
    out.notes["manipulability_convergence"] = (
        "main task alone: the published planar example (4 links of 4, K_m = 3, dt = 0.01, "
        "undamped pseudo-inverse) and the Panda from home to an ellipsoid 2.0 away, both "
        f"laws at each K_m of {list(MAIN_GAIN_GRID)} (1 kHz, lambda = 1e-3, joint limits "
        "clamped)")
    return out

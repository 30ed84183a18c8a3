"""The runner of ``spd-eval contact``: learned stiffness profiles in contact on the simulated Panda.

The surface slide of :class:`spd_envs.robot.surface_slide.PandaSurfaceSlideEnv`
(10 cm up a tilted surface whose height along its normal is unknown by +-1 cm,
pressing with about 10 N, friction 0.3), its success fixed in the environment
(filtered normal force in [3, 20] N for 95 % of the slide, tangential RMSE at
most 5 mm).

Demonstrations, as the field makes them from kinesthetic teaching (Calinon et
al., IROS 2010; the ``lasa`` experiment's variability stiffness): six
demonstrations of the motion at 45 degrees, each on a surface at another height
(evenly spaced over +-1 cm along the normal) and with its own pace (the slide's
duration scaled by up to +-1 %, drawn from the seed). Their spread becomes
stiffness, stiff where they agree and compliant where they vary,

.. math:: K_t = k_{min} I + (k_{max} - k_{min})\\, \\sigma_0^2 (\\Sigma_t + \\sigma_0^2 I)^{-1}

(``k_min = 300``, ``k_max = 2000`` N/m, ``sigma_0 = 2`` mm), as six jackknife
demonstrations (each from five of the six motions), so that every method
learns from several. The demonstrations vary along the normal (the unknown
height) and little along the path: the profile is soft along the normal and
stiff along the surface, the task-aligned stiffness, learned.

Every method learns the profile and runs it in the environment (its
``reproduce`` on the 25 Hz policy grid):

- ``demonstrated``: the 45 degree surface;
- ``new angle``: other surface angles, reached by a new goal, the
  demonstrated goal rotated with the surface (methods without a goal run the
  demonstrated profile, marked ``goal_used = False``);
- ``goal switch``: the new angle discovered at contact: the goal switches to the
  rotated one at 0.5 s, mid-task (methods that support it).

References in the same table: constant stiff (2000 I), constant soft (300 I),
the best constant isotropic stiffness and the best per-axis diagonal
stiffness, each grid searched on the demonstrated setting (as a VICES-style
per-axis controller would be tuned) and then used unchanged, and the
task-aligned stiffness ``R diag(2000, 2000, 300) R^T`` rotated with the actual
surface (an oracle). An action the environment refuses (not SPD, or an
eigenvalue outside [50, 3000] N/m) is counted; the last accepted stiffness is
held in its place.
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.harness import check_methods, make_policy
from evaluation.parallel import Trial, run_trials
from evaluation.registry import ExperimentResult
from evaluation.settings import Settings
from methods import registry as method_registry
from methods.base import GoalSwitchingNotSupported
from spd_envs import Demonstration

__all__ = [
    "DEFAULT_METHODS",
    "add_arguments",
    "contact",
    "default_methods",
    "options",
    "slide_demonstrations",
    "variability_stiffness",
]

DEMO_ANGLE = math.radians(45.0)
NEW_ANGLES = (math.radians(30.0), math.radians(60.0))
OFFSETS = (-0.01, 0.0, 0.01)
K_MIN, K_MAX, REG = 300.0, 2000.0, 0.002
N_MOTIONS = 6
PACE_JITTER = 0.01
SWITCH_TIME = 0.5
STIFF, SOFT = 2000.0, 300.0
CONSTANT_GRID = (200.0, 300.0, 500.0, 800.0, 1200.0, 2000.0, 3000.0)
AXIS_GRID = (300.0, 800.0, 2000.0)
QUICK_CONSTANT_GRID = (300.0, 2000.0)
QUICK_AXIS_GRID = (300.0, 2000.0)
REFERENCES = ("constant stiff", "constant soft", "best constant", "best diagonal",
              "task-aligned")


def default_methods(settings: Settings | None = None, quick: bool = False) -> list[str]:
    """Every registered method (GMR and SDS-RM with 3 states / components); with
    ``quick``, SPD-DMP and the Euclidean DMP."""
    if quick:
        return ["spd-dmp", "euclidean-dmp"]
    specs = []
    for name in method_registry.available():
        entry = method_registry.entry(name)
        specs.append(f"{name}-3" if entry.spec_param else name)
    return specs


#: The default methods when this module was imported.
DEFAULT_METHODS = default_methods()


def variability_stiffness(
    positions: np.ndarray, k_min: float = K_MIN, k_max: float = K_MAX, reg: float = REG
) -> np.ndarray:
    """Stiffness from the spread of demonstrated motions ``(N, T, d)``, shape ``(T, d, d)``.

    .. math:: K_t = k_{min} I + (k_{max} - k_{min})\\, \\sigma_0^2 (\\Sigma_t + \\sigma_0^2 I)^{-1}

    with :math:`\\Sigma_t` the motions' covariance at time ``t`` (Calinon et al.
    2010): eigenvalues in :math:`(k_{min}, k_{max}]`, ``k_max`` where the
    motions agree, towards ``k_min`` along the directions in which they spread
    much more than :math:`\\sigma_0` = ``reg`` (m).
    """
    centred = positions - positions.mean(axis=0)
    cov = np.einsum("nti,ntj->tij", centred, centred) / (positions.shape[0] - 1)
    eye = np.eye(positions.shape[-1])
    out = k_min * eye + (k_max - k_min) * reg**2 * np.linalg.inv(cov + reg**2 * eye)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def _policy_times(env: Any) -> np.ndarray:
    return env.policy_dt * np.arange(env.horizon)


def slide_demonstrations(seed: int, times: np.ndarray) -> list[Demonstration]:
    """Six jackknife stiffness demonstrations of the 45 degree slide (see the module)."""
    from spd_envs.robot import surface_slide as ss

    rng = np.random.default_rng(seed)
    frame = ss.surface_frame(DEMO_ANGLE)
    t_dir, n_dir = frame[:, 0], frame[:, 2]
    centre = np.array(ss.SURFACE_CENTRE)
    heights = np.linspace(-0.01, 0.01, N_MOTIONS)
    paces = rng.uniform(-PACE_JITTER, PACE_JITTER, N_MOTIONS)
    from spd_envs.robot._task_env import min_jerk

    motions = []
    for height, pace in zip(heights, paces):
        start = centre - 0.5 * ss.SLIDE_LENGTH * t_dir + height * n_dir
        above = start + 0.02 * n_dir
        s1, _ = min_jerk(times / ss.PRESS_END)
        duration = (ss.SLIDE_END - ss.SLIDE_START) * (1.0 + pace)
        s2, _ = min_jerk((times - ss.SLIDE_START) / duration)
        motions.append(above + s1[:, None] * (start - above)
                       + s2[:, None] * (ss.SLIDE_LENGTH * t_dir))
    motions = np.array(motions)
    demos = []
    for k in range(N_MOTIONS):
        subset = [j for j in range(N_MOTIONS) if j != k]
        demos.append(Demonstration(
            t=times, X=variability_stiffness(motions[subset]),
            positions=motions[subset].mean(axis=0),
            meta={"task": "surface slide", "left_out": k, "heights": heights[subset].tolist()},
        ))
    return demos


def _rotation(angle: float) -> np.ndarray:
    """The rotation taking the demonstrated surface onto one at ``angle``."""
    from spd_envs.robot.surface_slide import surface_frame

    return surface_frame(angle) @ surface_frame(DEMO_ANGLE).T


def _aligned(angle: float) -> np.ndarray:
    from spd_envs.robot.surface_slide import surface_frame

    frame = surface_frame(angle)
    return frame @ np.diag([STIFF, STIFF, SOFT]) @ frame.T


def _conditions(quick: bool) -> list[tuple[str, float, float]]:
    """``(setting, angle, offset)`` of the evaluation: the demonstrated 45 degrees and
    the new angles at every offset, the goal switch on the 60 degree surface
    (``quick``: the +1 cm offset, 60 degrees, no goal switch)."""
    offsets = (0.01,) if quick else OFFSETS
    angles = NEW_ANGLES[1:] if quick else NEW_ANGLES
    out = [("demonstrated", DEMO_ANGLE, o) for o in offsets]
    out += [("new angle", a, o) for a in angles for o in offsets]
    if not quick:
        out += [("goal switch", NEW_ANGLES[-1], o) for o in offsets]
    return out


def run_profile(env: Any, profile: np.ndarray, angle: float, offset: float,
                trace: bool = False) -> dict[str, Any]:
    """One episode of a stiffness profile ``(T, 3, 3)``: the task metrics, refusals, traces."""
    env.reset(seed=0, options={"angle": angle, "offset": offset})
    refused = 0
    held = None
    forces, stiffness, path = [], [], []
    info: dict[str, Any] = {}
    for k in range(env.horizon):
        action = profile[k]
        try:
            _, _, terminated, truncated, info = env.step(action)
            held = action
        except ValueError:
            refused += 1
            if held is None:
                return {"success": False, "refused": refused, "first_refused": True}
            _, _, terminated, truncated, info = env.step(held)
        if trace:
            forces.append(info["normal_force"])
            stiffness.append(env.stiffness)
            path.append(env.data.site_xpos[env.site].copy())
        if terminated or truncated:
            break
    out = {k: info[k] for k in ("success", "in_band_fraction", "tangential_rmse",
                                "mean_normal_force", "peak_normal_force", "energy_injected",
                                "torque_saturated_steps", "fault")}
    out["refused"] = refused
    if trace:
        out["trace"] = (np.array(forces), np.array(stiffness), np.array(path))
    return out


def _episode_rows(env: Any, policy_name: str, kind: str, profiles: dict, seed: int,
                  conditions: Sequence[tuple[str, float, float]]) -> tuple[list, list]:
    rows, traces = [], []
    for setting, angle, offset in conditions:
        entry = profiles.get((setting, round(angle, 6)))
        if entry is None:
            continue
        profile, goal_used = entry
        show = offset == 0.01 and setting != "goal switch"
        result = run_profile(env, profile, angle, offset, trace=show)
        trace = result.pop("trace", None)
        rows.append({"method": policy_name, "kind": kind, "seed": seed, "setting": setting,
                     "angle_deg": round(math.degrees(angle), 3), "offset_mm": 1000 * offset,
                     "goal_used": goal_used, **result})
        if trace is not None:
            forces, stiffness, path = trace
            for k, (f, s, p) in enumerate(zip(forces, stiffness, path)):
                traces.append({"method": policy_name, "seed": seed, "setting": setting,
                               "angle_deg": round(math.degrees(angle), 3), "k": k,
                               "t": (k + 1) * env.policy_dt, "normal_force": f,
                               **{f"K{i}{j}": s[i, j] for i in range(3) for j in range(3)},
                               "x": p[0], "y": p[1], "z": p[2]})
    return rows, traces


def _method_trial(seed_seq: Any, *, spec: str, seed: int, settings: Settings,
                  conditions: list) -> tuple[list, list, dict]:
    from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv

    env = PandaSurfaceSlideEnv()
    times = _policy_times(env)
    demos = slide_demonstrations(seed, times)
    random_state = int(seed_seq.generate_state(1)[0])
    tic = time.perf_counter()
    policy = make_policy(spec, settings, random_state=random_state).fit(demos)
    fit_s = time.perf_counter() - tic
    goal = np.mean([d.X[-1] for d in demos], axis=0)
    profiles: dict = {("demonstrated", round(DEMO_ANGLE, 6)): (policy.reproduce(times), True)}
    for setting, angle, _ in conditions:
        if setting == "demonstrated" or (setting, round(angle, 6)) in profiles:
            continue
        rot = _rotation(angle)
        new_goal = rot @ goal @ rot.T
        key = (setting, round(angle, 6))
        if setting == "goal switch":
            if type(policy).supports_goal_switching:
                profiles[key] = (policy.reproduce(times, goal_switch=(SWITCH_TIME, new_goal)),
                                 True)
            continue
        try:
            profiles[key] = (policy.reproduce(times, goal=new_goal), True)
        except GoalSwitchingNotSupported:
            profiles[key] = (profiles[("demonstrated", round(DEMO_ANGLE, 6))][0], False)
    rows, traces = _episode_rows(env, spec, "method", profiles, seed, conditions)
    env.close()
    return rows, traces, {"method": spec, "seed": seed, "fit_s": fit_s}


def _constant_trial(seed_seq: Any, *, name: str, stiffness: np.ndarray | None, seed: int,
                    conditions: list) -> tuple[list, list, dict]:
    from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv

    env = PandaSurfaceSlideEnv()
    profiles = {}
    for setting, angle, _ in conditions:
        k = _aligned(angle) if stiffness is None else stiffness
        profiles[(setting, round(angle, 6))] = (np.repeat(k[None], env.horizon, axis=0),
                                               stiffness is None)
    rows, traces = _episode_rows(env, name, "reference", profiles, seed, conditions)
    env.close()
    return rows, traces, {"method": name, "seed": seed, "fit_s": 0.0}


def _tuning_trial(seed_seq: Any, *, stiffness: np.ndarray, offsets: Sequence[float]) -> dict:
    from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv

    env = PandaSurfaceSlideEnv()
    profile = np.repeat(stiffness[None], env.horizon, axis=0)
    results = [run_profile(env, profile, DEMO_ANGLE, o) for o in offsets]
    env.close()
    return {
        "success_rate": float(np.mean([r["success"] for r in results])),
        "in_band_fraction": float(np.mean([r["in_band_fraction"] for r in results])),
        "tangential_rmse": float(np.mean([r["tangential_rmse"] for r in results])),
    }


def _for_seed(result: tuple[list, list, dict], seed: int) -> tuple[list, list, dict]:
    """A seed-independent trial's rows, traces and fit time, labelled with ``seed``."""
    rows, traces, fit = result
    return ([{**r, "seed": seed} for r in rows], [{**r, "seed": seed} for r in traces],
            {**fit, "seed": seed})


def _best(candidates: list[np.ndarray], scores: list[dict]) -> tuple[np.ndarray, dict]:
    """Highest success rate, then in-band fraction, then lowest tangential RMSE."""
    order = max(range(len(candidates)), key=lambda i: (
        scores[i]["success_rate"], scores[i]["in_band_fraction"], -scores[i]["tangential_rmse"]
    ))
    return candidates[order], scores[order]


def contact(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = (0,),
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    quick: bool = False,
    **ignored: Any,
) -> ExperimentResult:
    """Run the contact experiment (see the module docstring); tables and summary.

    ``quick``: SPD-DMP and the Euclidean DMP, the first seed, the +1 cm offset,
    the 60 degree surface, no goal switch, and the grid searches on
    {300, 2000} N/m (a smoke run).
    """
    try:
        import mujoco  # noqa: F401
    except ImportError:
        from evaluation.parallel import MissingExtraError
        from spd_envs._extras import install_hint

        raise MissingExtraError(f"spd-eval contact needs MuJoCo: {install_hint('robot')}") from None
    settings = Settings.default() if settings is None else settings
    default = default_methods(settings, quick=quick)
    specs = check_methods(methods, default)
    seeds = [int(s) for s in seeds][:1] if quick else [int(s) for s in seeds]
    conditions = _conditions(quick)
    tic = time.perf_counter()

    constant_grid = QUICK_CONSTANT_GRID if quick else CONSTANT_GRID
    axis_grid = QUICK_AXIS_GRID if quick else AXIS_GRID
    tune_offsets = (0.01,) if quick else (-0.01, 0.01)
    constants = [k * np.eye(3) for k in constant_grid]
    diagonals = [np.diag(v) for v in itertools.product(axis_grid, repeat=3)]
    tuning = [Trial(f"contact/tune/{i}", 0, _tuning_trial,
                    {"stiffness": k, "offsets": tune_offsets})
              for i, k in enumerate(constants + diagonals)]
    scores = run_trials(tuning, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                        progress=progress)
    best_constant, constant_score = _best(constants, scores[: len(constants)])
    best_diagonal, diagonal_score = _best(diagonals, scores[len(constants):])
    tuned_s = time.perf_counter() - tic

    references = {
        "constant stiff": STIFF * np.eye(3),
        "constant soft": SOFT * np.eye(3),
        "best constant": best_constant,
        "best diagonal": best_diagonal,
        "task-aligned": None,
    }
    trials = [Trial(f"contact/{spec}", s, _method_trial,
                    {"spec": spec, "seed": s, "settings": settings, "conditions": conditions})
              for spec in specs for s in seeds]
    # a reference's episodes do not depend on the seed (fixed stiffness, fixed
    # conditions): run once, reported under every seed
    trials += [Trial(f"contact/{name}", seeds[0], _constant_trial,
                     {"name": name, "stiffness": k, "seed": seeds[0], "conditions": conditions})
               for name, k in references.items()]
    results = run_trials(trials, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                         progress=progress)
    n_methods = len(specs) * len(seeds)
    results = results[:n_methods] + [_for_seed(res, s) for res in results[n_methods:]
                                     for s in seeds]
    rows = [r for res in results for r in res[0]]
    traces = [r for res in results for r in res[1]]
    fits = pd.DataFrame([res[2] for res in results])
    episodes = pd.DataFrame(rows)
    summary = _summary(episodes, list(specs) + list(references))
    tuning_table = pd.DataFrame([
        {"reference": "best constant", "stiffness_diag": np.diag(best_constant).tolist(),
         **constant_score},
        {"reference": "best diagonal", "stiffness_diag": np.diag(best_diagonal).tolist(),
         **diagonal_score},
    ])
    elapsed = time.perf_counter() - tic
    note = (
        f"surface slide on the Panda, success rate over {len(seeds)} seed(s) x offsets "
        f"{[round(1000 * o) for o in sorted({c[2] for c in conditions})]} mm x angles; "
        f"continuous measures averaged over the same episodes; refused = actions the "
        f"environment refused (not SPD or out of [50, 3000] N/m). Grid searches on the "
        f"demonstrated setting: best constant {np.diag(best_constant)[0]:g} I, best "
        f"diagonal diag({', '.join(f'{v:g}' for v in np.diag(best_diagonal))}) N/m "
        f"({tuned_s:.0f} s). "
        f"Total {elapsed:.0f} s."
    )
    return ExperimentResult(
        name="contact",
        tables={"contact_episodes": episodes, "contact_traces": pd.DataFrame(traces),
                "contact_tuning": tuning_table, "contact_fit_times": fits},
        summary={"contact": summary},
        notes={"contact": note},
    )


def _summary(episodes: pd.DataFrame, order: list[str]) -> pd.DataFrame:
    """Per method and setting: success rate and the continuous measures."""
    if episodes.empty:
        return episodes
    grouped = episodes.groupby(["method", "setting"], sort=False)
    table = grouped.agg(
        success=("success", "mean"),
        in_band=("in_band_fraction", "mean"),
        rmse_mm=("tangential_rmse", lambda x: 1000 * x.mean()),
        mean_force=("mean_normal_force", "mean"),
        peak_force=("peak_normal_force", "max"),
        energy_mJ=("energy_injected", lambda x: 1000 * x.mean()),
        refused=("refused", "sum"),
        goal_used=("goal_used", "all"),
        episodes=("success", "size"),
    ).reset_index()
    wide = table.pivot(index="method", columns="setting", values="success")
    cols = [c for c in ("demonstrated", "new angle", "goal switch") if c in wide.columns]
    wide = wide[cols].add_prefix("success ")
    rest = table[table["setting"] == "demonstrated"].set_index("method")[
        ["in_band", "rmse_mm", "mean_force", "peak_force", "energy_mJ"]
    ].add_suffix(" (demo)")
    new = table[table["setting"] == "new angle"].set_index("method")[["rmse_mm", "peak_force"]]
    refused = table.groupby("method")["refused"].sum()
    goal = table[table["setting"] == "new angle"].set_index("method")["goal_used"]
    out = wide.join(rest).join(new.add_suffix(" (new angle)")).join(refused).join(
        goal.rename("rotated goal"))
    out = out.reindex([m for m in order if m in out.index])
    return out.reset_index().round(3)


def add_arguments(group: Any) -> None:
    """The contact experiment has no options of its own beyond ``--quick``."""


def options(args: argparse.Namespace) -> dict[str, Any]:
    """``quick`` from the command line."""
    return {"quick": bool(args.quick)}

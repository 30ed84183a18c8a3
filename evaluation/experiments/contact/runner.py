"""The runner of ``spd-eval contact``: learned stiffness profiles in contact on the simulated Panda.

Two tasks, run side by side in one pool of trials: the surface slide (this
module) and the peg in hole (:mod:`evaluation.experiments.contact.peg`, its
demonstrations, settings and references built the same way).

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

import itertools
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.experiments.contact import peg
from evaluation.experiments.contact.cli import add_arguments, default_methods, options
from evaluation.experiments.contact.trials import (
    ContactTask,
    best,
    by_setting,
    constant_trial,
    method_trial,
    tuning_trial,
)
from evaluation.harness import check_methods
from evaluation.parallel import Trial, run_trials
from evaluation.registry import ExperimentResult
from evaluation.settings import Settings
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
STIFF, SOFT = 2000.0, 300.0
CONSTANT_GRID = (200.0, 300.0, 500.0, 800.0, 1200.0, 2000.0, 3000.0)
AXIS_GRID = (300.0, 800.0, 2000.0)
QUICK_CONSTANT_GRID = (300.0, 2000.0)
QUICK_AXIS_GRID = (300.0, 2000.0)
REFERENCES = ("constant stiff", "constant soft", "best constant", "best diagonal",
              "task-aligned")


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


SLIDE_MEASURES = ("success", "in_band_fraction", "tangential_rmse", "mean_normal_force",
                  "peak_normal_force", "energy_injected", "torque_saturated_steps", "fault")


def run_episode(env: Any, profile: np.ndarray, options: dict[str, Any], measures: Sequence[str],
                force_key: str, trace: bool = False, seed: int = 0) -> dict[str, Any]:
    """One episode of a stiffness profile ``(T, 3, 3)``: the task ``measures`` from the
    final ``info``, the refused actions (the last accepted one held instead), and with
    ``trace`` the force ``info[force_key]``, the stiffness and the tip path per step."""
    env.reset(seed=seed, options=options)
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
            forces.append(info[force_key])
            stiffness.append(env.stiffness)
            path.append(env.data.site_xpos[env.site].copy())
        if terminated or truncated:
            break
    out = {k: info[k] for k in measures}
    out["refused"] = refused
    if trace:
        out["trace"] = (np.array(forces), np.array(stiffness), np.array(path))
    return out


def run_profile(env: Any, profile: np.ndarray, angle: float, offset: float,
                trace: bool = False) -> dict[str, Any]:
    """One slide episode of a stiffness profile ``(T, 3, 3)`` (:func:`run_episode`)."""
    return run_episode(env, profile, {"angle": angle, "offset": offset}, SLIDE_MEASURES,
                       "normal_force", trace)


def _slide_env() -> Any:
    from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv

    return PandaSurfaceSlideEnv()


def _offset_columns(offset: float) -> dict[str, float]:
    return {"offset_mm": 1000 * offset}


def _traced(offset: float, conditions: Sequence[tuple[str, float, float]]) -> bool:
    return offset == 0.01


def _rank(score: dict[str, float]) -> tuple[float, ...]:
    """Highest success rate, then in-band fraction, then lowest tangential RMSE."""
    return score["success_rate"], score["in_band_fraction"], -score["tangential_rmse"]


#: The surface slide, for the trials of :mod:`~evaluation.experiments.contact.trials`.
SLIDE = ContactTask(
    name="slide", make_env=_slide_env, demonstrations=slide_demonstrations,
    demo_angle=DEMO_ANGLE, rotation=_rotation, aligned=_aligned, run=run_profile,
    angle_column="angle_deg", force_column="normal_force", condition_columns=_offset_columns,
    traced=_traced, tuning_measures=("in_band_fraction", "tangential_rmse"), rank=_rank,
)


def _for_seed(result: tuple[list, list, dict], seed: int) -> tuple[list, list, dict]:
    """A seed-independent trial's rows, traces and fit time, labelled with ``seed``."""
    rows, traces, fit = result
    return ([{**r, "seed": seed} for r in rows], [{**r, "seed": seed} for r in traces],
            {**fit, "seed": seed})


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
    {300, 2000} N/m (a smoke run); for the peg, one misalignment, the 40 degree
    hole, no goal switch, the same grids on one misalignment.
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
    tuning = [Trial(f"contact/tune/{i}", 0, tuning_trial,
                    {"task": SLIDE, "stiffness": k, "conditions": tune_offsets})
              for i, k in enumerate(constants + diagonals)]
    peg_constants, peg_diagonals, peg_tuning = peg.tuning_trials(
        constant_grid, QUICK_AXIS_GRID if quick else peg.AXIS_GRID, quick)
    scores = run_trials(tuning + peg_tuning, n_jobs=n_jobs, backend=backend,
                        scheduler=scheduler, progress=progress)
    peg_scores = scores[len(tuning):]
    best_constant, constant_score = best(SLIDE, constants, scores[: len(constants)])
    best_diagonal, diagonal_score = best(SLIDE, diagonals, scores[len(constants): len(tuning)])
    peg_constant, peg_constant_score = best(peg.PEG, peg_constants,
                                            peg_scores[: len(peg_constants)])
    peg_diagonal, peg_diagonal_score = best(peg.PEG, peg_diagonals,
                                            peg_scores[len(peg_constants):])
    tuned_s = time.perf_counter() - tic

    references = {
        "constant stiff": STIFF * np.eye(3),
        "constant soft": SOFT * np.eye(3),
        "best constant": best_constant,
        "best diagonal": best_diagonal,
        "task-aligned": None,
    }
    trials = [Trial(f"contact/{spec}", s, method_trial,
                    {"task": SLIDE, "spec": spec, "seed": s, "settings": settings,
                     "conditions": conditions})
              for spec in specs for s in seeds]
    # a slide reference's episodes do not depend on the seed (fixed stiffness, fixed
    # conditions): run once, reported under every seed
    trials += [Trial(f"contact/{name}", seeds[0], constant_trial,
                     {"task": SLIDE, "name": name, "stiffness": k, "seed": seeds[0],
                      "conditions": conditions})
               for name, k in references.items()]
    n_slide = len(trials)
    # the peg's misalignments are drawn per seed: every trial runs per seed
    peg_conditions = {s: peg.peg_conditions(s, quick) for s in seeds}
    trials += [Trial(f"contact/peg/{spec}", s, method_trial,
                     {"task": peg.PEG, "spec": spec, "seed": s, "settings": settings,
                      "conditions": peg_conditions[s]})
               for spec in specs for s in seeds]
    trials += [Trial(f"contact/peg/{name}", s, constant_trial,
                     {"task": peg.PEG, "name": name, "seed": s, "conditions": peg_conditions[s],
                      "stiffness": peg.stiffness_of(name, peg_constant, peg_diagonal)})
               for name in REFERENCES for s in seeds]
    results = run_trials(trials, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                         progress=progress)
    slide_results, peg_results = results[:n_slide], results[n_slide:]
    n_methods = len(specs) * len(seeds)
    slide_results = slide_results[:n_methods] + [
        _for_seed(res, s) for res in slide_results[n_methods:] for s in seeds]
    results = slide_results + peg_results
    rows = [r for res in slide_results for r in res[0]]
    traces = [r for res in slide_results for r in res[1]]
    fits = pd.DataFrame([res[2] for res in results])
    episodes = pd.DataFrame(rows)
    summary = _summary(episodes, list(specs) + list(references))
    peg_episodes = pd.DataFrame([r for res in peg_results for r in res[0]])
    peg_summary = peg.summary(peg_episodes, list(specs) + list(REFERENCES))
    tuning_table = pd.DataFrame([
        {"task": "slide", "reference": "best constant",
         "stiffness_diag": np.diag(best_constant).tolist(), **constant_score},
        {"task": "slide", "reference": "best diagonal",
         "stiffness_diag": np.diag(best_diagonal).tolist(), **diagonal_score},
        {"task": "peg", "reference": "best constant",
         "stiffness_diag": np.diag(peg_constant).tolist(), **peg_constant_score},
        {"task": "peg", "reference": "best diagonal",
         "stiffness_diag": np.diag(peg_diagonal).tolist(), **peg_diagonal_score},
    ])
    elapsed = time.perf_counter() - tic
    note = (
        f"surface slide on the Panda, success rate over {len(seeds)} seed(s) x offsets "
        f"{[round(1000 * o) for o in sorted({c[2] for c in conditions})]} mm x angles; "
        f"continuous measures averaged over the same episodes; refused = actions the "
        f"environment refused (not SPD or out of [50, 3000] N/m). Grid searches on the "
        f"demonstrated setting: best constant {np.diag(best_constant)[0]:g} I, best "
        f"diagonal diag({', '.join(f'{v:g}' for v in np.diag(best_diagonal))}) N/m "
        f"({tuned_s:.0f} s for both tasks' searches). "
        f"Total {elapsed:.0f} s."
    )
    n_mis = len({c[2] for c in peg_conditions[seeds[0]]}) if seeds else 0
    peg_note = (
        f"peg in hole on the Panda (hole tilted 20 deg demonstrated, "
        f"{', '.join(f'{math.degrees(t):g}' for t in peg.NEW_TILTS)} deg new; misalignment "
        f"8-10 mm, friction 0.6), success rate over {len(seeds)} seed(s) x {n_mis} "
        f"misalignment(s) drawn per seed x tilts; success = 2.5 cm deep within 3 s with "
        f"peak filtered force <= 25 N; depth_mm = deepest point reached (mean), "
        f"peak_force the maximum over episodes (N). Grid searches on the demonstrated "
        f"hole: best constant {np.diag(peg_constant)[0]:g} I, best diagonal "
        f"diag({', '.join(f'{v:g}' for v in np.diag(peg_diagonal))}) N/m."
    )
    return ExperimentResult(
        name="contact",
        tables={"contact_episodes": episodes, "contact_traces": pd.DataFrame(traces),
                "contact_peg_episodes": peg_episodes,
                "contact_peg_traces": pd.DataFrame(
                    [r for res in peg_results for r in res[1]]),
                "contact_tuning": tuning_table, "contact_fit_times": fits},
        summary={"contact": summary, "contact_peg": peg_summary},
        notes={"contact": note, "contact_peg": peg_note},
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
    return by_setting(table, ["in_band", "rmse_mm", "mean_force", "peak_force", "energy_mJ"],
                      ["rmse_mm", "peak_force"], order)

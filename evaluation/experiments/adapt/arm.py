"""``spd-eval adapt --env panda-slide``: policy search adapts the imitated profile on the arm.

The skill is the surface slide of ``spd-eval contact``
(:class:`spd_envs.robot.surface_slide.PandaSurfaceSlideEnv`, 45 degrees, the
surface's height along its normal drawn per episode over +-1 cm): the SPD-DMP
imitates the contact experiment's variability-stiffness demonstrations
(:func:`evaluation.experiments.contact.runner.slide_demonstrations`), made on a
surface of friction 0.3. The changed condition is the friction, 0.6 (another
material): dragged harder, the tip lags along the surface and the imitated
profile misses the 5 mm tracking bound at most heights.

Starting from the imitated DMP, PI^BB and CMA-ES
(:mod:`methods.dmp.policy_search`) search its forcing-term weights, the
reproduction SPD by construction and inside the action's eigenvalue bounds.
Each candidate's return is the environment's own reward summed over the
episode (its tracking and force terms, the task metric's continuous
counterparts), on ``train_episodes`` fresh episodes shared by the population.
The budget is stated in environment steps (policy steps of 40 ms, each 40
control steps at 1 kHz): ``iterations x (population + 1) x train_episodes x
75``. Before and after are scored on the same held-out episodes (seeds never
used in training): the success rate of the environment's task metric, its
continuous measures and the return. The task-aligned stiffness
``R diag(2000, 2000, 300) R^T`` is scored beside them for scale.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from evaluation.episode import stiffness_columns
from evaluation.parallel import Trial, run_trials, trial_seed_sequence
from evaluation.registry import ExperimentResult
from evaluation.settings import Settings
from spd_envs.manifold import vec

__all__ = ["ArmSettings", "adapt_arm", "ENVS"]

#: The values of ``env=``: the mass-spring-damper (default) and the arm.
ENVS = ("msd", "panda-slide")


@dataclass(frozen=True)
class ArmSettings:
    """The changed condition and the budgets of the arm's adaptation.

    Attributes
    ----------
    friction : float
        Friction of the surface in the new condition (the demonstrations: 0.3).
    iterations, population, train_episodes : int
        The searches' budget: ``iterations x (population + 1) x train_episodes``
        episodes of 75 environment steps.
    eval_episodes : int
        Held-out episodes scoring before and after.
    sigma, decay, h : float
        PI^BB's exploration scale (whitened units), its decay, its eliteness;
        CMA-ES starts with the same ``sigma``.
    """

    friction: float = 0.6
    iterations: int = 8
    population: int = 6
    train_episodes: int = 2
    eval_episodes: int = 8
    sigma: float = 0.3
    decay: float = 0.9
    h: float = 10.0

    @classmethod
    def quick(cls) -> ArmSettings:
        """Seconds: two iterations of three, two held-out episodes."""
        return cls(iterations=2, population=3, train_episodes=1, eval_episodes=2)

    @property
    def env_steps(self) -> int:
        """Environment steps of one search (75 per episode)."""
        return self.iterations * (self.population + 1) * self.train_episodes * 75


def _env(friction: float) -> Any:
    from spd_envs.robot.surface_slide import PandaSurfaceSlideEnv

    return PandaSurfaceSlideEnv(friction=friction)


def _seeds(name: str, seed: int, n: int) -> list[int]:
    rng = np.random.default_rng(trial_seed_sequence(name, seed))
    return [int(s) for s in rng.integers(0, 2**31 - 1, n)]


def _episode(env: Any, profile: np.ndarray, seed: int) -> dict[str, Any]:
    """One episode of a profile ``(T, 3, 3)`` at the height ``reset(seed)`` draws."""
    _, start = env.reset(seed=seed, options={"angle": math.radians(45.0)})
    total = 0.0
    for k in range(env.horizon):
        _, reward, terminated, truncated, info = env.step(profile[k])
        total += reward
        if terminated or truncated:
            break
    return {"return": total, "success": bool(info["success"]),
            "in_band_fraction": info["in_band_fraction"],
            "tangential_rmse": info["tangential_rmse"],
            "mean_normal_force": info["mean_normal_force"],
            "offset_mm": 1000 * start["offset"]}


def _score(env: Any, method: str, seed: int, profile: np.ndarray, eval_seeds: list[int],
           **extra: Any) -> dict[str, Any]:
    runs = [_episode(env, profile, s) for s in eval_seeds]
    return {"method": method, "seed": seed,
            "success_rate": float(np.mean([r["success"] for r in runs])),
            "return": float(np.mean([r["return"] for r in runs])),
            "tangential_rmse_mm": 1000 * float(np.mean([r["tangential_rmse"] for r in runs])),
            "in_band_fraction": float(np.mean([r["in_band_fraction"] for r in runs])),
            "mean_normal_force": float(np.mean([r["mean_normal_force"] for r in runs])),
            "episodes": len(runs), **extra}


def _imitated(settings: Settings, seed: int, env: Any) -> tuple[Any, np.ndarray]:
    from evaluation.experiments.contact.runner import slide_demonstrations
    from methods.dmp import SPDDMP
    from methods.dmp.policy_search import DMPParameters

    times = env.policy_dt * np.arange(env.horizon)
    dmp = SPDDMP(**settings.dmp_params).fit(slide_demonstrations(seed, times))
    params = DMPParameters(dmp, t=times, bounds=(env.min_stiffness, env.max_stiffness))
    return params, times


def _profile_rows(method: str, seed: int, t: np.ndarray, profile: np.ndarray) -> pd.DataFrame:
    """The profile projected on the surface's plane (along the slide, along the normal)."""
    from spd_envs.robot.surface_slide import surface_frame

    frame = surface_frame(math.radians(45.0))
    basis = np.stack([frame[:, 0], frame[:, 2]])
    planar = basis @ profile @ basis.T
    out = pd.DataFrame(vec(planar), columns=stiffness_columns(2))
    out.insert(0, "t", t[: len(profile)])
    out.insert(0, "seed", seed)
    out.insert(0, "method", method)
    return out


def _references_trial(ss: np.random.SeedSequence, *, settings: Settings, arm: ArmSettings,
                      seed: int) -> dict[str, Any]:
    from evaluation.experiments.contact.runner import _aligned

    env = _env(arm.friction)
    params, times = _imitated(settings, seed, env)
    eval_seeds = _seeds("adapt-arm/evaluation", seed, arm.eval_episodes)
    imitated = params.rollout(params.theta0)
    aligned = np.repeat(_aligned(math.radians(45.0))[None], env.horizon, axis=0)
    rows = [_score(env, "imitated", seed, imitated, eval_seeds, env_steps=0, wall_time=0.0),
            _score(env, "task-aligned", seed, aligned, eval_seeds, env_steps=0, wall_time=0.0)]
    demonstrated = _env(0.3)
    rows.append(_score(demonstrated, "imitated (friction 0.3)", seed, imitated, eval_seeds,
                       env_steps=0, wall_time=0.0))
    env.close()
    demonstrated.close()
    return {"rows": rows, "curves": [],
            "profiles": [_profile_rows("imitated", seed, times, imitated),
                         _profile_rows("task-aligned", seed, times, aligned)]}


def _search_trial(ss: np.random.SeedSequence, *, settings: Settings, arm: ArmSettings,
                  seed: int, method: str) -> dict[str, Any]:
    from methods.dmp.policy_search import cma_search, pibb

    env = _env(arm.friction)
    params, times = _imitated(settings, seed, env)
    eval_seeds = _seeds("adapt-arm/evaluation", seed, arm.eval_episodes)
    search_ss, train_ss = ss.spawn(2)
    train_rng = np.random.default_rng(train_ss)
    steps = [0]

    def evaluate(thetas: np.ndarray) -> np.ndarray:
        # common random numbers: the population shares its episodes
        episode_seeds = [int(s) for s in train_rng.integers(0, 2**31 - 1, arm.train_episodes)]
        profiles = params.rollout(thetas)
        returns = []
        for profile in profiles:
            runs = [_episode(env, profile, s)["return"] for s in episode_seeds]
            steps[0] += env.horizon * len(runs)
            returns.append(float(np.mean(runs)))
        return np.array(returns)

    common = dict(sigma=arm.sigma, population=arm.population, iterations=arm.iterations)
    tic = time.perf_counter()
    if method == "pibb":
        result = pibb(evaluate, params.theta0, h=arm.h, decay=arm.decay,
                      seed=np.random.default_rng(search_ss), **common)
    else:
        seed_int = int(search_ss.generate_state(1, dtype=np.uint32)[0]) % (2**31 - 1) + 1
        result = cma_search(evaluate, params.theta0, seed=seed_int, **common)
    wall = time.perf_counter() - tic
    profile = params.rollout(result.theta)
    per_iteration = steps[0] / arm.iterations
    curves = [{"method": method, "seed": seed, "iteration": i + 1, "return": float(r),
               "env_steps": int(round(per_iteration * (i + 1)))}
              for i, r in enumerate(result.returns)]
    row = _score(env, method, seed, profile, eval_seeds, env_steps=steps[0], wall_time=wall)
    env.close()
    return {"rows": [row], "curves": curves,
            "profiles": [_profile_rows(method, seed, times, profile)]}


def adapt_arm(settings: Settings, *, learners: Sequence[str], seeds: Sequence[int],
              n_jobs: int = 1, backend: str = "loky", scheduler: str | None = None,
              progress: Any = None, quick: bool = False,
              arm: ArmSettings | None = None) -> ExperimentResult:
    """Run the arm's adaptation (see the module); tables ``adapt`` (one row per method and
    seed, held-out), ``adapt_curves``, ``adapt_profiles``; summary ``adapt_summary``."""
    try:
        import mujoco  # noqa: F401
    except ImportError:
        from evaluation.parallel import MissingExtraError
        from spd_envs._extras import install_hint

        raise MissingExtraError(
            f"spd-eval adapt --env panda-slide needs MuJoCo: {install_hint('robot')}") from None
    if "ppo" in learners:
        raise ValueError("the ppo learner runs on the mass-spring-damper only (env='msd'); "
                         f"found learners {list(learners)} with env='panda-slide'")
    arm = arm or (ArmSettings.quick() if quick else ArmSettings())
    seeds = [int(s) for s in seeds][:1] if quick else [int(s) for s in seeds]
    common = {"settings": settings, "arm": arm}
    trials = []
    for s in seeds:
        trials.append(Trial("adapt-arm/references", s, _references_trial, {**common, "seed": s}))
        trials += [Trial(f"adapt-arm/{m}", s, _search_trial, {**common, "seed": s, "method": m})
                   for m in learners]
    results = run_trials(trials, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                         progress=progress)
    rows = pd.DataFrame([row for r in results for row in r["rows"]])
    curves = pd.DataFrame([c for r in results for c in r["curves"]],
                          columns=["method", "seed", "iteration", "return", "env_steps"])
    profiles = pd.concat([p for r in results for p in r["profiles"]], ignore_index=True)
    order = ["imitated (friction 0.3)", "imitated", *learners, "task-aligned"]
    summary = (rows.groupby("method", sort=False)
               .agg(success_rate=("success_rate", "mean"),
                    success_rate_min=("success_rate", "min"),
                    return_mean=("return", "mean"),
                    tangential_rmse_mm=("tangential_rmse_mm", "mean"),
                    in_band_fraction=("in_band_fraction", "mean"),
                    env_steps=("env_steps", "mean"),
                    wall_time=("wall_time", "mean"))
               .reindex([m for m in order if m in set(rows["method"])])
               .reset_index().round(3))
    out = ExperimentResult("adapt")
    out.tables = {"adapt": rows, "adapt_curves": curves, "adapt_profiles": profiles}
    out.summary = {"adapt_summary": summary}
    out.notes["adapt_summary"] = (
        f"Panda surface slide at 45 deg, heights drawn over +-1 cm; the SPD-DMP imitates "
        f"demonstrations made at friction 0.3, run at friction {arm.friction:g}; "
        f"success_rate = share of {arm.eval_episodes} held-out episodes meeting the task "
        f"metric (then the mean over {len(seeds)} seed(s), min over seeds beside it); "
        f"searches: {arm.iterations} iterations of {arm.population} + 1 DMPs on "
        f"{arm.train_episodes} fresh episode(s) each = {arm.env_steps} environment steps "
        f"(40 ms each) per search; 'imitated (friction 0.3)' is the imitated profile in the "
        f"demonstrated condition, 'task-aligned' the oracle R diag(2000, 2000, 300) R^T"
    )
    return out

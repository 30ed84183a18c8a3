"""Experiment ``adapt``: policy search adapts the imitated stiffness skill to a new situation.

The demonstration (the paper's rotating stiffness, 400 then 100 N/m, major axis
turning from x to y) was recorded under the default disturbance, 10 N RMS per
axis. The new situation pushes much harder along one direction
(:class:`DirectionalForce`: 30 N RMS along x, 5 N along y by default), so the
imitated profile, which turns its stiff axis away from x, tracks poorly.
Starting from the imitated SPD-DMP, policy search on its forcing term
(:mod:`methods.dmp.policy_search`) adapts it; it is compared with

- ``imitated``: the imitated DMP itself;
- ``constant``: the best constant stiffness, searched on a grid (eigenvalues
  log-spaced between the bounds, orientations every 22.5 degrees) on training
  episodes, then evaluated like the others;
- ``force-aligned``: the stiffness derived by hand from the reward, axis by
  axis, for a quasi-static deflection :math:`e_i = f_i / k_i`:
  :math:`\\mathbb E[r] = -\\sum_i \\sigma_i^2 / (k_i^2 s^2) - \\sum_i k_i / (m k_{max})`
  is largest at :math:`k_i = (2 \\sigma_i^2 m k_{max} / s^2)^{1/3}` (clipped
  to the bounds), along the force's axes;
- ``ppo`` (opt-in, the ``rl`` extra): PPO of stable-baselines3 through
  :class:`~spd_envs.wrappers.SpectralAction`, with as many environment steps as
  PI^BB used, and ``torch_threads`` intra-op threads (1 by default).

Every method is scored on the same held-out evaluation episodes (seeds never
used for training or for the grid search).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

import spd_envs
from evaluation.episode import stiffness_columns
from evaluation.harness import demonstration
from evaluation.parallel import MissingExtraError, Trial, run_trials, trial_seed_sequence
from evaluation.registry import ExperimentResult
from evaluation.settings import Settings
from methods.dmp import SPDDMP
from methods.dmp.policy_search import DMPParameters, cma_search, evaluate_profiles, pibb
from spd_envs import MassSpringDamperEnv
from spd_envs._extras import install_hint
from spd_envs.manifold import vec
from spd_envs.mass_spring_damper.forces import ForceProfile, SmoothRandomForce
from spd_envs.wrappers import SpectralAction

__all__ = ["AdaptSettings", "DirectionalForce", "adapt", "force_aligned_stiffness", "LEARNERS"]

#: Learners of the experiment; ``ppo`` needs the ``rl`` extra and is opt-in.
LEARNERS = ("pibb", "cma", "ppo")
REFERENCES = ("imitated", "constant", "force-aligned")
DEFAULT_SEEDS = (0, 1, 2)


class DirectionalForce(ForceProfile):
    """A random force stronger along some directions: :math:`f = R\\, \\mathrm{diag}(g)\\,
    R^T f_0` with :math:`f_0` the default smooth random force (RMS ``amplitude``
    per axis), so that the RMS along the rotated axis ``i`` is
    ``g_i * amplitude``.

    Parameters
    ----------
    gains : sequence of float
        Gain per axis of the rotated frame (``dim`` entries, >= 0).
    angle : float
        Rotation of the frame about z, radians.
    amplitude : float
        RMS per axis of :math:`f_0`, N.
    """

    def __init__(self, gains: Sequence[float] = (3.0, 0.5), angle: float = 0.0,
                 amplitude: float = 10.0) -> None:
        self.gains = tuple(float(g) for g in gains)
        self.angle = float(angle)
        self.amplitude = float(amplitude)

    def matrix(self, dim: int) -> np.ndarray:
        """The map :math:`R\\, \\mathrm{diag}(g)\\, R^T`."""
        r = np.eye(dim)
        c, s = math.cos(self.angle), math.sin(self.angle)
        r[:2, :2] = [[c, -s], [s, c]]
        return r @ np.diag(self.gains) @ r.T

    def validate(self, dim: int, n_times: int) -> None:
        if len(self.gains) != dim or min(self.gains) < 0 or not all(map(math.isfinite, self.gains)):
            raise ValueError(
                f"gains must hold {dim} finite numbers >= 0, one per axis; found {self.gains!r}"
            )
        if dim < 2 and self.angle != 0.0:
            raise ValueError("angle needs dim >= 2")
        SmoothRandomForce(self.amplitude).validate(dim, n_times)

    def sample(self, rng: np.random.Generator, times: np.ndarray, dim: int) -> np.ndarray:
        return SmoothRandomForce(self.amplitude).sample(rng, times, dim) @ self.matrix(dim).T


@dataclass(frozen=True)
class AdaptSettings:
    """The situation and the budgets of the experiment.

    Attributes
    ----------
    gains, angle : tuple of float, float
        Of the :class:`DirectionalForce` of the new situation.
    mass : float
        Mass of the new situation (kg).
    iterations : int
        Policy-search iterations.
    population : int
        Perturbed DMPs per iteration (the mean is evaluated too).
    train_episodes : int
        Episodes (fresh seeds) per evaluation of a population.
    eval_episodes : int
        Held-out evaluation episodes.
    sigma, decay, h : float
        PI^BB's exploration scale (whitened units), its decay per iteration,
        and the eliteness ``h``; CMA-ES starts with the same ``sigma``.
    grid_eigenvalues, grid_angles, grid_episodes : int
        The constant-stiffness grid search.
    """

    gains: tuple[float, ...] = (3.0, 0.5)
    angle: float = 0.0
    mass: float = 1.0
    iterations: int = 100
    population: int = 10
    train_episodes: int = 2
    eval_episodes: int = 16
    sigma: float = 0.3
    decay: float = 0.98
    h: float = 10.0
    grid_eigenvalues: int = 9
    grid_angles: int = 8
    grid_episodes: int = 4

    @classmethod
    def quick(cls) -> AdaptSettings:
        """Seconds: a few iterations, a coarse grid."""
        return cls(iterations=6, population=4, train_episodes=1, eval_episodes=3,
                   grid_eigenvalues=5, grid_angles=4, grid_episodes=1)

    def env_kwargs(self) -> dict[str, Any]:
        return {"force": DirectionalForce(self.gains, self.angle), "mass": self.mass}


def force_aligned_stiffness(
    force: DirectionalForce, *, dim: int = 2, position_scale: float = 0.05,
    stiffness_weight: float = 1.0, min_stiffness: float = 10.0, max_stiffness: float = 1000.0,
) -> np.ndarray:
    """The hand-derived stiffness of the module docstring, along the force's axes.

    .. math:: k_i = \\mathrm{clip}\\big((2 \\sigma_i^2 m k_{max} / (s^2 w))^{1/3},
              k_{min}, k_{max}\\big), \\qquad \\sigma_i = g_i A
    """
    sigma = np.asarray(force.gains) * force.amplitude
    k = np.cbrt(2.0 * sigma**2 * dim * max_stiffness / (position_scale**2 * stiffness_weight))
    r = np.eye(dim)
    c, s = math.cos(force.angle), math.sin(force.angle)
    r[:2, :2] = [[c, -s], [s, c]]
    out = r @ np.diag(np.clip(k, min_stiffness, max_stiffness)) @ r.T
    return 0.5 * (out + out.T)


# --------------------------------------------------------------------------- trials


def _eval_seeds(seed: int, n: int) -> list[int]:
    """Held-out seeds, shared by every method of a user seed, disjoint from training seeds."""
    rng = np.random.default_rng(trial_seed_sequence("adapt/evaluation", seed))
    return [int(s) for s in rng.integers(2**31, 2**32 - 1, n)]


def _train_seeds(rng: np.random.Generator, n: int) -> list[int]:
    return [int(s) for s in rng.integers(0, 2**31, n)]


def _setup(settings: Settings, adapt_settings: AdaptSettings, seed: int) -> tuple[Any, Any]:

    demo = demonstration(settings, seed)
    dmp = SPDDMP(**settings.dmp_params).fit(demo)

    proto = MassSpringDamperEnv(**_env_kwargs(settings, adapt_settings, demo))
    params = DMPParameters(dmp, t=demo.t, bounds=(proto.min_stiffness, proto.max_stiffness))
    return demo, params


def _env_kwargs(settings: Settings, adapt_settings: AdaptSettings, demo: Any) -> dict[str, Any]:
    dt = float(demo.t[1] - demo.t[0])
    return {"dim": demo.X.shape[-1], "dt": dt, "horizon": len(demo.t),
            **settings.env_params, **adapt_settings.env_kwargs()}


def _profile_rows(method: str, seed: int, t: np.ndarray, profile: np.ndarray) -> pd.DataFrame:
    m = profile.shape[-1]
    frame = pd.DataFrame(vec(profile), columns=stiffness_columns(m))
    frame.insert(0, "t", t[: len(profile)])
    frame.insert(0, "seed", seed)
    frame.insert(0, "method", method)
    return frame


def _score(method: str, seed: int, profile: np.ndarray, eval_seeds: list[int],
           env_kwargs: dict[str, Any], **extra: Any) -> dict[str, Any]:

    out = evaluate_profiles(profile[None], eval_seeds, env_kwargs)
    return {"method": method, "seed": seed, "return": float(out["return"][0]),
            "return_std": float(out["returns"][0].std()),
            "energy_injected": float(out["energy"][0]), **extra}


def _references_trial(ss: np.random.SeedSequence, *, settings: Settings,
                      adapt_settings: AdaptSettings, seed: int) -> dict[str, Any]:

    a = adapt_settings
    demo, params = _setup(settings, a, seed)
    env_kwargs = _env_kwargs(settings, a, demo)
    eval_seeds = _eval_seeds(seed, a.eval_episodes)
    rng = np.random.default_rng(ss)
    horizon, m = len(demo.t), demo.X.shape[-1]
    rows, profiles = [], []

    start = time.perf_counter()
    imitated = params.rollout(params.theta0)
    rows.append(_score("imitated", seed, imitated, eval_seeds, env_kwargs, env_steps=0,
                       wall_time=time.perf_counter() - start, iterations=0))
    profiles.append(_profile_rows("imitated", seed, demo.t, imitated))

    start = time.perf_counter()
    lo, hi = params.bounds
    lam = np.geomspace(lo, hi, a.grid_eigenvalues)
    angles = np.linspace(0.0, math.pi, a.grid_angles, endpoint=False)
    candidates = []
    for i, l1 in enumerate(lam):
        for l2 in lam[: i + 1]:
            for th in angles if l2 < l1 else angles[:1]:
                r = np.eye(m)
                r[:2, :2] = [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
                candidates.append(r @ np.diag([l1] + [l2] * (m - 1)) @ r.T)
    candidates = np.array(candidates)
    grid_seeds = _train_seeds(rng, a.grid_episodes)
    grid = evaluate_profiles(np.repeat(candidates[:, None], horizon, axis=1), grid_seeds,
                             env_kwargs)
    best = candidates[int(np.argmax(grid["return"]))]
    constant = np.repeat(best[None], horizon, axis=0)
    rows.append(_score("constant", seed, constant, eval_seeds, env_kwargs,
                       env_steps=int(grid["steps"]), wall_time=time.perf_counter() - start,
                       iterations=0))
    profiles.append(_profile_rows("constant", seed, demo.t, constant))


    proto = MassSpringDamperEnv(**env_kwargs)
    aligned = force_aligned_stiffness(
        env_kwargs["force"], dim=m, position_scale=proto.position_scale,
        stiffness_weight=proto.stiffness_weight, min_stiffness=proto.min_stiffness,
        max_stiffness=proto.max_stiffness)
    aligned_profile = np.repeat(aligned[None], horizon, axis=0)
    rows.append(_score("force-aligned", seed, aligned_profile, eval_seeds, env_kwargs,
                       env_steps=0, wall_time=0.0, iterations=0))
    profiles.append(_profile_rows("force-aligned", seed, demo.t, aligned_profile))
    return {"rows": rows, "curves": [], "profiles": profiles}


def _search_trial(ss: np.random.SeedSequence, *, settings: Settings,
                  adapt_settings: AdaptSettings, seed: int, method: str) -> dict[str, Any]:

    a = adapt_settings
    demo, params = _setup(settings, a, seed)
    env_kwargs = _env_kwargs(settings, a, demo)
    eval_seeds = _eval_seeds(seed, a.eval_episodes)
    search_ss, train_ss = ss.spawn(2)
    train_rng = np.random.default_rng(train_ss)
    steps = [0]

    def evaluate(thetas: np.ndarray) -> np.ndarray:
        out = evaluate_profiles(params.rollout(thetas), _train_seeds(train_rng, a.train_episodes),
                                env_kwargs)
        steps[0] += int(out["steps"])
        return out["return"]

    common = dict(sigma=a.sigma, population=a.population, iterations=a.iterations)
    if method == "pibb":
        result = pibb(evaluate, params.theta0, h=a.h, decay=a.decay,
                      seed=np.random.default_rng(search_ss), **common)
    else:
        seed_int = int(search_ss.generate_state(1, dtype=np.uint32)[0]) % (2**31 - 1) + 1
        result = cma_search(evaluate, params.theta0, seed=seed_int, **common)
    profile = params.rollout(result.theta)
    per_iter = steps[0] / a.iterations
    curves = [{"method": method, "seed": seed, "iteration": i + 1, "return": float(r),
               "env_steps": int(round(per_iter * (i + 1)))} for i, r in enumerate(result.returns)]
    row = _score(method, seed, profile, eval_seeds, env_kwargs, env_steps=steps[0],
                 wall_time=result.wall_time, iterations=a.iterations)
    return {"rows": [row], "curves": curves,
            "profiles": [_profile_rows(method, seed, demo.t, profile)]}


def _ppo_trial(ss: np.random.SeedSequence, *, settings: Settings, adapt_settings: AdaptSettings,
               seed: int, env_steps: int, torch_threads: int = 1) -> dict[str, Any]:
    try:
        import torch
    except ImportError:  # pragma: no cover - checked before the trials start
        raise MissingExtraError(_PPO_MISSING) from None
    previous = torch.get_num_threads()
    # torch's default (one thread per core) made PPO's small networks 20 times slower
    # on 2 cores: 8,192 steps in 1282 s against 60 s with one thread
    torch.set_num_threads(torch_threads)
    try:
        row = _ppo(ss, settings=settings, adapt_settings=adapt_settings, seed=seed,
                   env_steps=env_steps)
    finally:
        torch.set_num_threads(previous)
    row["rows"][0]["torch_threads"] = torch_threads
    return row


def _ppo(ss: np.random.SeedSequence, *, settings: Settings, adapt_settings: AdaptSettings,
         seed: int, env_steps: int) -> dict[str, Any]:
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.monitor import Monitor
    except ImportError:  # pragma: no cover - checked before the trials start
        raise MissingExtraError(_PPO_MISSING) from None

    a = adapt_settings
    demo, _ = _setup(settings, a, seed)
    env_kwargs = _env_kwargs(settings, a, demo)
    eval_seeds = _eval_seeds(seed, a.eval_episodes)
    seed_int = int(ss.generate_state(1, dtype=np.uint32)[0]) % (2**31 - 1)
    env = Monitor(SpectralAction(gym.make(spd_envs.ENV_ID, dtype=np.float32, **env_kwargs),
                                 dtype=np.float32))
    env.reset(seed=seed_int)
    start = time.perf_counter()
    model = PPO("MlpPolicy", env, seed=seed_int, verbose=0, device="cpu")
    model.learn(total_timesteps=int(env_steps))
    wall = time.perf_counter() - start
    per_iter = env_steps / a.iterations
    lengths = np.cumsum(env.get_episode_lengths())
    returns = np.array(env.get_episode_rewards())
    curves = []
    for i in range(a.iterations):
        done = returns[lengths <= per_iter * (i + 1)]
        if done.size:
            curves.append({"method": "ppo", "seed": seed, "iteration": i + 1,
                           "return": float(done[-min(5, done.size):].mean()),
                           "env_steps": int(round(per_iter * (i + 1)))})
    eval_env = SpectralAction(gym.make(spd_envs.ENV_ID, dtype=np.float32, **env_kwargs),
                              dtype=np.float32)
    totals, energies, profile = [], [], []
    for k, s in enumerate(eval_seeds):
        obs, _ = eval_env.reset(seed=s)
        total = energy = 0.0
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            if k == 0:
                profile.append(eval_env.action(np.clip(action, -1.0, 1.0)))
            obs, reward, terminated, truncated, info = eval_env.step(np.clip(action, -1.0, 1.0))
            total += reward
            energy += max(info["energy_injected"], 0.0)
            done = terminated or truncated
        totals.append(total)
        energies.append(energy)
    row = {"method": "ppo", "seed": seed, "return": float(np.mean(totals)),
           "return_std": float(np.std(totals)), "energy_injected": float(np.mean(energies)),
           "env_steps": int(env_steps), "wall_time": wall, "iterations": a.iterations}
    return {"rows": [row], "curves": curves,
            "profiles": [_profile_rows("ppo (seed 0 episode)", seed, demo.t, np.array(profile))]}


_PPO_MISSING = (
    "the ppo method needs stable-baselines3 and torch: " + install_hint("rl")
)


def _ppo_available() -> bool:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


def _cma_available() -> bool:
    try:
        import cma  # noqa: F401
    except ImportError:
        return False
    return True


# --------------------------------------------------------------------------- experiment


def _summary(rows: pd.DataFrame) -> pd.DataFrame:
    """Means over seeds, and the share of the imitation gap each method closes."""
    per_seed = rows.set_index(["seed", "method"])["return"].unstack("method")
    references = [c for c in per_seed.columns if c in ("constant", "force-aligned", "ppo")]
    best = per_seed[references].max(axis=1)
    gap = best - per_seed["imitated"]
    closed = per_seed.sub(per_seed["imitated"], axis=0).div(gap, axis=0)
    rows = rows.assign(gap_closed=[closed.loc[s, m] for s, m in zip(rows["seed"], rows["method"])])
    order = {m: i for i, m in enumerate(REFERENCES + LEARNERS)}
    summary = (
        rows.groupby("method")
        .agg(
            return_mean=("return", "mean"),
            return_std_over_seeds=("return", "std"),
            gap_closed_mean=("gap_closed", "mean"),
            gap_closed_min=("gap_closed", "min"),
            energy_injected=("energy_injected", "mean"),
            env_steps=("env_steps", "mean"),
            wall_time=("wall_time", "mean"),
        )
        .reset_index()
    )
    summary = summary.sort_values("method", key=lambda s: s.map(order)).reset_index(drop=True)
    return summary


def adapt(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    quick: bool = False,
    iterations: int = 100,
    learners: Sequence[str] | None = None,
    adapt_settings: AdaptSettings | None = None,
    torch_threads: int = 1,
) -> ExperimentResult:
    """Adapt the imitated SPD-DMP to a stronger disturbance along x by policy search.

    Parameters
    ----------
    settings : Settings, optional
        The demonstration, environment and DMP settings shared with the other
        experiments (:class:`evaluation.settings.Settings`).
    methods : sequence of str, optional
        The imitated method: only ``["spd-dmp"]`` (the default), whose forcing
        term the searches explore.
    learners : sequence of str, optional
        Among ``"pibb"``, ``"cma"`` (the ``cma`` extra) and ``"ppo"`` (the
        ``rl`` extra; opt-in: its matched budget took about 25 minutes a seed on
        2 cores with torch's default threads). Default:
        ``pibb`` and, when installed, ``cma``. The references are always run.
    seeds : sequence of int
        User seeds; each gives its own demonstration recording, training
        episodes, exploration noise and held-out evaluation episodes.
    n_jobs, backend, scheduler, progress
        As for the other experiments (:func:`evaluation.parallel.run_trials`).
    quick : bool
        :meth:`AdaptSettings.quick` (seconds).
    iterations : int
        Policy-search iterations (overrides the settings' value unless quick).
    adapt_settings : AdaptSettings, optional
        The situation and budgets; :class:`AdaptSettings` defaults otherwise.
    torch_threads : int
        torch's intra-op threads (``torch.set_num_threads``) while each PPO
        trial runs, restored afterwards; 1 by default: PPO's small network
        gains nothing from more threads and loses much when trials share cores
        (on 2 cores 8,192 PPO steps took 60 s with 1 thread, 1282 s with
        torch's default).

    Returns
    -------
    ExperimentResult
        ``tables``: ``adapt`` (one row per method and seed: held-out return,
        its spread over evaluation episodes, energy injected, environment
        steps, wall time), ``adapt_curves`` (return per iteration),
        ``adapt_profiles`` (final stiffness profiles); ``summary``:
        ``adapt_summary``.
    """
    settings = settings or Settings.default()
    a = adapt_settings or (AdaptSettings.quick() if quick else AdaptSettings())
    if not quick:
        if isinstance(iterations, bool) or int(iterations) != iterations or iterations < 1:
            raise ValueError(f"iterations must be an integer >= 1; found {iterations!r}")
        a = replace(a, iterations=int(iterations))
    if isinstance(torch_threads, bool) or not isinstance(torch_threads, int) or torch_threads < 1:
        raise ValueError(f"torch_threads must be an integer >= 1 (torch's intra-op threads in "
                         f"each PPO trial); found {torch_threads!r}")
    if methods is not None and list(methods) != ["spd-dmp"]:
        raise ValueError(
            f"methods of the adapt experiment must be ['spd-dmp'] (the imitated skill whose "
            f"forcing term is searched); found {list(methods)} (choose learners with learners=)"
        )
    if learners is None:
        learners = ["pibb"] + (["cma"] if _cma_available() else [])
    methods = list(learners)
    unknown = [m for m in methods if m not in LEARNERS]
    if unknown or len(set(methods)) != len(methods):
        raise ValueError(f"learners must be distinct names among {list(LEARNERS)}; "
                         f"found {methods}")
    if "cma" in methods and not _cma_available():
        raise MissingExtraError("the cma method needs the cma package: " + install_hint("cma"))
    if "ppo" in methods and not _ppo_available():
        raise MissingExtraError(_PPO_MISSING)
    common = {"settings": settings, "adapt_settings": a}
    trials = []
    for s in seeds:
        trials.append(Trial("adapt/references", s, _references_trial, {**common, "seed": s}))
        for method in methods:
            if method in ("pibb", "cma"):
                trials.append(Trial(f"adapt/{method}", s, _search_trial,
                                    {**common, "seed": s, "method": method}))
    results = run_trials(trials, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                         progress=progress)
    if "ppo" in methods:
        # the budget of PI^BB (or CMA-ES) on the same seed
        budget = {r["rows"][0]["seed"]: r["rows"][0]["env_steps"] for r in results
                  if r["rows"][0]["method"] in ("pibb", "cma")}
        ppo_trials = [Trial("adapt/ppo", s, _ppo_trial,
                            {**common, "seed": s, "env_steps": budget.get(s, 100_000),
                             "torch_threads": torch_threads})
                      for s in seeds]
        results += run_trials(ppo_trials, n_jobs=n_jobs, backend=backend, scheduler=scheduler,
                              progress=progress)
    rows = pd.DataFrame([row for r in results for row in r["rows"]])
    curves = pd.DataFrame([c for r in results for c in r["curves"]],
                          columns=["method", "seed", "iteration", "return", "env_steps"])
    profiles = pd.concat([p for r in results for p in r["profiles"]], ignore_index=True)
    summary = _summary(rows)
    out = ExperimentResult("adapt")
    out.tables = {"adapt": rows, "adapt_curves": curves, "adapt_profiles": profiles}
    out.summary = {"adapt_summary": summary}
    out.notes["adapt_summary"] = (
        f"force {a.gains[0] * 10:g} N RMS along {math.degrees(a.angle):g} deg, "
        f"{a.gains[1] * 10:g} N across; returns are means over {a.eval_episodes} held-out "
        f"episodes, then over {len(seeds)} seed(s); gap_closed = (R - R_imitated) / "
        "(R_best_reference - R_imitated), best of constant, force-aligned (and ppo); "
        f"searches: {a.iterations} iterations of {a.population} + 1 DMPs on "
        f"{a.train_episodes} fresh training episode(s) each"
    )
    return out


def add_arguments(group: Any) -> None:
    """``spd-eval adapt`` options: ``--learners``, ``--iterations``, ``--torch-threads``."""
    group.add_argument("--learners", nargs="+", choices=LEARNERS, metavar="LEARNER",
                       help="adapt: pibb, cma (cma extra), ppo (rl extra; opt-in: 25 min a "
                       "seed on 2 cores with torch's default threads); default: pibb and cma "
                       "when installed")
    group.add_argument("--iterations", type=int, default=100,
                       help="adapt: policy-search iterations (default: 100; --quick runs "
                       f"{AdaptSettings.quick().iterations} and ignores it)")
    group.add_argument("--torch-threads", type=int, default=1, metavar="N",
                       help="adapt: torch's intra-op threads in each PPO trial (default: 1; "
                       "on 2 cores 8,192 PPO steps took 60 s with 1 thread, 1282 s with "
                       "torch's default of one per core)")


def options(args: Any) -> dict[str, Any]:
    """Parsed arguments -> :func:`adapt` options."""
    learners = getattr(args, "learners", None)
    iterations = getattr(args, "iterations", 100)
    if iterations is None or iterations < 1:
        raise ValueError(f"--iterations must be >= 1; found {iterations}")
    if learners and len(set(learners)) != len(learners):
        raise ValueError(f"--learners must be distinct; found {learners}")
    if learners and "cma" in learners and not _cma_available():
        raise MissingExtraError("the cma learner needs the cma package: "
                                + install_hint("cma"))
    if learners and "ppo" in learners and not _ppo_available():
        raise MissingExtraError(_PPO_MISSING)
    torch_threads = getattr(args, "torch_threads", 1)
    if torch_threads is None or torch_threads < 1:
        raise ValueError(f"--torch-threads must be >= 1; found {torch_threads}")
    return {"learners": learners, "iterations": iterations, "quick": bool(args.quick),
            "torch_threads": torch_threads}

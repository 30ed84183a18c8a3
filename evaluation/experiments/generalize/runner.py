"""The ``generalize`` experiment: the four DMPs sent to new goals and from new starts.

Reproducing the demonstration measures a fit; users adapt a skill to new
task parameters. Per seed, ``n_goals`` new goals and, separately,
``n_goals`` new starts are drawn from the environment's action space
(:class:`spd_envs.spaces.SPDSpace`: Haar-random orientation, eigenvalues
log-uniform in [10, 1000] N/m), and every DMP learned on the paper's
demonstration (:func:`evaluation.harness.demonstration`) is run in three
conditions:

``goal``
    ``reproduce(goal=G)``: from the demonstrated start towards ``G``.
``switch``
    ``reproduce(goal_switch=(t_s, G))``: the demonstrated goal until
    ``t_s`` (``settings.switch_fraction`` of the movement, the middle), then
    the goal filter takes it to ``G``.
``start``
    ``reproduce(start=S)``: from ``S`` to the demonstrated goal.

and, beside the random draws, **the paper's case** (``case="paper"``): the
goal :math:`20\\, I` N/m, soft and isotropic, in the ``goal`` and ``switch``
conditions. Per profile (``generalize`` table):

``non_spd_fraction``, ``left_cone``, ``first_non_spd_time``, ``min_eigenvalue``
    samples with an eigenvalue :math:`\\le 0` (fraction), whether there is
    one, when the first one comes, and the smallest eigenvalue;
``out_of_bounds_fraction``
    samples the environment would refuse (an eigenvalue outside its
    ``[min_stiffness, max_stiffness]``, non-SPD samples included);
``swelling``
    :math:`\\max_l \\log\\det X_l - \\max` over the end points (start, and the
    goal, or for ``switch`` both goals) of :math:`\\log\\det`, over the SPD
    samples (:func:`evaluation.metrics.manifold_summary`);
``final_distance``
    Log-Euclidean distance of the last sample to the goal in force (``G``,
    or the demonstrated goal for ``start``);
``max_step``, ``max_step_ratio``
    the largest Log-Euclidean step between consecutive SPD samples, and its
    ratio to the demonstration's largest step (a jump shows as a ratio >> 1);
``shape_error_mean``, ``shape_error_max``
    the shape-preservation error, defined below;
``episode_*``
    for the first ``n_episodes`` draws and the paper's case of ``goal`` and
    ``switch``, the policy run through :func:`evaluation.episode.run_episode`
    in the environment of the demonstration's recording (same force
    profile), with its stiffness bounds opened to :data:`EPISODE_BOUNDS` so
    that an invalid action is one that is not SPD (whether the profile keeps
    within the default bounds is ``out_of_bounds_fraction``; the default
    environment would refuse every profile where it is > 0, since ``act``
    returns the profile of ``reproduce``): whether the episode finishes
    (``episode_completed``), after how many steps it stopped, why
    (``episode_failure``: ``not positive definite``, or ``eigenvalue out of
    bounds``), and the energy the stiffness changes injected,
    :math:`\\sum_l \\tfrac12 \\Delta x^T (K_l - K_{l-1}) \\Delta x`
    (``info["energy_injected"]``), in total and at the worst step, over the
    steps run. ``start`` is not run in the environment (``run_episode`` starts
    a policy from its own start).

**Shape preservation.** The change of task parameter is a tangent vector at
the demonstrated end point it changes, :math:`V = \\mathrm{Log}_A(A')` with
:math:`(A, A') = (X_g, G)` for a new goal and :math:`(X_0, S)` for a new
start. The *reference* is the demonstration :math:`D_l` moved, at each
sample, along the geodesic in the direction of :math:`V` transported to it,
by the fraction :math:`c_l` of the change that the shared transformation
system has made at that time:

.. math::

    R_l = \\mathrm{Exp}_{D_l}\\big(c_l\\, B_{A \\to D_l}(V)\\big), \\qquad
    e_l = \\|\\mathrm{logm} X_l - \\mathrm{logm} R_l\\|_F,

where :math:`c_l` is the response, from rest at 0, of the linear system
:math:`(y, z)` of the DMPs (same gains, same Euler step, no forcing term) to
a goal that follows the condition's schedule in units of the change: a unit
step at the start for ``goal``, the goal filter's fractions from the switch
for ``switch``, and one minus the response to a unit step for ``start`` (the
offset decays from 1). So :math:`R` starts at the start in force and ends,
once the attractor has settled, at the goal in force, and a DMP that
superimposes the demonstrated motion and the attractor's approach to the new
parameter along the affine-invariant geodesics scores :math:`e = 0` (up to
its own reproduction error): zero means the demonstrated motion was kept.
``shape_error_mean`` / ``_max`` are the mean / max of :math:`e_l` over the SPD
samples. A linear DMP in coordinates :math:`\\phi` keeps the motion exactly in
its own coordinates (superposition); the error measures how far that is from
the affine-invariant transport, plus the nonlinearity of SPD-DMP.

Every draw comes from :func:`evaluation.parallel.trial_seed_sequence` with
the trial names ``generalize/goals`` and ``generalize/starts``, shared by the
methods of a seed: all methods see the same goals and starts. Each trial (one
method, one seed) also gets its own stream from
:func:`evaluation.parallel.run_trials`, which the deterministic DMPs do not
use.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evaluation.episode import make_env, run_episode, stiffness_columns
from evaluation.harness import (
    demonstration,
    policy_params,
    recording_environment,
    run_methods,
)
from evaluation.metrics import log_det, min_eigenvalues
from evaluation.parallel import trial_seed_sequence
from evaluation.registry import ExperimentResult
from evaluation.settings import DEFAULT_SEEDS, DMP_METHODS, Settings
from methods import registry
from methods.dmp.coordinate import linear_rollout
from methods.dmp.numerics import goal_filter_fractions
from spd_envs import manifold
from spd_envs._validation import positive_int
from spd_envs.geometry import kernels
from spd_envs.mass_spring_damper import DEFAULT_MAX_STIFFNESS, DEFAULT_MIN_STIFFNESS
from spd_envs.spaces import EIG_RTOL, SPDSpace

__all__ = [
    "CONDITIONS",
    "DEFAULT_METHODS",
    "EPISODE_BOUNDS",
    "PAPER_GOAL",
    "draw_targets",
    "generalize",
    "make_method",
    "shape_reference",
]

#: The four DMPs, in table order (:data:`evaluation.settings.DMP_METHODS`).
DEFAULT_METHODS: tuple[str, ...] = DMP_METHODS
#: Conditions of the experiment, in table order.
CONDITIONS: tuple[str, ...] = ("goal", "switch", "start")
#: The paper's case: a soft isotropic goal, N/m.
PAPER_GOAL: np.ndarray = 20.0 * np.eye(2)
#: Stiffness bounds (N/m) of the environment the episodes run in: any SPD matrix.
EPISODE_BOUNDS: tuple[float, float] = (float(np.finfo(float).tiny), 1e12)

def make_method(spec: str, settings: Settings) -> Any:
    """An unfitted method, with one tuning for every DMP.

    The DMP gains of ``settings.dmp_params`` (all but ``whiten``, which only
    SPD-DMP has) go to every method that takes them, so the baselines run
    with SPD-DMP's tuning; ``settings.method_params[name]`` and the spec's
    own parameters come on top (:func:`evaluation.harness.policy_params`).

    Raises
    ------
    ValueError
        On an unknown method.
    """
    name, _ = registry.parse_spec(spec)
    shared = {k: v for k, v in settings.dmp_params.items()
              if k != "whiten" and registry.accepts(name, k)}
    return registry.make(name, **{**shared, **policy_params(spec, settings)})


def draw_targets(
    seed: int, n: int, space: SPDSpace
) -> tuple[np.ndarray, np.ndarray]:
    """The ``n`` new goals and ``n`` new starts of ``seed``, drawn from ``space``.

    Returns
    -------
    goals, starts : ndarray, shape (n, m, m)
    """
    out = []
    for what in ("goals", "starts"):
        rng = np.random.default_rng(trial_seed_sequence(f"generalize/{what}", seed))
        draw = SPDSpace(space.m, space.min_eig, space.max_eig, seed=rng)
        out.append(np.stack([draw.sample() for _ in range(n)]) if n else
                   np.empty((0, space.m, space.m)))
    return out[0], out[1]


def _response(policy: Any, t: np.ndarray, tau: float, schedule: np.ndarray) -> np.ndarray:
    """Response from rest at 0 of the DMPs' linear system to a goal ``schedule`` (K,)."""
    alpha_z = float(policy.alpha_z)
    beta_z = alpha_z / 4.0 if policy.beta_z is None else float(policy.beta_z)
    s = np.diff(t) / tau
    y = linear_rollout(np.zeros(1), schedule[:, None], np.zeros((s.size, 1)), s, alpha_z, beta_z)
    return y[:, 0]


def _schedule(condition: str, policy: Any, t: np.ndarray, tau: float, k: int) -> np.ndarray:
    """:math:`c_l` of the shape reference (see the module docstring), shape (T,)."""
    steps = t.size - 1
    if condition == "switch":
        goal = np.zeros(steps)
        s = np.diff(t) / tau
        goal[k + 1 :] = goal_filter_fractions(float(policy.alpha_g) * s[k:-1])
        return _response(policy, t, tau, goal)
    unit = _response(policy, t, tau, np.ones(steps))
    return 1.0 - unit if condition == "start" else unit


def shape_reference(
    demo_x: np.ndarray, anchor: np.ndarray, targets: np.ndarray, c: np.ndarray
) -> np.ndarray:
    """:math:`R_{b,l} = \\mathrm{Exp}_{D_l}(c_l B_{A \\to D_l}(\\mathrm{Log}_A(A'_b)))`.

    Parameters
    ----------
    demo_x : ndarray, shape (T, m, m)
        The demonstration :math:`D`.
    anchor : ndarray, shape (m, m)
        The demonstrated parameter :math:`A` that changes (goal or start).
    targets : ndarray, shape (B, m, m)
        The new values :math:`A'_b`.
    c : ndarray, shape (T,)
        Fractions of the change made at each sample.

    Returns
    -------
    ndarray, shape (B, T, m, m)
    """
    v = manifold.log_map(anchor, targets)[:, None]
    moved = manifold.transport(anchor, demo_x[None], v)
    return manifold.exp_map(demo_x[None], c[None, :, None, None] * moved)


def _masked_le(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Log-Euclidean distances where ``mask`` (both SPD), NaN elsewhere."""
    out = np.full(mask.shape, np.nan)
    if mask.any():
        a, b = np.broadcast_arrays(a, b)
        out[mask] = manifold.log_euclidean(a[mask], b[mask])
    return out


def _masked_mean(values: np.ndarray) -> np.ndarray:
    finite = np.isfinite(values)
    count = finite.sum(axis=-1)
    total = np.where(finite, values, 0.0).sum(axis=-1)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _profile_metrics(
    X: np.ndarray,
    t: np.ndarray,
    reference: np.ndarray,
    goal_in_force: np.ndarray,
    ends: np.ndarray,
    space: SPDSpace,
    demo_step: float,
) -> dict[str, np.ndarray]:
    """The per-profile columns of the module docstring, for a batch ``X`` (B, T, m, m)."""
    spd = np.asarray(manifold.is_spd(X))
    eig = np.linalg.eigvalsh(np.where(np.isfinite(X), X, 0.0))
    lam = min_eigenvalues(X)
    lo, hi = space.min_eig * (1 - EIG_RTOL), space.max_eig * (1 + EIG_RTOL)
    valid = (eig[..., 0] >= lo) & (eig[..., -1] <= hi)
    first = np.argmax(~spd, axis=-1)
    left = ~spd.all(axis=-1)
    steps = _masked_le(X[:, 1:], X[:, :-1], spd[:, 1:] & spd[:, :-1])
    shape = _masked_le(X, reference, spd)
    dets = np.fmax.reduce(log_det(X), axis=-1)
    return {
        "non_spd_fraction": 1.0 - spd.mean(axis=-1),
        "left_cone": left,
        "first_non_spd_time": np.where(left, t[first] - t[0], np.nan),
        "min_eigenvalue": lam.min(axis=-1),
        "out_of_bounds_fraction": 1.0 - (valid & spd).mean(axis=-1),
        "swelling": dets - ends,
        "final_distance": _masked_le(X[:, -1], goal_in_force, spd[:, -1]),
        "max_step": np.fmax.reduce(steps, axis=-1),
        "max_step_ratio": np.fmax.reduce(steps, axis=-1) / demo_step,
        "shape_error_mean": _masked_mean(shape),
        "shape_error_max": np.fmax.reduce(shape, axis=-1),
    }


class _EnergyLog:
    """Wraps an environment and keeps ``info["energy_injected"]`` of every step,
    so a failed episode still tells what it injected before its invalid action."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.unwrapped = env.unwrapped
        self.energy: list[float] = []

    def reset(self, **kwargs: Any) -> Any:
        self.energy = []
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self.energy.append(float(out[4].get("energy_injected", np.nan)))
        return out


def _failure(message: str) -> str | None:
    """The kind of invalid action an environment error reports (None: not one)."""
    if "action must be positive definite" in message:
        return "not positive definite"
    if "action must have eigenvalues in" in message:
        return "eigenvalue out of bounds"
    return None


def _episode(env: _EnergyLog, policy: Any, seed: int, **kwargs: Any) -> dict[str, Any]:
    """One episode of ``run_episode``; an invalid action ends it and is reported.

    Any other error is raised: only the environment's action check ends an
    episode early.
    """
    failure = ""
    try:
        run_episode(env, policy, seed=seed, **kwargs)
    except ValueError as exc:
        kind = _failure(str(exc))
        if kind is None:
            raise
        failure = kind
    energy = np.asarray(env.energy)
    return {
        "episode_completed": failure == "",
        "episode_steps": int(energy.size),
        "episode_failure": failure,
        "energy_injected_total": float(energy.sum()) if energy.size else 0.0,
        "energy_injected_max": float(energy.max()) if energy.size else 0.0,
    }


def _make_env(demo: Any, settings: Settings, seed: int) -> tuple[_EnergyLog, int, SPDSpace]:
    """The episodes' environment, its reset seed, and the space the targets come from."""

    recorded, reset_seed = recording_environment(settings, seed)
    params = {
        **recorded,
        "min_stiffness": EPISODE_BOUNDS[0],
        "max_stiffness": EPISODE_BOUNDS[1],
        **settings.env_params,
    }
    space = SPDSpace(
        demo.dim,
        settings.env_params.get("min_stiffness", DEFAULT_MIN_STIFFNESS),
        settings.env_params.get("max_stiffness", DEFAULT_MAX_STIFFNESS),
    )
    env = make_env(dim=demo.dim, dt=float(demo.t[1] - demo.t[0]), n_steps=demo.n_samples,
                   **params)
    return _EnergyLog(env), reset_seed, space


def _profile_frame(method: str, condition: str, t: np.ndarray, X: np.ndarray) -> pd.DataFrame:
    columns: dict[str, Any] = {"method": method, "condition": condition,
                               "step": np.arange(t.size), "time": t}
    vecs = kernels.vec(0.5 * (X + np.swapaxes(X, -1, -2)))
    for k, name in enumerate(stiffness_columns(X.shape[-1])):
        columns[name] = vecs[:, k]
    columns["min_eigenvalue"] = min_eigenvalues(X)
    return pd.DataFrame(columns)


def _generalize_trial(
    ss: np.random.SeedSequence,
    *,
    settings: Settings,
    seed: int,
    method: str,
    n_goals: int,
    n_episodes: int,
) -> dict[str, pd.DataFrame]:
    demo = demonstration(settings, seed)
    policy = make_method(method, settings).fit(demo)
    env, env_seed, space = _make_env(demo, settings, seed)
    goals, starts = draw_targets(seed, n_goals, space)
    t, tau = demo.t, float(demo.t[-1] - demo.t[0])
    k = int(round(settings.switch_fraction * (demo.n_samples - 1)))
    if not 0 < k < demo.n_samples - 1:
        raise ValueError(
            f"settings.switch_fraction must put the switch inside the movement; found "
            f"{settings.switch_fraction!r}"
        )
    t_switch = float(t[k])
    demo_step = float(manifold.log_euclidean(demo.X[1:], demo.X[:-1]).max())
    start, goal = demo.X[0], demo.X[-1]
    paper = PAPER_GOAL if demo.dim == 2 else 20.0 * np.eye(demo.dim)
    rows, profiles = [], []
    try:
        for condition in CONDITIONS:
            new = starts if condition == "start" else np.concatenate([goals, paper[None]])
            cases = ["random"] * n_goals + ([] if condition == "start" else ["paper"])
            if not len(new):
                continue
            if condition == "goal":
                X = policy.reproduce(goal=new)
            elif condition == "switch":
                X = policy.reproduce(goal_switch=(t_switch, new))
            else:
                X = policy.reproduce(start=new)
            anchor = start if condition == "start" else goal
            ref = shape_reference(demo.X, anchor, new,
                                  _schedule(condition, policy, t, tau, k))
            in_force = np.broadcast_to(goal, new.shape) if condition == "start" else new
            end_points = [new, np.broadcast_to(goal, new.shape)] if condition == "start" else (
                [np.broadcast_to(start, new.shape), new]
                + ([np.broadcast_to(goal, new.shape)] if condition == "switch" else []))
            ends = np.max(np.stack([log_det(e) for e in end_points]), axis=0)
            metrics = _profile_metrics(X, t, ref, in_force, ends, space, demo_step)
            frame = pd.DataFrame({
                "method": method, "condition": condition, "case": cases,
                "target": np.r_[np.arange(n_goals), [-1] * (len(cases) - n_goals)].astype(int),
                "seed": seed, **metrics,
            })
            episode_rows = []
            for b, case in enumerate(cases):
                run = condition != "start" and (case == "paper" or b < n_episodes)
                if not run:
                    episode_rows.append({})
                    continue
                kwargs = ({"goal": new[b]} if condition == "goal"
                          else {"goal_switch": (t_switch, new[b])})
                episode_rows.append(_episode(env, policy, env_seed, **kwargs))
            frame = pd.concat([frame, pd.DataFrame(episode_rows, index=frame.index)], axis=1)
            rows.append(frame)
            if condition != "start":
                profiles.append(_profile_frame(method, condition, t, X[-1]))
    finally:
        env.env.close()
    table = pd.concat(rows, ignore_index=True)
    for column in ("episode_completed",):
        if column in table:
            table[column] = table[column].astype("boolean")
    for column in ("episode_steps",):
        if column in table:
            table[column] = table[column].astype("Int64")
    return {
        "summary": table,
        "profiles": pd.concat(profiles, ignore_index=True).assign(seed=seed),
    }


_SUMMARY_MEANS = (
    "non_spd_fraction", "out_of_bounds_fraction", "swelling", "final_distance",
    "max_step_ratio", "shape_error_mean",
)


def _summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per method and condition, over the random draws and the seeds."""
    rows = []
    random = table[table["case"] == "random"]
    for (method, condition), part in random.groupby(["method", "condition"], sort=False):
        row: dict[str, Any] = {
            "method": method, "label": registry.label(method), "condition": condition,
            "profiles": len(part),
            "left_cone_fraction": float(part["left_cone"].mean()),
            "within_bounds_fraction": float((part["out_of_bounds_fraction"] == 0).mean()),
        }
        for column in _SUMMARY_MEANS:
            values = part[column].to_numpy(dtype=float)
            row[column] = float(np.nanmean(values)) if np.isfinite(values).any() else np.nan
        row["min_eigenvalue"] = float(part["min_eigenvalue"].min())
        row["swelling_max"] = float(np.nanmax(part["swelling"])) if part["swelling"].notna().any() \
            else np.nan
        if "episode_completed" in part:
            ran = part["episode_completed"].notna()
            row["episodes"] = int(ran.sum())
            done = part.loc[ran, "episode_completed"].astype(bool)
            row["episodes_completed"] = int(done.sum())
            failures = part.loc[ran, "episode_failure"]
            row["episodes_not_positive_definite"] = int((failures == "not positive definite").sum())
            row["episodes_out_of_bounds"] = int((failures == "eigenvalue out of bounds").sum())
            row["energy_injected_total"] = float(part.loc[ran, "energy_injected_total"].mean()) \
                if ran.any() else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


_PAPER_COLUMNS = (
    "non_spd_fraction", "first_non_spd_time", "min_eigenvalue", "out_of_bounds_fraction",
    "swelling", "final_distance", "max_step_ratio", "shape_error_mean",
)


def _paper_case(table: pd.DataFrame) -> pd.DataFrame:
    """The paper's case (goal 20 I from the start and switched at mid-movement)."""
    part = table[table["case"] == "paper"]
    rows = []
    for (method, condition), group in part.groupby(["method", "condition"], sort=False):
        first = group.iloc[0]
        row: dict[str, Any] = {"method": method, "label": registry.label(method),
                               "condition": condition}
        for column in _PAPER_COLUMNS:
            row[column] = first[column]
        row["episodes_completed"] = f"{int(group['episode_completed'].astype(bool).sum())}/" \
            f"{len(group)}"
        row["episode_failure"] = first["episode_failure"] or "none"
        row["episode_steps"] = int(first["episode_steps"])
        row["energy_injected_total"] = float(group["energy_injected_total"].mean())
        rows.append(row)
    return pd.DataFrame(rows)


def generalize(
    settings: Settings | None = None,
    *,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    n_goals: int = 100,
    n_episodes: int | None = None,
    quick: bool = False,
) -> ExperimentResult:
    """New goals, new starts and mid-movement goal switches for the DMPs.

    See the module docstring for the conditions, the columns and the
    definition of the shape-preservation error. One trial per method and
    seed, each with its own :class:`numpy.random.SeedSequence`
    (:func:`evaluation.parallel.run_trials`); the draws of a seed are shared
    by all methods.

    Parameters
    ----------
    settings : Settings, optional
        ``demo_params``, ``env_params``, ``dmp_params`` (for every DMP) and
        ``switch_fraction`` are used.
    methods : sequence of str, optional
        Registered method names; the four DMPs by default. Methods without a
        goal to adapt (``supports_goal_switching`` False) are left out and
        named in the notes.
    seeds : sequence of int
    n_jobs, backend, scheduler, progress
        As in :func:`evaluation.parallel.run_trials`.
    n_goals : int
        New goals, and new starts, per seed (N = 100 by default; >= 1).
    n_episodes : int, optional
        Draws per condition also run in the environment (besides the paper's
        case): 5 by default, 1 with ``quick`` (an episode costs as much as
        about 50 reproductions of a batch of 100).
    quick : bool
        10 goals, 1 episode per condition, as a smoke test (a few seconds);
        explicit ``n_goals`` / ``n_episodes`` win.

    Returns
    -------
    ExperimentResult
        ``tables``: ``generalize`` (one row per method x seed x condition x
        target), ``generalize_profiles`` (the paper's case, per method and
        condition: Mandel stiffness and smallest eigenvalue per sample);
        ``summary``: ``generalize_summary`` (per method and condition over
        the random draws) and ``generalize_paper_case``.

    Raises
    ------
    ValueError
        On ``n_goals`` < 1, a negative ``n_episodes``, an unknown method or no
        method that can adapt its goal.
    """
    settings = settings or Settings.default()
    if quick and n_goals == 100:
        n_goals = 10
    if n_episodes is None:
        n_episodes = 1 if quick else 5
    n_goals = positive_int(n_goals, "n_goals")
    n_episodes = positive_int(n_episodes, "n_episodes", minimum=0)
    chosen = list(DEFAULT_METHODS if methods is None else methods)
    if len(set(chosen)) != len(chosen):
        raise ValueError(f"methods must be distinct; found {chosen}")
    adaptable = [m for m in chosen if make_method(m, settings).supports_goal_switching]
    skipped = [m for m in chosen if m not in adaptable]
    if not adaptable:
        raise ValueError(
            f"generalize needs a method that can adapt its goal (supports_goal_switching); "
            f"found only {skipped}"
        )
    results = run_methods(
        "generalize", _generalize_trial, adaptable, seeds,
        {"settings": settings, "n_goals": int(n_goals), "n_episodes": int(n_episodes)},
        n_jobs=n_jobs, backend=backend, scheduler=scheduler, progress=progress,
    )
    out = ExperimentResult("generalize")
    out.tables["generalize"] = pd.concat([r["summary"] for r in results], ignore_index=True)
    out.tables["generalize_profiles"] = pd.concat(
        [r["profiles"] for r in results if r["profiles"]["seed"].iloc[0] == seeds[0]],
        ignore_index=True,
    )
    out.summary["generalize_summary"] = _summary(out.tables["generalize"])
    out.summary["generalize_paper_case"] = _paper_case(out.tables["generalize"])
    skip = f"; left out (no goal to adapt): {', '.join(skipped)}" if skipped else ""
    out.notes["generalize_summary"] = (
        f"{n_goals} new goals and {n_goals} new starts per seed from the action space "
        f"(eigenvalues log-uniform in the environment's bounds, random orientation), "
        f"{len(seeds)} seed(s); means over draws and seeds; left_cone_fraction = profiles "
        f"with a non-SPD sample; episodes: the first {n_episodes} draws of goal and switch "
        f"per seed, run in the environment{skip}"
    )
    out.notes["generalize_paper_case"] = (
        "the paper's demonstration (400 and 100 N/m rotating by 90 degrees) sent to the goal "
        "20 I N/m from the start (goal) and at mid-movement (switch); times in s from the "
        f"start; episodes over {len(seeds)} seed(s) of the environment's force"
    )
    return out

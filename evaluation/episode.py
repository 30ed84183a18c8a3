"""Running a policy in the Gymnasium environment through its online interface."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from spd_envs import manifold

__all__ = ["ENV_ID", "control_period", "make_env", "run_episode", "stiffness_columns"]

#: The environment of the experiments.
ENV_ID = "spd_envs/MassSpringDamper-v0"


def stiffness_columns(m: int) -> list[str]:
    """Names of the Mandel coordinates of an ``m x m`` stiffness: ``stiffness_mandel_0`` ...

    The order is :func:`spd_envs.manifold.vec`'s (docs/conventions.md, "Mandel
    vectorization"): the diagonal first, then sqrt(2) times each superdiagonal in turn.
    """
    return [f"stiffness_mandel_{k}" for k in range(m * (m + 1) // 2)]


def make_env(*, dim: int, dt: float, n_steps: int, **kwargs: Any) -> Any:
    """``gym.make(ENV_ID, ...)`` with the matrix size, control period and horizon.

    The horizon is both the environment's ``horizon`` and the ``TimeLimit``'s
    ``max_episode_steps`` (the env card asks for both).

    Keyword arguments the environment does not take are an error (from
    Gymnasium), so a typo in ``Settings.env_params`` is not ignored.
    """

    return gym.make(
        ENV_ID, dim=dim, dt=dt, horizon=n_steps, max_episode_steps=n_steps, **kwargs
    )


def control_period(env: Any) -> float:
    """The environment's control period in seconds (``env.unwrapped.dt``)."""
    dt = getattr(env.unwrapped, "dt", None)
    if dt is None or not np.isfinite(dt) or dt <= 0:
        raise ValueError(
            f"env must expose its control period as a positive env.unwrapped.dt; found {dt!r}"
        )
    return float(dt)


def _motion(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and external force of the mass from the observation.

    The environment's observation is ``[position (d), velocity (d), force (d),
    normalized time]`` (its env card).
    """
    obs = np.asarray(obs, dtype=np.float64).ravel()
    d = (obs.size - 1) // 3
    if obs.size != 3 * d + 1 or d < 1:
        raise ValueError(
            "env observations must be [position, velocity, force, normalized time] "
            f"(3 d + 1 values); found {obs.size} values"
        )
    return obs[:d], obs[d : 2 * d], obs[2 * d : 3 * d]


def run_episode(
    env: Any,
    policy: Any,
    *,
    seed: int,
    goal: ArrayLike | None = None,
    goal_switch: tuple[float, ArrayLike] | None = None,
    n_steps: int | None = None,
) -> pd.DataFrame:
    """Run ``policy`` in ``env`` for one episode and tabulate it.

    The policy is driven through its online interface:
    ``policy.reset(dt=env dt, goal=goal)``, then one ``policy.act(observation)``
    per control period, whose stiffness is the action of ``env.step``. With
    ``goal_switch=(t_switch, new_goal)``, ``policy.set_goal(new_goal)`` is called
    before the first step whose time is at or after ``t_switch``, which is how
    ``policy.reproduce(goal_switch=...)`` switches too.

    Parameters
    ----------
    env : gymnasium.Env
        The mass-spring-damper (:func:`make_env`), or anything with its
        observation layout and ``unwrapped.dt``.
    policy : methods.Policy
        A fitted policy.
    seed : int
        Seed of ``env.reset`` (the external force profile).
    goal : array_like, shape (m, m), optional
        Goal of the rollout, for policies that have one.
    goal_switch : (float, array_like), optional
        Switch the goal at this time to this matrix.
    n_steps : int, optional
        Stop after this many steps; by default at the end of the episode
        (truncation by the environment's time limit, or termination).

    Returns
    -------
    pandas.DataFrame
        One row per control period ``k``: ``step``, ``time`` (``k dt``, when the
        stiffness is applied), ``stiffness_mandel_*`` (Mandel coordinates of the
        action, see :func:`stiffness_columns`), ``position_*``, ``velocity_*``,
        ``force_*`` (the state observed when the stiffness is chosen),
        ``reward`` and ``energy_injected`` (returned by that step).
    """
    if goal_switch is not None:
        try:
            t_switch, new_goal = goal_switch
            t_switch = float(t_switch)
        except (TypeError, ValueError):
            raise ValueError(
                f"goal_switch must be a pair (t_switch, new_goal); found {goal_switch!r}"
            ) from None
        if not np.isfinite(t_switch):
            raise ValueError(f"goal_switch[0] (t_switch) must be a finite time; found {t_switch}")
        if not getattr(policy, "supports_goal_switching", False):
            policy.set_goal(new_goal)  # raises the policy's own explanation
        new_goal = np.asarray(new_goal, dtype=np.float64)
    if n_steps is not None and (int(n_steps) != n_steps or n_steps < 1):
        raise ValueError(f"n_steps must be a positive integer; found {n_steps!r}")
    dt = control_period(env)
    obs, _ = env.reset(seed=seed)
    policy.reset(dt=dt, goal=goal)
    switched = goal_switch is None
    rows: dict[str, list] = {"stiffness": [], "position": [], "velocity": [], "force": []}
    rewards: list[float] = []
    energy: list[float] = []
    k = 0
    while n_steps is None or k < n_steps:
        time = k * dt
        # Exactly the rule of reproduce(): the first grid time >= t_switch.
        if not switched and time >= t_switch:
            policy.set_goal(new_goal)
            switched = True
        stiffness = np.asarray(policy.act(obs), dtype=np.float64)
        position, velocity, force = _motion(obs)
        obs, reward, terminated, truncated, info = env.step(stiffness)
        rows["stiffness"].append(manifold.vec(stiffness))
        rows["position"].append(position)
        rows["velocity"].append(velocity)
        rows["force"].append(force)
        rewards.append(float(reward))
        energy.append(float(info.get("energy_injected", np.nan)))
        k += 1
        if terminated or truncated:
            break
    columns: dict[str, Any] = {"step": np.arange(k), "time": dt * np.arange(k)}
    for label, values in rows.items():
        arr = np.asarray(values)
        names = (
            stiffness_columns(int(round((np.sqrt(8 * arr.shape[1] + 1) - 1) / 2)))
            if label == "stiffness"
            else [f"{label}_{i}" for i in range(arr.shape[1])]
        )
        for i, name in enumerate(names):
            columns[name] = arr[:, i]
    columns["reward"] = np.asarray(rewards)
    columns["energy_injected"] = np.asarray(energy)
    return pd.DataFrame(columns)

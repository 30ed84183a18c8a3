"""Step time of the mass-spring-damper: ``python -m evaluation.bench.env [--repeats N]``.

Prints the median over repeats of the time per ``step`` (one 400-step episode
per repeat, reset excluded) for the raw environment, the ``gym.make`` stack
(``TimeLimit``, ``OrderEnforcing``, ``PassiveEnvChecker``), the
``TangentAction`` wrapper, a reference profile reward and the 3-DoF variant.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

from evaluation.bench import one_option_main
from evaluation.timing import Timing, time_call
from spd_envs import ENV_ID, MassSpringDamperEnv
from spd_envs.mass_spring_damper.demos import rotating_stiffness
from spd_envs.wrappers import TangentAction

__all__ = ["benchmark_env", "main", "time_steps"]


def time_steps(
    env: gym.Env, actions: np.ndarray, *, repeats: int = 15, warmup: int = 1, seed: int = 0
) -> Timing:
    """Seconds per ``step`` over episodes: one episode of ``actions`` per repeat.

    Each episode starts from an untimed ``env.reset(seed=seed)``
    (:func:`evaluation.timing.time_call` with ``setup``); the times are those
    of the whole episode divided by its number of steps.

    Parameters
    ----------
    env : gymnasium.Env
    actions : ndarray, shape (T, ...)
        Actions of one episode, stepped in order.
    repeats : int
        Timed episodes.
    warmup : int
        Untimed episodes before them.
    seed : int
        Seed of every reset.

    Returns
    -------
    Timing
        In seconds per step.
    """
    n = len(actions)

    def episode() -> None:
        for action in actions:
            env.step(action)

    per_episode = time_call(episode, repeat=repeats, warmup=warmup,
                            setup=lambda: env.reset(seed=seed))
    return Timing(
        median=per_episode.median / n, min=per_episode.min / n, max=per_episode.max / n,
        q1=per_episode.q1 / n, q3=per_episode.q3 / n, repeat=per_episode.repeat,
        warmup=per_episode.warmup, number=n,
        times=tuple(x / n for x in per_episode.times),
    )


def benchmark_env(repeats: int = 15, print_fn: Callable[[str], None] = print) -> dict[str, float]:
    """Print and return the median step time in microseconds of each configuration."""
    demo = rotating_stiffness()
    n = demo.n_samples
    rng = np.random.default_rng(0)
    cases: dict[str, tuple[gym.Env, np.ndarray]] = {
        "raw 2-DoF, demo stiffness": (MassSpringDamperEnv(), demo.X),
        "gym.make 2-DoF": (gym.make(ENV_ID), demo.X),
        "raw 2-DoF, reference reward": (MassSpringDamperEnv(reference=demo), demo.X),
        "TangentAction 2-DoF": (
            TangentAction(MassSpringDamperEnv()),
            rng.uniform(-1.0, 1.0, (n, 3)),
        ),
    }
    env3 = MassSpringDamperEnv(dim=3)
    env3.action_space.seed(0)
    cases["raw 3-DoF, random stiffness"] = (
        env3,
        np.array([env3.action_space.sample() for _ in range(n)]),
    )
    results = {}
    print_fn(f"median time per step over {repeats} episodes of {n} steps")
    for name, (env, actions) in cases.items():
        results[name] = 1e6 * time_steps(env, actions, repeats=repeats).median
        print_fn(f"  {name:<32s} {results[name]:8.1f} us")
        env.close()
    return results


main = one_option_main(benchmark_env, "evaluation.bench.env", __doc__, "repeats", 15,
                       "timed episodes per case")


if __name__ == "__main__":
    raise SystemExit(main())

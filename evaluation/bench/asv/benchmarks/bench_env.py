"""``bench_env`` and ``bench_vector_env`` of ``spd-eval bench``: the environment's step."""

from __future__ import annotations

import gymnasium as gym

from evaluation.bench.study import BenchConfig, _demo
from evaluation.bench.vector_env import _batch_env
from spd_envs import ENV_ID, MassSpringDamperEnv

from .bench_methods import _CPUTimed

CFG = BenchConfig()


class EnvStep(_CPUTimed):
    """One episode of ``env_steps`` steps (the table reports seconds per step)."""

    params = [["raw 2-DoF", "gym.make 2-DoF"]]
    param_names = ["case"]

    def setup(self, case: str) -> None:
        self.actions = _demo(CFG, n_samples=CFG.env_steps).X
        if case == "raw 2-DoF":
            self.env = MassSpringDamperEnv(horizon=CFG.env_steps)
        else:
            self.env = gym.make(ENV_ID, horizon=CFG.env_steps, max_episode_steps=CFG.env_steps)

    def teardown(self, case: str) -> None:
        self.env.close()

    def time_episode(self, case: str) -> None:
        self.env.reset(seed=0)
        for action in self.actions:
            self.env.step(action)


class VectorEnvStep(_CPUTimed):
    """A new stiffness batch per step for N environments, native vector env and ``sync``.

    The cases of :func:`evaluation.bench.vector_env.steps_per_second`:
    ``vector_steps`` steps natively vectorized, a tenth of them with ``sync``.
    """

    params = [list(CFG.vector_envs), ["vector_entry_point", "sync"]]
    param_names = ["num_envs", "mode"]
    timeout = 300

    def setup(self, num_envs: int, mode: str) -> None:
        steps = CFG.vector_steps if mode == "vector_entry_point" else CFG.vector_steps // 10
        self.env, self.actions = _batch_env(mode, num_envs, steps, varying=True)

    def teardown(self, num_envs: int, mode: str) -> None:
        self.env.close()

    def time_steps(self, num_envs: int, mode: str) -> None:
        for action in self.actions:
            self.env.step(action)

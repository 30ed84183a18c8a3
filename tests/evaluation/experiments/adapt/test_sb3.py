"""stable-baselines3 through SpectralAction (skipped without the rl extra)."""

import numpy as np
import pytest

pytestmark = [pytest.mark.integration, pytest.mark.docs]

sb3 = pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")


def test_sb3_check_env_and_a_few_ppo_steps():
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env

    import spd_envs
    from spd_envs.wrappers import SpectralAction

    env = SpectralAction(gym.make(spd_envs.ENV_ID, dtype=np.float32), dtype=np.float32)
    with _no_warning():
        check_env(env, warn=True)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    obs, reward, terminated, truncated, info = env.step(np.clip(action, -1.0, 1.0))
    assert obs.dtype == np.float32 and np.isfinite(reward)


def test_readme_snippet_runs():
    # the five lines of the README, with a small budget
    import gymnasium as gym
    from stable_baselines3 import PPO

    import spd_envs
    from spd_envs.wrappers import SpectralAction

    env = SpectralAction(gym.make(spd_envs.ENV_ID, dtype=np.float32), dtype=np.float32)
    model = PPO("MlpPolicy", env, seed=0, n_steps=64, batch_size=32, device="cpu").learn(128)
    obs, _ = env.reset(seed=0)
    stiffness = env.action(np.clip(model.predict(obs, deterministic=True)[0], -1, 1))
    assert env.unwrapped.action_space.contains(stiffness)


class _no_warning:
    """Fail on any warning (SB3's check_env warns about float64 spaces, unbounded Boxes...)."""

    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("error")

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)

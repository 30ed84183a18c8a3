"""
The environment, with an action wrapper
=======================================

``spd_envs/MassSpringDamper-v0`` is a Gymnasium environment whose action is a 2x2
stiffness matrix (an :class:`~spd_envs.SPDSpace`). ``SpectralAction`` turns it into
a ``Box(-1, 1, (3,))`` in which every point is a valid stiffness, the form a
reinforcement-learning library expects. Below, the imitated SPD-DMP runs in the
environment, then a random agent through the wrapper; last, the vectorized form
steps 64 masses in one call.
"""

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np

import methods
import spd_envs  # noqa: F401  (registers spd_envs/MassSpringDamper-v0)
from spd_envs.demos import rotating_stiffness
from spd_envs.wrappers import SpectralAction

demo = rotating_stiffness()
dmp = methods.make("spd-dmp").fit(demo)


def episode(env, act, seed=0):
    obs, info = env.reset(seed=seed)
    positions, total = [], 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        positions.append(env.unwrapped.position.copy())
        total += reward
        if terminated or truncated:
            return np.array(positions), total


env = gym.make("spd_envs/MassSpringDamper-v0")
dmp.reset(dt=0.01)
imitated, r_imitated = episode(env, dmp.act)

wrapped = SpectralAction(gym.make("spd_envs/MassSpringDamper-v0"))
wrapped.action_space.seed(0)
print(wrapped.action_space)
random_agent, r_random = episode(wrapped, lambda obs: wrapped.action_space.sample())
print(f"return: imitated SPD-DMP {r_imitated:.1f}, random SpectralAction agent {r_random:.1f}")

# The default reward charges both the deflection and the stiffness spent on it.
t = 0.01 * np.arange(1, len(imitated) + 1)
fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(t, 100 * np.linalg.norm(imitated, axis=1), label=f"SPD-DMP (return {r_imitated:.0f})")
ax.plot(t, 100 * np.linalg.norm(random_agent, axis=1), alpha=0.8,
        label=f"random agent (return {r_random:.0f})")
ax.set(xlabel="t (s)", ylabel="deflection (cm)", title="Deflection of the mass from rest")
ax.legend(fontsize="small")
fig.tight_layout()
plt.show()

# %%
# The vectorized environment: its ``action_space`` is a batch of the SPDSpace,
# whose ``sample()`` is one ``(N, 2, 2)`` array.
envs = gym.make_vec("spd_envs/MassSpringDamper-v0", num_envs=64,
                    vectorization_mode="vector_entry_point")
envs.action_space.seed(0)
obs, info = envs.reset(seed=0)
actions = envs.action_space.sample()
obs, reward, terminated, truncated, info = envs.step(actions)
print(envs.single_action_space, actions.shape, reward.shape)

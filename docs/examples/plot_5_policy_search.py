"""
Policy search on the SPD-DMP
============================

The imitated stiffness skill meets a disturbance the demonstration never saw: 30 N
RMS along x, 5 N across. PI^BB searches the DMP's forcing-term weights, in whitened
coordinates so that one exploration scale fits every weight; every explored profile
is SPD and inside the stiffness bounds by construction. The population is
reproduced in one batched call and evaluated in the vectorized environment. (The
``adapt`` experiment, ``spd-eval adapt``, runs this with 100 iterations, 3 seeds,
CMA-ES and the references.)
"""

import matplotlib.pyplot as plt
import numpy as np

from evaluation.adapt import DirectionalForce
from methods import SPDDMP
from methods.policy_search import DMPParameters, evaluate_profiles, pibb
from spd_envs.demos import rotating_stiffness

demo = rotating_stiffness()
env_kwargs = {"force": DirectionalForce((3.0, 0.5)), "dt": 0.01, "horizon": len(demo.t)}
params = DMPParameters(SPDDMP().fit(demo), bounds=(10.0, 1000.0))
rng = np.random.default_rng(0)


def evaluate(thetas):
    seeds = rng.integers(0, 2**31, 2)  # fresh training episodes, shared by the population
    return evaluate_profiles(params.rollout(thetas), seeds, env_kwargs)["return"]


result = pibb(evaluate, params.theta0, sigma=0.3, population=10, iterations=25, seed=0)

held_out = [10**9 + i for i in range(16)]  # episodes the search never saw
before = evaluate_profiles(params.rollout(params.theta0[None]), held_out, env_kwargs)["return"][0]
after = evaluate_profiles(params.rollout(result.theta[None]), held_out, env_kwargs)["return"][0]
print(f"held-out return: imitated {before:.0f}, after 25 iterations {after:.0f}")

# %%
fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(np.arange(1, len(result.returns) + 1), result.returns, label="PI^BB (training episodes)")
ax.axhline(before, color="0.5", ls="--", label="imitated (held out)")
ax.axhline(after, color="C2", ls="--", label="adapted (held out)")
ax.set(xlabel="iteration", ylabel="return", title="Policy search on the SPD-DMP")
ax.legend()
fig.tight_layout()
plt.show()

"""
Switch the goal during the movement
===================================

A DMP can be sent to a new goal while it runs. Here the learned skill is switched at
t = 2 s to a soft isotropic goal, 20 I N/m, the paper's case against entry-wise
DMPs: the SPD-DMP stays SPD, the Euclidean DMP (one classical DMP per matrix entry)
leaves the cone, its smallest eigenvalue going negative.
"""

import matplotlib.pyplot as plt
import numpy as np

import methods
from spd_envs.demos import rotating_stiffness

demo = rotating_stiffness()
soft_goal = 20.0 * np.eye(2)

fig, ax = plt.subplots(figsize=(7, 3.5))
for name, color in [("spd-dmp", "C0"), ("euclidean-dmp", "C3")]:
    policy = methods.make(name).fit(demo)
    K = policy.reproduce(goal_switch=(2.0, soft_goal))
    smallest = np.linalg.eigvalsh(K)[:, 0]
    print(f"{methods.label(name)}: smallest eigenvalue {smallest.min():.1f} N/m")
    ax.plot(demo.t, smallest, color=color, label=methods.label(name))
ax.axhline(0.0, color="k", lw=0.8)
ax.axvline(2.0, color="0.5", ls=":", label="goal switch")
ax.set(xlabel="t (s)", ylabel="smallest eigenvalue (N/m)",
       title="Switched to 20 I at t = 2 s")
ax.legend()
fig.tight_layout()
plt.show()

# %%
# The same switch online: ``set_goal`` during a rollout gives the profile that
# ``reproduce(goal_switch=...)`` gives.
policy = methods.make("spd-dmp").fit(demo)
policy.reset(dt=0.01)
online = []
for k in range(len(demo.t)):
    if demo.t[k] >= 2.0 and k == int(np.searchsorted(demo.t, 2.0)):
        policy.set_goal(soft_goal)
    online.append(policy.act())
offline = policy.reproduce(goal_switch=(2.0, soft_goal))
print("online vs offline, max difference:", np.abs(np.array(online) - offline).max())

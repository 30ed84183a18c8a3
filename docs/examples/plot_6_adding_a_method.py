"""
Add a method
============

A method is a :class:`methods.Policy` subclass registered under a name; once
registered it is in every experiment and in ``spd-eval --methods``. This one moves
from the demonstrated start to the demonstrated goal along the affine-invariant
geodesic with a minimum-jerk timing; ``reset`` and ``act`` play the profile one
control period at a time. It does not switch goals, to keep it short: the *Adding a
method* page has the full version, with goal switching and an entry point.
"""

import matplotlib.pyplot as plt
import numpy as np

import methods
from methods import Policy, as_demonstrations
from spd_envs import manifold
from spd_envs.demos import rotating_stiffness


class GeodesicPolicy(Policy):
    _fitted_attributes = ("t_", "start_", "goal_")

    def __init__(self, min_jerk: bool = True) -> None:
        self.min_jerk = min_jerk

    def fit(self, demos):
        demo = as_demonstrations(demos)[0]
        self.t_, self.start_, self.goal_ = demo.t.copy(), demo.X[0].copy(), demo.X[-1].copy()
        return self

    def reproduce(self, t=None, *, goal=None, goal_switch=None):
        self._check_fitted()
        if goal_switch is not None:
            raise methods.GoalSwitchingNotSupported("GeodesicPolicy does not switch goals")
        t = self.t_ if t is None else np.asarray(t, dtype=float)
        u = np.clip((t - t[0]) / (self.t_[-1] - self.t_[0]), 0.0, 1.0)
        s = u**3 * (10 - 15 * u + 6 * u**2) if self.min_jerk else u
        return manifold.geodesic(self.start_, self.goal_ if goal is None else goal, s)

    def reset(self, *, dt, goal=None):
        self._check_fitted()
        grid = np.arange(self.t_[0], self.t_[-1] + dt / 2, dt)
        self._profile, self._k = self.reproduce(grid, goal=goal), 0

    def act(self, observation=None):
        self._k += 1
        return self._profile[min(self._k - 1, len(self._profile) - 1)]


methods.register("geodesic", GeodesicPolicy, label="Geodesic, minimum jerk")
print("registered last:", methods.available()[-2:])

# %%
# Beside SPD-DMP on the paper's demonstration. The demonstration rotates a diagonal
# stiffness into another diagonal one; the geodesic between two diagonal matrices
# stays diagonal (``K_xy = 0``): it trades one axis for the other instead of
# rotating, which is what the DMP learns from the demonstration and the geodesic
# cannot.
demo = rotating_stiffness()
fig, ax = plt.subplots(figsize=(7, 3.5))
for (i, j), style in [((0, 0), "-"), ((0, 1), "--")]:
    ax.plot(demo.t, demo.X[:, i, j], style, color="0.75", lw=4)
    for name, color in [("geodesic", "C1"), ("spd-dmp", "C0")]:
        X = methods.make(name).fit(demo).reproduce()
        error = manifold.log_euclidean(X, demo.X).mean()
        label = f"{methods.label(name)} (error {error:.2g})" if (i, j) == (0, 0) else None
        ax.plot(demo.t, X[:, i, j], style, color=color, lw=1.2, label=label)
ax.plot([], [], color="0.75", lw=4, label="demonstration")
ax.set(xlabel="t (s)", ylabel="K_xx (solid), K_xy (dashed), N/m",
       title="A registered method beside SPD-DMP")
ax.legend(fontsize="small")
fig.tight_layout()
plt.show()

"""
Learn and reproduce a stiffness skill
=====================================

The paper's demonstration is a stiffness profile that rotates its stiff axis by 90
degrees over 4 s (eigenvalues 400 and 100 N/m), recorded by running the
mass-spring-damper. An SPD-DMP learns it from that single demonstration and
reproduces it; every reproduced sample is SPD by construction, because the DMP
integrates on the manifold (Log/Exp maps at the goal).
"""

import matplotlib.pyplot as plt
import numpy as np

import methods
from evaluation.plots import draw_ellipses
from spd_envs import manifold as mf
from spd_envs.demos import rotating_stiffness

demo = rotating_stiffness()  # 400 samples, dt = 0.01 s
dmp = methods.make("spd-dmp").fit(demo)
K = dmp.reproduce()  # (400, 2, 2) on the demonstration's grid

error = mf.log_euclidean(K, demo.X)
print(f"Log-Euclidean distance to the demonstration: mean {error.mean():.2e}, "
      f"max {error.max():.2e}")

# %%
# The stiffness ellipses along time: demonstration and reproduction coincide.
fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), height_ratios=(1.2, 1))
every = slice(0, None, 40)
centers = np.column_stack([demo.t[every], np.zeros(len(demo.t[every]))])
draw_ellipses(ax, centers, demo.X[every], scale=0.0008, color="0.6", lw=3, label="demonstration")
draw_ellipses(ax, centers, K[every], scale=0.0008, color="C0", lw=1.2, label="SPD-DMP")
ax.set(xlim=(-0.5, 4.5), ylim=(-0.45, 0.45), aspect="equal", xlabel="t (s)", yticks=[])
ax.legend(loc="upper right", ncols=2, fontsize="small")
ax.set_title("Stiffness ellipses (axes proportional to the eigenvalues)")

eigenvalues = np.linalg.eigvalsh(K)
ax2.plot(demo.t, np.linalg.eigvalsh(demo.X), color="0.6", lw=3)
ax2.plot(demo.t, eigenvalues, color="C0", lw=1.2)
ax2.set(xlabel="t (s)", ylabel="eigenvalues (N/m)")
fig.tight_layout()
plt.show()

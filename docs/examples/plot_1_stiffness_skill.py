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
# The stiffness ellipses along time (each axis proportional to an eigenvalue), and
# the matrix entries: demonstration (thick, grey) and reproduction coincide.
fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), height_ratios=(1, 1.2))
every = slice(0, None, 40)
centers = np.column_stack([demo.t[every], np.zeros(len(demo.t[every]))])
draw_ellipses(ax, centers, demo.X[every], scale=0.0004, color="0.75", lw=4, label="demonstration")
draw_ellipses(ax, centers, K[every], scale=0.0004, color="C0", lw=1.2, label="SPD-DMP")
ax.set(xlim=(-0.3, 4.3), ylim=(-0.25, 0.25), aspect="equal", xlabel="t (s)", yticks=[])
ax.legend(loc="upper center", ncols=2, fontsize="small", bbox_to_anchor=(0.5, 1.35))

for (i, j), name in [((0, 0), "K_xx"), ((1, 1), "K_yy"), ((0, 1), "K_xy")]:
    ax2.plot(demo.t, demo.X[:, i, j], color="0.75", lw=4)
    ax2.plot(demo.t, K[:, i, j], lw=1.2, label=name)
ax2.set(xlabel="t (s)", ylabel="stiffness (N/m)")
ax2.legend(fontsize="small", ncols=3)
fig.tight_layout()
plt.show()

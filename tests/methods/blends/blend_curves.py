"""The curves both blends' tests use: a base curve in whitened coordinates at GOAL."""

import numpy as np

from spd_envs import Demonstration
from spd_envs.manifold import exp_map, mat, random_spd, sqrtm

GOAL = random_spd(2, rng=21, cond=3.0, scale=4.0)
U = np.linspace(0.0, 1.0, 150)
BASE = np.stack([np.cos(2 * U) * (1 - U), np.sin(3 * U) * (1 - U), 0.5 * (1 - U) ** 2], 1)


def demo_of(y):
    """The demonstration whose whitened coordinates at GOAL are the rows of ``y``."""
    root = sqrtm(GOAL)
    return Demonstration(t=0.02 * np.arange(U.size), X=exp_map(GOAL, root @ mat(y) @ root))


def rotation(angle):
    """The rotation by ``angle`` of the first two coordinates."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

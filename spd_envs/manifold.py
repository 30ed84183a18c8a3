"""The SPD geometry, :mod:`spd_envs.geometry`, under its public import path.

``from spd_envs import manifold`` (or ``from spd_envs.manifold import
log_map``) gives every public function of the geometry; see
:mod:`spd_envs.geometry` for what each one does and where it lives.
"""

from spd_envs.geometry import *  # noqa: F403 - the public names, listed in __all__
from spd_envs.geometry import __all__  # noqa: F401

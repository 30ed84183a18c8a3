"""SPD geometry (:mod:`spd_envs.geometry`, imported as :mod:`spd_envs.manifold`) and
Gymnasium environments with SPD stiffness actions (:mod:`spd_envs.mass_spring_damper`).

Importing the package registers ``spd_envs/MassSpringDamper-v0`` (and, with the
``robot`` extra, the Panda contact tasks ``spd_envs/PandaSurfaceSlide-v0`` and
``spd_envs/PandaPegInHole-v0``)::

    import gymnasium as gym
    import spd_envs

    env = gym.make("spd_envs/MassSpringDamper-v0")

or, without the import, ``gym.make("spd_envs:spd_envs/MassSpringDamper-v0")``.
"""

import sys

from gymnasium.envs.registration import register, registry

from spd_envs import manifold, wrappers
from spd_envs._version import __version__
from spd_envs.demonstration import Demonstration
from spd_envs.mass_spring_damper import MassSpringDamperEnv, demos, energy_tank, forces, vector_env
from spd_envs.spaces import SPDSpace

# The modules of the mass-spring-damper family under their old paths
# (``from spd_envs.forces import ...``): the same module objects, not copies.
for _module in (demos, energy_tank, forces, vector_env):
    sys.modules[f"{__name__}.{_module.__name__.rsplit('.', 1)[-1]}"] = _module
del _module

__all__ = [
    "Demonstration",
    "MassSpringDamperEnv",
    "SPDSpace",
    "demos",
    "forces",
    "manifold",
    "wrappers",
    "__version__",
]

ENV_ID = "spd_envs/MassSpringDamper-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="spd_envs.mass_spring_damper:MassSpringDamperEnv",
        vector_entry_point="spd_envs.mass_spring_damper:MassSpringDamperVectorEnv",
    )

# The Panda contact tasks (need the robot extra; imported only when made).
ROBOT_ENV_IDS = {
    "spd_envs/PandaSurfaceSlide-v0": "spd_envs.robot.surface_slide:PandaSurfaceSlideEnv",
    "spd_envs/PandaPegInHole-v0": "spd_envs.robot.peg_in_hole:PandaPegInHoleEnv",
}
for _id, _entry in ROBOT_ENV_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry)

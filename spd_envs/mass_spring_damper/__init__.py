"""The mass-spring-damper environment family: a point mass whose action is a full
SPD stiffness matrix (the robot side of the paper's first experiment).

- :mod:`~spd_envs.mass_spring_damper.env`: :class:`MassSpringDamperEnv`, the
  Gymnasium environment ``spd_envs/MassSpringDamper-v0``, and :func:`msd_step`;
- :mod:`~spd_envs.mass_spring_damper.vector_env`: :class:`MassSpringDamperVectorEnv`,
  N masses stepped by one numpy call (``gym.make_vec``);
- :mod:`~spd_envs.mass_spring_damper.integrator`: the exact zero-order-hold
  step, scalar and batched side by side;
- :mod:`~spd_envs.mass_spring_damper.forces`: the external force profiles;
- :mod:`~spd_envs.mass_spring_damper.energy_tank`: the energy-tank passivity wrapper;
- :mod:`~spd_envs.mass_spring_damper.demos`: the demonstrations of the paper's experiments.

The modules' old paths (``spd_envs.vector_env``, ``spd_envs.forces``,
``spd_envs.energy_tank``, ``spd_envs.demos``) still import them.
"""

from spd_envs.mass_spring_damper.env import (
    DEFAULT_DT,
    DEFAULT_HORIZON,
    DEFAULT_MAX_STIFFNESS,
    DEFAULT_MIN_STIFFNESS,
    MAX_EPISODE_MEMORY,
    MassSpringDamperEnv,
    msd_step,
)
from spd_envs.mass_spring_damper.integrator import (
    batched_mode_coefficients,
    zoh_modal_coefficients,
)
from spd_envs.mass_spring_damper.vector_env import MassSpringDamperVectorEnv

__all__ = [
    "MassSpringDamperEnv",
    "MassSpringDamperVectorEnv",
    "msd_step",
    "zoh_modal_coefficients",
    "batched_mode_coefficients",
    "DEFAULT_DT",
    "DEFAULT_HORIZON",
    "DEFAULT_MIN_STIFFNESS",
    "DEFAULT_MAX_STIFFNESS",
    "MAX_EPISODE_MEMORY",
]

"""The Franka Emika Panda in MuJoCo: model, kinematics, impedance control, contact tasks.

Needs the ``robot`` extra (``python -m pip install ".[robot]"`` from the clone, MuJoCo 3.3).

- ``assets/panda.xml``: a mesh-free Panda written from MuJoCo Menagerie's
  published kinematic and inertial parameters (Apache-2.0), torque motors.
- :mod:`spd_envs.robot.kinematics`: tip pose, Jacobians, mass matrix, bias
  forces, Cartesian inertia, damped pseudo-inverses.
- :mod:`spd_envs.robot.manipulability`: manipulability ellipsoids of serial arms,
  their Jacobian and their tracking (pure numpy, no MuJoCo needed).
- :mod:`spd_envs.robot.planar`: a planar revolute arm in closed form, with the
  posture resolution that draws the LASA manipulability skills (pure numpy).
"""

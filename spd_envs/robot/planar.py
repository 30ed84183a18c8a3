"""A planar serial arm of revolute joints, in closed form.

The arm of the manipulability-tracking examples of Jaquier, Rozo, Caldwell and
Calinon ("Geometry-aware manipulability learning, tracking and transfer", IJRR
2021): ``n`` links in the plane :math:`z = 0`, all joint axes along :math:`z`,
relative joint angles :math:`q`, absolute link angles
:math:`\\theta_j = q_1 + \\dots + q_j`:

.. math::

    p(q) = \\sum_{j=1}^n l_j (\\cos\\theta_j, \\sin\\theta_j, 0), \\qquad
    J_{:,i}(q) = \\begin{pmatrix} e_z \\times (p - p_{i-1}) \\\\ e_z \\end{pmatrix},

with :math:`p_{i-1}` the position of joint ``i``. The Jacobian is the 6 x n
geometric one (linear velocity over angular velocity, base frame), the form
:func:`spd_envs.robot.manipulability.jacobian_derivative` expects; its first
two rows are the planar translation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import real_array

__all__ = ["PlanarArm"]


@dataclass(frozen=True)
class PlanarArm:
    """Forward kinematics and geometric Jacobian of a planar revolute arm.

    Parameters
    ----------
    link_lengths : sequence of float
        :math:`l_j > 0`, one per joint.
    """

    link_lengths: tuple[float, ...]

    def __post_init__(self) -> None:
        lengths = np.asarray(self.link_lengths, dtype=np.float64)
        if lengths.ndim != 1 or lengths.size < 1 or not np.all(np.isfinite(lengths)) \
                or np.any(lengths <= 0):
            raise ValueError(
                "link_lengths must be a sequence of at least one finite length > 0; "
                f"found {self.link_lengths!r}"
            )
        object.__setattr__(self, "link_lengths", tuple(float(v) for v in lengths))

    @property
    def n_joints(self) -> int:
        """Number of joints (and links)."""
        return len(self.link_lengths)

    def _q(self, q: ArrayLike) -> NDArray[np.float64]:
        q = real_array(q, "q")
        if q.shape != (self.n_joints,):
            raise ValueError(
                f"q must have shape ({self.n_joints},), one angle per joint; found {q.shape}"
            )
        return q

    def joint_positions(self, q: ArrayLike) -> NDArray[np.float64]:
        """Positions of the joints and of the tip, shape (n + 1, 3); row 0 is the base."""
        theta = np.cumsum(self._q(q))
        links = np.asarray(self.link_lengths)[:, None] * np.column_stack(
            [np.cos(theta), np.sin(theta), np.zeros_like(theta)]
        )
        return np.vstack([np.zeros(3), np.cumsum(links, axis=0)])

    def forward(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tip position :math:`p(q)`, shape (3,)."""
        return self.joint_positions(q)[-1]

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Geometric Jacobian of the tip, shape (6, n): linear rows first."""
        return self.kinematics(q)[1]

    def kinematics(self, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(forward(q), jacobian(q))`` in one call, the form the tracking loop takes."""
        points = self.joint_positions(q)
        arm = points[-1] - points[:-1]
        jac = np.zeros((6, self.n_joints))
        jac[0] = -arm[:, 1]
        jac[1] = arm[:, 0]
        jac[5] = 1.0
        return points[-1], jac

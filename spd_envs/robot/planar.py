"""A planar serial arm of revolute joints, in closed form, with its redundancy resolution.

``n`` links in the plane :math:`z = 0`, all joint axes along :math:`z`, relative
joint angles :math:`q`, absolute link angles :math:`\\theta_j = q_1 + \\dots + q_j`:

.. math::

    f(q) = \\sum_{j=1}^n l_j (\\cos\\theta_j, \\sin\\theta_j), \\qquad
    J_{:,i}(q) = \\sum_{j \\ge i} l_j (-\\sin\\theta_j, \\cos\\theta_j), \\qquad
    M(q) = J(q) J(q)^T,

:math:`M` the velocity manipulability ellipsoid
:math:`\\{\\dot x = J \\dot q : \\|\\dot q\\| \\le 1\\}` of the hand (Yoshikawa 1985).
The same arm serves two uses:

- the hand's planar kinematics, batched (:meth:`PlanarArm.forward`,
  :meth:`PlanarArm.jacobian`, :meth:`PlanarArm.manipulability`) and the posture
  resolution of a redundant arm drawing a path (:meth:`PlanarArm.inverse_kinematics`):
  the 3-link arm whose ellipsoids are the LASA manipulability skills of
  :mod:`evaluation.datasets.lasa`;
- the 6 x n geometric Jacobian in the base frame (linear velocity over angular
  velocity, :meth:`PlanarArm.kinematics`), column
  :math:`J_{:,i} = (e_z \\times (p - p_{i-1}),\\; e_z)` with :math:`p_{i-1}` the position
  of joint ``i``, the form :func:`spd_envs.robot.manipulability.jacobian_derivative`
  and :func:`spd_envs.robot.manipulability.track` take: the arm of the
  manipulability-tracking examples of Jaquier, Rozo, Caldwell and Calinon
  ("Geometry-aware manipulability learning, tracking and transfer", IJRR 2021).
  Its first two rows are the planar :math:`J`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import positive_float, positive_int, real_array

__all__ = ["DRAWING_REST_POSTURE", "PlanarArm"]

#: The rest posture of the three-link drawing arm (elbow and wrist bent the same way,
#: the hand near the centre of the letters), radians.
DRAWING_REST_POSTURE: tuple[float, float, float] = (0.3, 1.2, 1.0)


@dataclass(frozen=True)
class PlanarArm:
    """A planar arm of revolute joints: kinematics, Jacobians, posture resolution.

    Redundancy resolution (:meth:`inverse_kinematics`): the hand task is 2-D.
    At each sample the configuration is the stationary point of the posture cost
    :math:`\\tfrac12\\|q - q_{rest}\\|^2` on the self-motion manifold
    :math:`\\{q : f(q) = x\\}`, reached by the iteration

    .. math::

        q \\leftarrow q + J^T (J J^T + \\lambda^2 I)^{-1} (x - f(q))
                       + (I - J^+ J)\\, k\\, (q_{rest} - q),

    a damped least-squares step for the hand (Wampler 1986; Nakamura &
    Hanafusa 1986) plus the posture gradient projected on the null space of
    :math:`J` (Liegeois 1977), with the exact pseudo-inverse
    :math:`J^+ = J^T (J J^T)^{-1}` in the projector so that the fixed point
    satisfies :math:`f(q) = x` exactly.

    Placement of a drawing (:meth:`hand_targets`): a point :math:`p` of a drawing
    is put at the hand target :math:`x = o + s\\,p` with scale :math:`s` =
    ``letter_scale`` metres per drawing unit and :math:`o` = ``letter_origin``. With
    the defaults (3 links of 0.7, 0.6, 0.5 m) LASA's letters fill a 1 m box whose
    centre is 0.9 m in front of the base, 0.45 m to 1.49 m away from it, inside the
    reach of 1.8 m of the arm and outside nothing (:math:`l_1 < l_2 + l_3`, so the
    workspace is a full disc).

    Parameters
    ----------
    link_lengths : sequence of float
        :math:`l_j > 0`, metres, one per joint.
    rest_posture : sequence of float, optional
        :math:`q_{rest}`, radians, one per joint; :data:`DRAWING_REST_POSTURE` for
        three links if not given (needed by :meth:`inverse_kinematics` only).
    letter_origin : (float, float)
        :math:`o`, metres: where a drawing's origin is put.
    letter_scale : float
        :math:`s`, metres per drawing unit.
    damping : float
        :math:`\\lambda`, metres.
    null_gain : float
        :math:`k` in (0, 1].
    tol : float
        Convergence tolerance on the hand error (metres) and on the null-space
        step (radians).
    max_iter : int
        Iterations per sample.

    Examples
    --------
    >>> from spd_envs.robot.planar import PlanarArm
    >>> PlanarArm().forward([0.0, 0.0, 0.0])
    array([1.8, 0. ])
    >>> PlanarArm((4.0, 4.0, 4.0, 4.0)).kinematics([0.0, 0.0, 0.0, 0.0])[1].shape
    (6, 4)
    """

    link_lengths: tuple[float, ...] = (0.7, 0.6, 0.5)
    rest_posture: tuple[float, ...] | None = None
    letter_origin: tuple[float, float] = (0.0, 0.9)
    letter_scale: float = 0.01
    damping: float = 0.01
    null_gain: float = 0.7
    tol: float = 1e-10
    max_iter: int = 500

    def __post_init__(self) -> None:
        try:
            lengths = np.asarray(self.link_lengths, dtype=np.float64)
        except (TypeError, ValueError):
            lengths = np.array([np.nan])
        if lengths.ndim != 1 or lengths.size < 1 or not np.all(np.isfinite(lengths)) \
                or np.any(lengths <= 0):
            raise ValueError(
                "link_lengths must be a sequence of at least one finite length > 0 (metres), "
                f"one per joint; found {self.link_lengths!r}"
            )
        object.__setattr__(self, "link_lengths", tuple(float(v) for v in lengths))
        n = lengths.size
        rest = self.rest_posture
        if rest is None and n == 3:
            rest = DRAWING_REST_POSTURE
        if rest is not None:
            value = np.asarray(rest, dtype=np.float64)
            if value.shape != (n,) or not np.all(np.isfinite(value)):
                raise ValueError(f"rest_posture must be {n} finite angles (radians), one per "
                                 f"joint; found {rest!r}")
            object.__setattr__(self, "rest_posture", tuple(float(v) for v in value))
        origin = np.asarray(self.letter_origin, dtype=np.float64)
        if origin.shape != (2,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"letter_origin must be 2 finite numbers; found "
                             f"{self.letter_origin!r}")
        positive_float(self.letter_scale, "letter_scale", remedy="in metres per LASA unit")
        positive_float(self.damping, "damping", allow_zero=True, remedy="in metres")
        positive_float(self.null_gain, "null_gain", maximum=1.0)
        positive_float(self.tol, "tol")
        positive_int(self.max_iter, "max_iter")

    @property
    def n_joints(self) -> int:
        """Number of joints (and links)."""
        return len(self.link_lengths)

    # ------------------------------------------------------------------ planar hand

    def hand_targets(self, positions: ArrayLike) -> NDArray[np.float64]:
        """:math:`x = o + s p` for drawing positions ``(..., 2)``."""
        return np.asarray(self.letter_origin) + self.letter_scale * np.asarray(positions)

    def _angles(self, q: ArrayLike) -> NDArray[np.float64]:
        """:math:`\\theta`, checking that ``q`` has one angle per joint on its last axis."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim < 1 or q.shape[-1] != self.n_joints:
            raise ValueError(f"q must have shape (..., {self.n_joints}), one angle per joint; "
                             f"found {q.shape}")
        return np.cumsum(q, axis=-1)

    def forward(self, q: ArrayLike) -> NDArray[np.float64]:
        """Hand position :math:`f(q)`, shape ``(..., 2)`` for ``q`` of shape ``(..., n)``."""
        theta = self._angles(q)
        lengths = np.asarray(self.link_lengths)
        return np.stack(
            [(lengths * np.cos(theta)).sum(-1), (lengths * np.sin(theta)).sum(-1)], axis=-1
        )

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Hand Jacobian :math:`J(q)`, shape ``(..., 2, n)``."""
        theta = self._angles(q)
        lengths = np.asarray(self.link_lengths)
        # Column i sums the links from i outwards: a reversed cumulative sum.
        dx = np.cumsum((-lengths * np.sin(theta))[..., ::-1], axis=-1)[..., ::-1]
        dy = np.cumsum((lengths * np.cos(theta))[..., ::-1], axis=-1)[..., ::-1]
        return np.stack([dx, dy], axis=-2)

    def manipulability(self, q: ArrayLike) -> NDArray[np.float64]:
        """Velocity manipulability ellipsoid :math:`J J^T`, shape ``(..., 2, 2)``."""
        jac = self.jacobian(q)
        return jac @ np.swapaxes(jac, -1, -2)

    # ------------------------------------------------------------------ spatial form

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

    def kinematics(self, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tip position (3,) and 6 x n geometric Jacobian, the form the tracking loop takes."""
        points = self.joint_positions(q)
        arm = points[-1] - points[:-1]
        jac = np.zeros((6, self.n_joints))
        jac[0] = -arm[:, 1]
        jac[1] = arm[:, 0]
        jac[5] = 1.0
        return points[-1], jac

    def geometric_jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """The 6 x n geometric Jacobian of :meth:`kinematics`; rows 0-1 are :meth:`jacobian`."""
        return self.kinematics(q)[1]

    # ------------------------------------------------------------------ posture resolution

    def _rest(self) -> NDArray[np.float64]:
        if self.rest_posture is None:
            raise ValueError(f"the posture resolution needs rest_posture ({self.n_joints} "
                             "angles, radians); found None")
        return np.asarray(self.rest_posture, dtype=np.float64)

    def _step(
        self, q: NDArray[np.float64], x: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float]:
        """One iteration of the redundancy resolution for ``q`` (D, n), targets (D, 2).

        The 2 x 2 systems solved by their adjugates, elementwise on the (D,)
        columns: batched 2 x n matmuls cost more in numpy overhead than the
        arithmetic, and the iteration runs once per sample. Returns the new ``q``
        and the largest of the hand error and the steps.
        """
        lengths = np.asarray(self.link_lengths)
        theta = np.cumsum(q, axis=-1)
        lc, ls = lengths * np.cos(theta), lengths * np.sin(theta)
        jx = np.cumsum((-ls)[:, ::-1], axis=-1)[:, ::-1]
        jy = np.cumsum(lc[:, ::-1], axis=-1)[:, ::-1]
        ex = x[:, 0] - lc.sum(-1)
        ey = x[:, 1] - ls.sum(-1)
        a = (jx * jx).sum(-1)
        b = (jx * jy).sum(-1)
        d = (jy * jy).sum(-1)
        lam2 = self.damping**2
        det_d = (a + lam2) * (d + lam2) - b * b
        # (J J^T + lambda^2 I)^-1 e, then J^T of it: the damped hand step.
        wx = ((d + lam2) * ex - b * ey) / det_d
        wy = (-b * ex + (a + lam2) * ey) / det_d
        g = self.null_gain * (self._rest() - q)
        # (I - J^+ J) g with the exact J^+ = J^T (J J^T)^-1.
        hx = (jx * g).sum(-1)
        hy = (jy * g).sum(-1)
        det = a * d - b * b
        vx = (d * hx - b * hy) / det
        vy = (-b * hx + a * hy) / det
        step = jx * wx[:, None] + jy * wy[:, None] + g - (jx * vx[:, None] + jy * vy[:, None])
        size = max(np.max(np.abs(ex)), np.max(np.abs(ey)), np.max(np.abs(step)))
        return q + step, size

    def _solve(
        self, q: NDArray[np.float64], x: NDArray[np.float64], max_iter: int | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Iterate from ``q`` (D, n) towards targets ``x`` (D, 2) until ``tol``.

        Returns the configurations and the hand errors (D,), metres.
        """
        for _ in range(self.max_iter if max_iter is None else max_iter):
            q, size = self._step(q, x)
            if size < self.tol:
                break
        return q, np.linalg.norm(x - self.forward(q), axis=-1)

    def inverse_kinematics(
        self,
        targets: ArrayLike,
        q_start: ArrayLike | None = None,
        *,
        tracking_iter: int | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Follow hand paths by continuation.

        The first sample is solved to ``tol`` from ``q_start``; each next one
        starts from the previous solution.

        Parameters
        ----------
        targets : array_like, shape (D, T, 2)
            Hand targets, metres, D paths followed together.
        q_start : array_like, shape (D, n), optional
            Initial guess for the first sample; ``rest_posture`` by default.
        tracking_iter : int, optional
            Iterations per sample after the first (default: until ``tol``);
            a few suffice on a finely sampled path to stay on the branch.

        Returns
        -------
        q : ndarray, shape (D, T, n)
        residual : ndarray, shape (D, T)
            :math:`\\|x - f(q)\\|` after the iteration, metres.
        """
        x = np.asarray(targets, dtype=np.float64)
        n_paths, n_samples = x.shape[:2]
        q = np.empty((n_paths, n_samples, self.n_joints))
        residual = np.empty((n_paths, n_samples))
        current = (
            np.tile(self._rest(), (n_paths, 1)) if q_start is None
            else np.asarray(q_start, dtype=np.float64)
        )
        for i in range(n_samples):
            current, residual[:, i] = self._solve(
                current, x[:, i], None if i == 0 else tracking_iter
            )
            q[:, i] = current
        return q, residual

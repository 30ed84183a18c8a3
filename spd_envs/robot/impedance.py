"""Torque-level Cartesian impedance control with a full SPD stiffness.

:class:`CartesianImpedance` turns a stiffness ``K`` (3 x 3 SPD, N/m, the
environments' action) and a desired tip pose into joint torques, at every
control step, from the state MuJoCo has computed (``mj_step1``). It needs no
environment: drive any :class:`mujoco.MjData` of a model the kinematics module
accepts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs.robot.kinematics import N_JOINTS, check_arm, mujoco

__all__ = ["CartesianImpedance", "double_diagonalization_damping", "rotation_error"]


def double_diagonalization_damping(
    stiffness: NDArray[np.float64], inertia: NDArray[np.float64], damping_ratio: float = 1.0
) -> NDArray[np.float64]:
    """Damping that makes every mode of :math:`(\\Lambda, K)` damped by ``damping_ratio``.

    Double diagonalization (Albu-Schaeffer, Ott, Frese and Hirzinger, ICRA 2003):
    with :math:`\\Lambda = L L^T` (Cholesky) and
    :math:`L^{-1} K L^{-T} = U \\operatorname{diag}(\\kappa) U^T`, the basis
    :math:`Q = L U` gives :math:`\\Lambda = Q Q^T`, :math:`K = Q \\operatorname{diag}(\\kappa) Q^T`
    and

    .. math:: D = Q \\operatorname{diag}(2 \\zeta \\sqrt{\\kappa_i}) Q^T
              = 2 \\zeta\\, L\\, (L^{-1} K L^{-T})^{1/2} L^T,

    so each generalized mode :math:`\\Lambda \\ddot e + D \\dot e + K e = 0`
    has damping ratio :math:`\\zeta`. :math:`D = 2 \\zeta \\sqrt K` is this
    only when :math:`\\Lambda = I`.

    Parameters
    ----------
    stiffness, inertia : ndarray, shape (m, m)
        SPD stiffness ``K`` and Cartesian inertia :math:`\\Lambda`.
    damping_ratio : float
        :math:`\\zeta`, >= 0.
    """
    low = np.linalg.cholesky(inertia)
    low_inv = np.linalg.inv(low)
    w, u = np.linalg.eigh(low_inv @ stiffness @ low_inv.T)
    root = (u * np.sqrt(np.maximum(w, 0.0))) @ u.T
    out = (2.0 * damping_ratio) * (low @ root @ low.T)
    return 0.5 * (out + out.T)


def rotation_error(
    desired: NDArray[np.float64], current: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Axis-angle vector of :math:`R_d R^T` (world frame, angle in [0, pi]).

    .. math:: e_o = \\theta\\, u, \\qquad R_d R^T = \\exp([\\theta u]_\\times)
    """
    q_d = np.empty(4)
    q_c = np.empty(4)
    mujoco.mju_mat2Quat(q_d, np.ascontiguousarray(desired, dtype=np.float64).reshape(9))
    mujoco.mju_mat2Quat(q_c, np.ascontiguousarray(current, dtype=np.float64).reshape(9))
    return _quat_error(q_d, q_c)


def _quat_error(q_d: NDArray[np.float64], q_c: NDArray[np.float64]) -> NDArray[np.float64]:
    conj = np.empty(4)
    err = np.empty(4)
    mujoco.mju_negQuat(conj, q_c)
    mujoco.mju_mulQuat(err, q_d, conj)
    if err[0] < 0.0:
        err *= -1.0
    out = np.empty(3)
    mujoco.mju_quat2Vel(out, err, 1.0)
    return out


def _spd_matrix(value: Any, size: int, name: str, unit: str) -> NDArray[np.float64]:
    """A scalar (times the identity) or a symmetric positive definite ``(size, size)`` matrix."""
    if np.isscalar(value) and not isinstance(value, (bool, str)):
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a finite number > 0 ({unit}); found {value!r}")
        return float(value) * np.eye(size)
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu" or arr.shape != (size, size) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{name} must be a number > 0 or a finite ({size}, {size}) SPD matrix ({unit}); "
            f"found {value!r:.80}"
        )
    arr = arr.astype(np.float64)
    if np.max(np.abs(arr - arr.T)) > 1e-8 * np.max(np.abs(arr)):
        raise ValueError(f"{name} must be symmetric; symmetrize it with (K + K^T) / 2")
    arr = 0.5 * (arr + arr.T)
    smallest = np.linalg.eigvalsh(arr)[0]
    if smallest <= 0:
        raise ValueError(
            f"{name} must be positive definite; found smallest eigenvalue {smallest:.6g}"
        )
    return arr


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1; found {value!r}")
    return int(value)


def _non_negative(value: Any, name: str) -> float:
    if isinstance(value, bool) or not np.isscalar(value) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0; found {value!r}")
    return float(value)


class CartesianImpedance:
    """Cartesian impedance control of the tip, with torques from MuJoCo's dynamics.

    .. math::
        \\tau = J^T F + N^T \\tau_0 + c(q, \\dot q) + g(q), \\qquad
        F = K_6 \\begin{bmatrix} x_d - x \\\\ e_o \\end{bmatrix}
            + D(q) \\left(\\begin{bmatrix} \\dot x_d \\\\ 0 \\end{bmatrix} - J \\dot q\\right)

    - :math:`J` the 6 x n Jacobian of the tip site, :math:`K_6 =
      \\operatorname{diag}(K, K_o)` with ``K`` the translational stiffness
      (the action, 3 x 3 SPD, N/m) and :math:`K_o` the rotational one (N m/rad)
      holding the tip orientation :math:`R_d`, :math:`e_o` the axis-angle vector
      of :math:`R_d R^T`; a 6 x 6 SPD ``K`` is used as :math:`K_6` itself.
    - :math:`D(q)` by double diagonalization of :math:`(\\Lambda(q), K_6)`
      with damping ratio :math:`\\zeta` (:func:`double_diagonalization_damping`),
      :math:`\\Lambda = (J M^{-1} J^T)^{-1}` from MuJoCo's factorized mass matrix.
    - Nullspace posture: :math:`\\tau_0 = k_n (q_n - q) - d_n \\dot q` through
      the dynamically consistent projector :math:`N^T = I - J^T \\Lambda J M^{-1}`
      (Khatib 1987), so it does not disturb the tip.
    - :math:`c + g`: MuJoCo's ``qfrc_bias`` (Coriolis, centrifugal, gravity).

    Set the stiffness with :meth:`set_stiffness`, then call :meth:`torque`
    after ``mj_step1`` (which computes the position and velocity stages at the
    current state), write the result to ``data.ctrl``, then ``mj_step2``.
    The torques are not clipped here; the model's motors clip them to their
    limits (the environments report it).

    Parameters
    ----------
    model : mujoco.MjModel
        A model holding the arm (checked as :func:`~spd_envs.robot.kinematics.check_arm`).
    site : int
        Index of the tip site.
    rotational_stiffness : float or array_like (3, 3)
        :math:`K_o` in N m/rad (50 by default).
    damping_ratio : float
        :math:`\\zeta` (1: critically damped modes).
    nullspace_stiffness : float
        :math:`k_n` in N m/rad (10 by default); :math:`d_n = 2 \\sqrt{k_n}` N m s/rad
        unless ``nullspace_damping`` is given.
    nullspace_damping : float, optional
        :math:`d_n`.
    update_every : int
        Control steps between recomputations of the configuration-dependent
        matrices :math:`J(q)`, :math:`\\Lambda(q)`, :math:`D(q)` and
        :math:`N^T(q)` (1: every step, the exact law; they change slowly at the
        tip speeds of the tasks). The pose errors, :math:`q`, :math:`\\dot q`
        and the bias forces are read at every step, and a new stiffness
        recomputes the damping at once. Between updates the law is applied in
        joint space, :math:`\\tau = W z + r + c + g` with
        :math:`z = [e_p; e_o; \\dot x_d; \\dot q; q]` and :math:`W`, :math:`r`
        collecting :math:`J^T K_6`, :math:`J^T D`, :math:`J^T D J` and the
        nullspace terms.
    q_null : array_like (7,), optional
        Posture :math:`q_n`; the model's ``home`` keyframe by default (``qpos0``
        if it has none).

    Attributes
    ----------
    inertia, damping : ndarray (6, 6)
        :math:`\\Lambda(q)` and :math:`D(q)` last computed.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: int,
        *,
        rotational_stiffness: float | ArrayLike = 50.0,
        damping_ratio: float = 1.0,
        nullspace_stiffness: float = 10.0,
        nullspace_damping: float | None = None,
        q_null: ArrayLike | None = None,
        update_every: int = 1,
    ) -> None:
        check_arm(model)
        self.model = model
        self.site = int(site)
        self.rotational_stiffness = _spd_matrix(
            rotational_stiffness, 3, "rotational_stiffness", "N m/rad"
        )
        self.damping_ratio = _non_negative(damping_ratio, "damping_ratio")
        self.nullspace_stiffness = _non_negative(nullspace_stiffness, "nullspace_stiffness")
        self.nullspace_damping = (
            2.0 * math.sqrt(self.nullspace_stiffness)
            if nullspace_damping is None
            else _non_negative(nullspace_damping, "nullspace_damping")
        )
        if q_null is None:
            key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
            q_null = (model.key_qpos[key] if key >= 0 else model.qpos0)[:N_JOINTS]
        self.q_null = self._vector(q_null, N_JOINTS, "q_null")
        nv = model.nv
        self._jac = np.zeros((6, nv))
        self._minv_jt = np.zeros((6, nv))
        self._k6 = np.zeros((6, 6))
        self._k6[3:, 3:] = self.rotational_stiffness
        self._k6[:3, :3] = np.eye(3)
        self._eye = np.eye(nv)
        self._tau0 = np.zeros(nv)
        self._posture = bool(self.nullspace_stiffness or self.nullspace_damping)
        self.update_every = _positive_int(update_every, "update_every")
        self._count = 0
        self._stiffness_set = False
        self._jac_p, self._jac_r = self._jac[:3], self._jac[3:]
        self._chol = np.zeros((6, 6))
        self._q_des = np.empty(4)
        self._q_cur = np.empty(4)
        self._q_err = np.empty(4)
        self._orientation: Any = None
        self._z = np.zeros(6 + 3 + nv + N_JOINTS)
        self._error = self._z[:6]
        self._error_p, self._error_o = self._z[:3], self._z[3:6]
        self._z_velocity = self._z[6:9]
        self._z_qvel = self._z[9 : 9 + nv]
        self._z_qpos = self._z[9 + nv :]
        self._gains = np.zeros((nv, self._z.size))
        self._offset = np.zeros(nv)
        self._velocity_error = np.zeros(6)
        self._velocity_error_p = self._velocity_error[:3]
        self._tau = np.zeros(nv)
        self.inertia = np.eye(6)
        self.damping = np.zeros((6, 6))

    @staticmethod
    def _vector(value: Any, size: int, name: str) -> NDArray[np.float64]:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (size,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite ({size},) array; found {value!r:.80}")
        return arr

    def set_stiffness(self, stiffness: ArrayLike) -> None:
        """Hold a new stiffness: 3 x 3 SPD ``K`` (N/m) or the full 6 x 6 :math:`K_6`.

        Validated here (symmetric positive definite, finite); the damping is
        recomputed at the next :meth:`torque`.
        """
        arr = np.asarray(stiffness)
        size = 6 if arr.shape == (6, 6) else 3
        k = _spd_matrix(stiffness, size, "stiffness", "N/m" if size == 3 else "N/m and N m/rad")
        if size == 6:
            self._k6[:] = k
        else:
            self._k6[:3, :3] = k
            self._k6[3:, 3:] = self.rotational_stiffness
            self._k6[:3, 3:] = 0.0
            self._k6[3:, :3] = 0.0
        self._count = 0
        self._stiffness_set = True

    @property
    def wrench(self) -> NDArray[np.float64]:
        """:math:`F = K_6 e + D (\\dot x_d - \\dot x)` of the last :meth:`torque` (N, N m)."""
        return self._k6 @ self._error + self.damping @ self._velocity_error

    @property
    def stiffness(self) -> NDArray[np.float64]:
        """:math:`K_6` in use (a copy)."""
        return self._k6.copy()

    def _update_model(self, data: mujoco.MjData) -> None:
        """:math:`\\Lambda(q)`, :math:`D(q)` and :math:`N^T(q)` at the state of ``data``.

        With :math:`A = J M^{-1} J^T = C C^T` (Cholesky, MuJoCo's), :math:`\\Lambda =
        C^{-T} C^{-1}` and the double-diagonalization damping is
        :math:`D = 2 \\zeta\\, C^{-T} (C^T K C)^{1/2} C^{-1}` (the formula of
        :func:`double_diagonalization_damping` with the factor :math:`C^{-T}` of
        :math:`\\Lambda`, which it does not depend on).
        """
        jac, minv_jt, chol = self._jac, self._minv_jt, self._chol
        mujoco.mj_solveM(self.model, data, minv_jt, jac)
        mujoco.mju_mulMatMatT(chol, jac, minv_jt)
        mujoco.mju_cholFactor(chol, 0.0)
        low = np.tril(chol)
        low_inv = np.linalg.inv(low)
        self.inertia = low_inv.T @ low_inv
        w, u = np.linalg.eigh(low.T @ self._k6 @ low)
        root = (u * np.sqrt(np.maximum(w, 0.0))) @ u.T
        damping = (2.0 * self.damping_ratio) * (low_inv.T @ root @ low_inv)
        self.damping[:] = 0.5 * (damping + damping.T)
        # the law in joint space, tau = W z + r + bias with z = [e; xdot_d; qdot; q]
        nv, gains = self.model.nv, self._gains
        jt_d = jac.T @ self.damping
        gains[:, :6] = jac.T @ self._k6
        gains[:, 6:9] = jt_d[:, :3]
        gains[:, 9 : 9 + nv] = -(jt_d @ jac)
        gains[:, 9 + nv :] = 0.0
        self._offset[:] = 0.0
        if self._posture:
            null_t = (self._eye - jac.T @ (self.inertia @ minv_jt))[:, :N_JOINTS]
            gains[:, 9 : 9 + N_JOINTS] -= self.nullspace_damping * null_t
            gains[:, 9 + nv :] = -self.nullspace_stiffness * null_t
            self._offset[:] = self.nullspace_stiffness * (null_t @ self.q_null)

    def torque(
        self,
        data: mujoco.MjData,
        position: NDArray[np.float64],
        orientation: NDArray[np.float64],
        velocity: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Joint torques (N m) of the arm's 7 motors at the state of ``data``.

        Parameters
        ----------
        data : mujoco.MjData
            After ``mj_step1`` (or ``mj_forward``).
        position : ndarray (3,)
            :math:`x_d` (m).
        orientation : ndarray (3, 3)
            :math:`R_d`.
        velocity : ndarray (3,), optional
            :math:`\\dot x_d` (m/s), 0 by default.
        """
        # MuJoCo's mju_* products on these 3- to 7-sized arrays: numpy's per-call
        # overhead would cost more than the physics step they drive.
        if not self._stiffness_set:
            raise RuntimeError("call set_stiffness(K) before torque()")
        model, z, tau = self.model, self._z, self._tau
        if self._count % self.update_every == 0:
            mujoco.mj_jacSite(model, data, self._jac_p, self._jac_r, self.site)
            self._update_model(data)
        self._count += 1

        mujoco.mju_sub3(self._error_p, position, data.site_xpos[self.site])
        if orientation is not self._orientation:
            mujoco.mju_mat2Quat(self._q_des, np.ascontiguousarray(orientation, float).reshape(9))
            self._orientation = orientation
        mujoco.mju_mat2Quat(self._q_cur, data.site_xmat[self.site])
        mujoco.mju_negQuat(self._q_cur, self._q_cur)
        mujoco.mju_mulQuat(self._q_err, self._q_des, self._q_cur)
        if self._q_err[0] < 0.0:
            mujoco.mju_scl(self._q_err, self._q_err, -1.0)
        mujoco.mju_quat2Vel(self._error_o, self._q_err, 1.0)
        if velocity is None:
            self._z_velocity[:] = 0.0
        else:
            self._z_velocity[:] = velocity
        self._z_qvel[:] = data.qvel
        self._z_qpos[:] = data.qpos[:N_JOINTS]
        mujoco.mju_mulMatVec(tau, self._gains, z)
        mujoco.mju_addTo(tau, self._offset)
        mujoco.mju_addTo(tau, data.qfrc_bias)
        # the tip velocity error, for the damper's dissipated power
        vel_error = self._velocity_error
        mujoco.mju_mulMatVec(vel_error, self._jac, self._z_qvel)
        mujoco.mju_scl(vel_error, vel_error, -1.0)
        mujoco.mju_addTo3(self._velocity_error_p, self._z_velocity)
        return tau[:N_JOINTS].copy()

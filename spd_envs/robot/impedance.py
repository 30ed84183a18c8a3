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
from scipy.linalg.lapack import dsyevd as _dsyevd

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

    How it is computed: with :math:`K_6 = C C^T` (Cholesky, once per stiffness)
    and :math:`C^T \\Lambda^{-1} C = U \\operatorname{diag}(t) U^T` (one 6 x 6
    symmetric eigendecomposition per model update), the basis :math:`P = C U`
    diagonalizes both, :math:`K_6 = P P^T` and :math:`\\Lambda = P
    \\operatorname{diag}(\\kappa) P^T` with :math:`\\kappa = 1 / t`, so

    .. math:: D = P \\operatorname{diag}(2 \\zeta \\sqrt{\\kappa}) P^T

    without inverting :math:`\\Lambda^{-1}` (the same :math:`D` and :math:`\\Lambda`
    as the Cholesky-based formula of :func:`double_diagonalization_damping`); the
    rest are products of MuJoCo's small-matrix routines.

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
        joint space, :math:`\\tau = W z + c + g` with
        :math:`z = [e_p; e_o; \\dot x_d; \\dot q; q - q_n]` (:attr:`state`) and
        :math:`W` collecting :math:`J^T K_6`, :math:`J^T D`, :math:`J^T D J` and
        the nullspace terms.
    q_null : array_like (7,), optional
        Posture :math:`q_n`; the model's ``home`` keyframe by default (``qpos0``
        if it has none).

    Attributes
    ----------
    state : ndarray
        :math:`z` of the last :meth:`torque` (overwritten by the next call).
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
        self.update_every = _positive_int(update_every, "update_every")
        nv = model.nv
        self._nv = nv
        self._jac = np.zeros((6, nv))
        self._jac_p, self._jac_r = self._jac[:3], self._jac[3:]
        self._jminv = np.zeros((6, nv))
        self._k6 = np.zeros((6, 6))
        self._k6[3:, 3:] = self.rotational_stiffness
        self._k6[:3, :3] = np.eye(3)
        self._c = np.zeros((6, 6))
        self._ct = np.zeros((6, 6))
        self._c3 = np.zeros((3, 3))
        self._coupled = True  # K_6's off-diagonal blocks and factor to be reset
        self._inverse_inertia = np.zeros((6, 6))
        self._ct_a = np.zeros((6, 6))
        self._t = np.zeros((6, 6))
        self._pt = np.zeros((6, 6))
        self._kappa = np.ones(6)
        self._modal_damping = np.zeros(6)
        self._inertia = np.eye(6)
        self._damping = np.zeros((6, 6))
        self._damping_jac = np.zeros((6, nv))
        self._inertia_jac = np.zeros((6, nv))
        self._projected = np.zeros((N_JOINTS, nv))
        self._posture = bool(self.nullspace_stiffness or self.nullspace_damping)
        # z = [e_p, e_o, xdot_d, qdot, q (arm), 1]
        self._iv, self._iq = 9, 9 + nv
        self._nz = 9 + nv + N_JOINTS
        # W^T (z's entries as rows): its blocks are contiguous rows for MuJoCo's routines
        self._joint_terms = np.zeros((self._nz, nv))
        self._gains_t = np.zeros((self._nz, nv))
        iv, iq = self._iv, self._iq
        g = self._gains_t
        self._g_stiffness, self._g_velocity = g[:6], g[6:9]
        self._g_qvel = g[iv:iq]
        # flat views for MuJoCo's vector routines
        self._g_qvel_flat = g[iv:iq].reshape(-1)
        self._g_qvel_arm_flat = g[iv : iv + N_JOINTS].reshape(-1)
        self._g_qpos_flat = g[iq : iq + N_JOINTS].reshape(-1)
        self._projected_flat = self._projected.reshape(-1)
        self.state = np.zeros(self._nz)
        z = self.state
        self._z_ep, self._z_eo, self._z_xd = z[:3], z[3:6], z[6:9]
        self._z_qvel, self._z_qpos = z[9 : 9 + nv], z[9 + nv : 9 + nv + N_JOINTS]
        self._tau = np.zeros(nv)
        self._tau_arm = self._tau[:N_JOINTS]
        self._q_des = np.empty(4)
        self._e_local = np.empty(3)
        # the tip's orientation is its body's times the site's fixed one: R_d R^T =
        # (R_d R_s^T) R_b^T, so the error is taken against the body's quaternion
        self._body = int(model.site_bodyid[self.site])
        self._site_quat_inv = np.empty(4)
        mujoco.mju_negQuat(self._site_quat_inv, model.site_quat[self.site])
        self._orientation: Any = None
        self._data: Any = None
        self._count = 0
        self._stiffness_set = False
        self._q_null = np.zeros(N_JOINTS)  # written in place: the compiled loop points at it
        if q_null is None:
            key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
            q_null = (model.key_qpos[key] if key >= 0 else model.qpos0)[:N_JOINTS]
        self.q_null = q_null

    @property
    def q_null(self) -> NDArray[np.float64]:
        """Posture :math:`q_n` of the nullspace task (rad); settable."""
        return self._q_null.copy()

    @q_null.setter
    def q_null(self, value: ArrayLike) -> None:
        self._q_null[:] = self._vector(value, N_JOINTS, "q_null")
        # the state-independent part of W: -d_n qdot - k_n (q - q_n) on the arm's joints
        terms = self._joint_terms
        terms[:] = 0.0
        if self._posture:
            arm = np.arange(N_JOINTS)
            terms[self._iv + arm, arm] = -self.nullspace_damping
            terms[self._iq + arm, arm] = -self.nullspace_stiffness
        self._count = 0

    @staticmethod
    def _vector(value: Any, size: int, name: str) -> NDArray[np.float64]:
        arr = np.array(value, dtype=np.float64)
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
        self._hold(
            _spd_matrix(stiffness, size, "stiffness", "N/m" if size == 3 else "N/m and N m/rad")
        )

    def _hold(self, k: NDArray[np.float64]) -> None:
        """:meth:`set_stiffness` for a ``k`` already checked symmetric positive definite."""
        if k.shape == (6, 6):
            self._k6[:] = k
            self._c[:] = np.linalg.cholesky(k)
            self._ct[:] = self._c.T
            self._coupled = True
        else:
            if self._coupled:
                self._k6[:] = 0.0
                self._k6[3:, 3:] = self.rotational_stiffness
                self._c[:] = 0.0
                self._c[3:, 3:] = np.linalg.cholesky(self.rotational_stiffness)
                self._ct[:] = self._c.T
                self._coupled = False
            self._k6[:3, :3] = k
            # K = L L^T in place (MuJoCo's, lower triangle); its upper triangle is still K's
            low = self._c3
            low[:] = k
            mujoco.mju_cholFactor(low, 0.0)
            low[0, 1] = low[0, 2] = low[1, 2] = 0.0
            self._c[:3, :3] = low
            self._ct[:3, :3] = low.T
        self._count = 0
        self._stiffness_set = True

    @property
    def stiffness(self) -> NDArray[np.float64]:
        """:math:`K_6` in use (a copy)."""
        return self._k6.copy()

    @property
    def jacobian(self) -> NDArray[np.float64]:
        """:math:`J(q)` (6 x nv) of the last model update (a copy)."""
        return self._jac.copy()

    @property
    def inertia(self) -> NDArray[np.float64]:
        """:math:`\\Lambda(q) = P \\operatorname{diag}(\\kappa) P^T` of the last model update."""
        return self._inertia.copy()

    @property
    def damping(self) -> NDArray[np.float64]:
        """:math:`D(q) = P \\operatorname{diag}(2 \\zeta \\sqrt{\\kappa}) P^T`, last update."""
        return self._damping.copy()

    @property
    def wrench(self) -> NDArray[np.float64]:
        """:math:`F = K_6 e + D (\\dot x_d - \\dot x)` of the last :meth:`torque` (N, N m)."""
        z = self.state
        velocity_error = -(self._jac @ self._z_qvel)
        velocity_error[:3] += self._z_xd
        return self._k6 @ z[:6] + self._damping @ velocity_error

    def damper_power(self, states: NDArray[np.float64]) -> NDArray[np.float64]:
        """Power :math:`v^T D v` (W) the Cartesian damper dissipates, per row of ``states``.

        ``states`` holds copies of :attr:`state` taken since the last model update
        (the same :math:`J` and :math:`D`), :math:`v = [\\dot x_d; 0] - J \\dot q`.
        """
        v = states[:, 9 : 9 + self._nv] @ -self._jac.T
        v[:, :3] += states[:, 6:9]
        return ((v @ self._damping) * v).sum(axis=1)

    def _bind(self, data: mujoco.MjData) -> None:
        """Views of ``data``'s arrays read at every step (they never move)."""
        self._data = data
        self._xpos = data.site_xpos[self.site]
        self._body_quat = data.xquat[self._body]
        self._body_mat = data.xmat[self._body]
        self._qvel = data.qvel
        self._qpos = data.qpos[:N_JOINTS]
        self._bias = data.qfrc_bias[:N_JOINTS]

    def _update_model(self, data: mujoco.MjData) -> None:
        """:math:`W` (and :math:`\\Lambda`, :math:`D`) at the state of ``data`` (see the class)."""
        if not self._stiffness_set:
            raise RuntimeError("call set_stiffness(K) before torque()")
        model, jac, jminv = self.model, self._jac, self._jminv
        mujoco.mj_jacSite(model, data, self._jac_p, self._jac_r, self.site)
        mujoco.mj_solveM(model, data, jminv, jac)  # rows of J M^-1
        mujoco.mju_mulMatMatT(self._inverse_inertia, jac, jminv)
        mujoco.mju_mulMatTMat(self._ct_a, self._c, self._inverse_inertia)
        mujoco.mju_mulMatMat(self._t, self._ct_a, self._c)
        t, u = self._modal_basis()
        pt, lam, damp = self._pt, self._inertia, self._damping
        mujoco.mju_mulMatMat(pt, u.T, self._ct)  # P^T = U^T C^T
        kappa = np.reciprocal(t, out=self._kappa)
        modal = np.sqrt(kappa, out=self._modal_damping)
        modal *= 2.0 * self.damping_ratio
        mujoco.mju_sqrMatTD(lam, pt, kappa)
        mujoco.mju_sqrMatTD(damp, pt, modal)
        # W^T, row blocks: K_6 J | (D J)_xyz | -J^T D J + d_n X^T | k_n X^T,
        # X^T = (M^-1 J^T Lambda J) on the arm's rows (X: the projector's J^T Lambda J M^-1)
        dj = self._damping_jac
        mujoco.mju_mulMatMat(self._g_stiffness, self._k6, jac)
        mujoco.mju_mulMatMat(dj, damp, jac)
        self._g_velocity[:] = dj[:3]
        mujoco.mju_mulMatTMat(self._g_qvel, jac, dj)
        mujoco.mju_scl(self._g_qvel_flat, self._g_qvel_flat, -1.0)
        if self._posture:
            xt = self._projected
            mujoco.mju_mulMatMat(self._inertia_jac, lam, jac)
            arm = jminv if self._nv == N_JOINTS else np.ascontiguousarray(jminv[:, :N_JOINTS])
            mujoco.mju_mulMatTMat(xt, arm, self._inertia_jac)
            mujoco.mju_addToScl(self._g_qvel_arm_flat, self._projected_flat, self.nullspace_damping)
            mujoco.mju_scl(self._g_qpos_flat, self._projected_flat, self.nullspace_stiffness)
        self._gains_t += self._joint_terms

    def _modal_basis(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``t, U`` of :math:`C^T \\Lambda^{-1} C = U \\operatorname{diag}(t) U^T` (``_t``)."""
        t, u, info = _dsyevd(self._t, compute_v=1, lower=1)
        if info != 0 or not t[0] > 0.0:
            raise np.linalg.LinAlgError(
                "singular Cartesian inertia: J M^-1 J^T is not positive definite "
                f"(smallest eigenvalue of C^T J M^-1 J^T C: {t[0]:.3g})"
            )
        return t, u

    def _set_orientation(self, orientation: NDArray[np.float64]) -> None:
        """Hold :math:`R_d` as the tip body's desired quaternion (``R_d R_s^T``)."""
        desired = np.empty(4)
        mujoco.mju_mat2Quat(desired, np.ascontiguousarray(orientation, float).reshape(9))
        mujoco.mju_mulQuat(self._q_des, desired, self._site_quat_inv)
        self._orientation = orientation

    def torque(
        self,
        data: mujoco.MjData,
        position: NDArray[np.float64],
        orientation: NDArray[np.float64],
        velocity: NDArray[np.float64] | None = None,
        *,
        out: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Joint torques (N m) of the arm's 7 motors at the state of ``data``.

        Parameters
        ----------
        data : mujoco.MjData
            After ``mj_step1`` (or ``mj_forward``).
        position : ndarray (3,)
            :math:`x_d` (m).
        orientation : ndarray (3, 3)
            :math:`R_d` (read again only when another array is passed).
        velocity : ndarray (3,), optional
            :math:`\\dot x_d` (m/s), 0 by default.
        out : ndarray (7,), optional
            Written with the torques and returned (``data.ctrl`` itself, for
            example); a new array otherwise.
        """
        # MuJoCo's mju_* routines on these small arrays: numpy's per-call overhead
        # would cost more than the physics step they drive.
        if data is not self._data:
            self._bind(data)
        if self._count % self.update_every == 0:
            self._update_model(data)
        self._count += 1
        np.subtract(position, self._xpos, out=self._z_ep)
        if orientation is not self._orientation:
            self._set_orientation(orientation)
        # e_o = R_b (R_b^T R_d R_s^T as a rotation vector), MuJoCo's quaternion difference
        mujoco.mju_subQuat(self._e_local, self._q_des, self._body_quat)
        mujoco.mju_mulMatVec3(self._z_eo, self._body_mat, self._e_local)
        if velocity is None:
            self._z_xd[:] = 0.0
        else:
            self._z_xd[:] = velocity
        self._z_qvel[:] = self._qvel
        np.subtract(self._qpos, self._q_null, out=self._z_qpos)
        mujoco.mju_mulMatTVec(self._tau, self._gains_t, self.state)
        if out is None:
            out = np.empty(N_JOINTS)
        np.add(self._tau_arm, self._bias, out=out)
        return out

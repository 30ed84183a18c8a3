"""Manipulability ellipsoids of serial arms, their Jacobian, and their tracking.

The velocity manipulability ellipsoid of an arm with task Jacobian :math:`J(q)`
(Yoshikawa 1985) is

.. math:: M(q) = J(q)\\, W W^T J(q)^T,

the image :math:`\\{\\dot x = J \\dot q : \\|W^{-1} \\dot q\\| \\le 1\\}` of the
joint-velocity ball, with :math:`W` the diagonal of the joints' velocity limits
(identity by default). :math:`J` is a chosen block of rows of the 6 x n geometric
Jacobian (linear velocity over angular velocity, base frame): the translation
(3 x 3, the default), the rotation, or the full 6 x 6 ellipsoid (:data:`TASKS`).

The manipulability Jacobian (Jaquier, Rozo, Caldwell & Calinon, "Geometry-aware
manipulability learning, tracking and transfer", IJRR 2021) is the matrix of
:math:`\\dot q \\mapsto vec(\\dot M)`, column by column the product rule

.. math:: \\frac{\\partial M}{\\partial q_i} = \\frac{\\partial J}{\\partial q_i} W W^T J^T
          + J W W^T \\frac{\\partial J}{\\partial q_i}^T, \\qquad
          J_m = [vec(\\partial M / \\partial q_1), \\dots, vec(\\partial M / \\partial q_n)],

in the package's Mandel vectorization (:func:`spd_envs.manifold.vec`, the one of
the published code too). The joint derivatives of a geometric Jacobian of revolute
joints are closed-form (:func:`jacobian_derivative`).

Tracking a desired ellipsoid :math:`M_d` (:class:`ManipulabilityController`):

- main task: :math:`\\dot q = J_m^{+} K_m\\, vec(\\mathrm{Log}_M(M_d))`, the
  affine-invariant logarithm at the current ellipsoid;
- secondary task, in the null space of a tip position task
  :math:`\\dot x_r = \\dot x_d + K_p (x_d - x)`: the published form
  :math:`\\dot q = J^{+} \\dot x_r + (I - J^{+} J)\\, K_m J_m^{+} vec(\\mathrm{Log}_M(M_d))`,
  or the task-priority form of Nakamura, Hanafusa & Yoshikawa (1987),
  :math:`\\dot q = J^{+} \\dot x_r + (J_m N)^{+} (K_m vec(\\mathrm{Log}_M(M_d)) - J_m J^{+}
  \\dot x_r)` with :math:`N = I - J^{+} J`;
- baselines: the Euclidean error :math:`vec(M_d - M)` in place of the logarithm,
  and no manipulability task at all (a joint posture in the null space).

Every :math:`A^{+}` applied to a task is the damped least-squares inverse
:math:`A^T (A A^T + \\lambda^2 I)^{-1}` (Nakamura & Hanafusa 1986; Wampler 1986)
with :math:`\\lambda` stated by the caller; null-space projectors use the exact
pseudo-inverse, so that they are projectors. Joint limits are respected by clamping:
a joint whose step would cross its limit is stopped at the limit and the tasks are
solved again with the other joints.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

try:  # the control loop's small products (optional: the module is pure numpy otherwise)
    import mujoco
except ImportError:  # pragma: no cover - exercised only without the robot extra
    mujoco = None

from spd_envs import manifold, native
from spd_envs._validation import finite_float, one_of, positive_float, real_array
from spd_envs.geometry import kernels
from spd_envs.robot import compiled_loop, compiled_tracking

__all__ = [
    "ERRORS",
    "MODES",
    "NULLSPACE_FORMS",
    "TASKS",
    "ManipulabilityController",
    "TrackingResult",
    "jacobian_derivative",
    "manipulability",
    "manipulability_jacobian",
    "task_rows",
    "track",
    "tracking_error",
]

#: Rows of the 6 x n geometric Jacobian behind each named ellipsoid.
TASKS: dict[str, tuple[int, ...]] = {
    "translation": (0, 1, 2),
    "rotation": (3, 4, 5),
    "full": (0, 1, 2, 3, 4, 5),
    "planar": (0, 1),
}
#: Errors the controller can drive to zero: the affine-invariant logarithm or the difference.
ERRORS: tuple[str, ...] = ("geometric", "euclidean")
#: What the controller does: the ellipsoid alone, the ellipsoid below a tip task, or the
#: tip task with a joint posture below it (no manipulability task).
MODES: tuple[str, ...] = ("main", "secondary", "posture")
#: How a secondary task enters the null space of the tip task.
NULLSPACE_FORMS: tuple[str, ...] = ("projected", "task-priority")

Error = Literal["geometric", "euclidean"]
Mode = Literal["main", "secondary", "posture"]
NullspaceForm = Literal["projected", "task-priority"]
Kinematics = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]


# --------------------------------------------------------------------------- validation


def task_rows(task: str | Sequence[int]) -> tuple[int, ...]:
    """Rows of the geometric Jacobian for ``task``: a name of :data:`TASKS` or row indices.

    Raises
    ------
    ValueError
        On an unknown name, or indices outside 0-5 or repeated.
    """
    if isinstance(task, str):
        if task not in TASKS:
            raise ValueError(f"task must be one of {list(TASKS)} or a sequence of row "
                             f"indices 0-5; found {task!r}")
        return TASKS[task]
    try:
        rows = tuple(int(r) for r in task)
    except TypeError:
        raise TypeError(f"task must be a name of {list(TASKS)} or a sequence of row "
                        f"indices 0-5; found {type(task).__name__}") from None
    if not rows or len(set(rows)) != len(rows) or min(rows) < 0 or max(rows) > 5:
        raise ValueError(f"task must list distinct row indices 0-5 of the 6 x n geometric "
                         f"Jacobian; found {list(rows)}")
    return rows


def _geometric_jacobian(jacobian: ArrayLike, name: str = "jacobian") -> NDArray[np.float64]:
    jac = real_array(jacobian, name)
    if jac.ndim < 2 or jac.shape[-2] != 6 or jac.shape[-1] < 1:
        raise ValueError(
            f"{name} must be geometric Jacobians of shape (..., 6, n), linear velocity rows "
            f"first, then angular; found shape {jac.shape}"
        )
    return jac


def _weights(weights: ArrayLike | None, n: int) -> NDArray[np.float64] | None:
    """The diagonal of :math:`W W^T`, or None for the identity."""
    if weights is None:
        return None
    w = real_array(weights, "weights")
    if w.shape != (n,) or np.any(w <= 0):
        raise ValueError(
            f"weights must be {n} positive joint-velocity scales (the diagonal of W); "
            f"found {np.array2string(w, precision=4)}"
        )
    return w**2


# --------------------------------------------------------------------------- kinematics


def jacobian_derivative(jacobian: ArrayLike) -> NDArray[np.float64]:
    """Joint derivatives of a geometric Jacobian of revolute joints.

    With :math:`J_i = (v_i, \\omega_i)` the i-th column (linear over angular) and
    joints numbered from the base (Bruyninckx & De Schutter 1996):

    .. math::

        \\frac{\\partial J_i}{\\partial q_j} =
        \\begin{cases}
            (\\omega_j \\times v_i,\\; \\omega_j \\times \\omega_i) & j \\le i \\\\
            (\\omega_i \\times v_j,\\; 0) & j > i
        \\end{cases}

    (joint ``j`` before ``i`` rotates both the axis of ``i`` and its lever arm;
    a joint after ``i`` moves only the tip).

    Parameters
    ----------
    jacobian : array_like, shape (..., 6, n)
        Geometric Jacobians in the base frame of arms whose joints are all revolute.

    Returns
    -------
    ndarray, shape (..., 6, n, n)
        ``out[..., :, i, j]`` is :math:`\\partial J_i / \\partial q_j`.
    """
    return _jacobian_derivative(_geometric_jacobian(jacobian))


def _jacobian_derivative(jac: NDArray[np.float64]) -> NDArray[np.float64]:
    v = np.swapaxes(jac[..., :3, :], -1, -2)  # (..., n, 3)
    w = np.swapaxes(jac[..., 3:, :], -1, -2)
    # cross[..., i, j, :] = w_j x v_i and w_j x w_i
    lin = np.cross(w[..., None, :, :], v[..., :, None, :])
    ang = np.cross(w[..., None, :, :], w[..., :, None, :])
    n = jac.shape[-1]
    lower = np.tril(np.ones((n, n), dtype=bool))  # j <= i
    lin = np.where(lower[..., None], lin, np.swapaxes(lin, -2, -3))
    ang = np.where(lower[..., None], ang, 0.0)
    return np.moveaxis(np.concatenate([lin, ang], axis=-1), -1, -3)


def manipulability(
    jacobian: ArrayLike,
    *,
    task: str | Sequence[int] = "translation",
    weights: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Velocity manipulability ellipsoid :math:`M = J_T W W^T J_T^T`.

    Parameters
    ----------
    jacobian : array_like, shape (..., 6, n)
        Geometric Jacobians (linear rows first).
    task : str or sequence of int
        The rows :math:`T` (:func:`task_rows`): ``"translation"`` (3 x 3, default),
        ``"rotation"``, ``"full"`` (6 x 6) or ``"planar"`` (the first two).
    weights : array_like, shape (n,), optional
        The diagonal of :math:`W`, e.g. the joints' velocity limits; identity if None.

    Returns
    -------
    ndarray, shape (..., r, r)
        ``r = len(task_rows(task))``; positive definite where :math:`J_T` has full row rank.
    """
    jac = _geometric_jacobian(jacobian)
    ww = _weights(weights, jac.shape[-1])
    return _manipulability(jac[..., task_rows(task), :], ww)


def _manipulability(jt: NDArray[np.float64], ww: NDArray[np.float64] | None) -> NDArray:
    left = jt if ww is None else jt * ww
    out = left @ np.swapaxes(jt, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def manipulability_jacobian(
    jacobian: ArrayLike,
    *,
    task: str | Sequence[int] = "translation",
    weights: ArrayLike | None = None,
    derivative: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """The manipulability Jacobian :math:`J_m`, with :math:`vec(\\dot M) = J_m \\dot q`.

    Column ``i`` is :math:`vec(\\partial J_T/\\partial q_i\\, W W^T J_T^T + J_T W W^T
    \\partial J_T/\\partial q_i^T)` (module docstring), Mandel vectorization.

    Parameters
    ----------
    jacobian : array_like, shape (..., 6, n)
        Geometric Jacobians.
    task, weights
        As :func:`manipulability`.
    derivative : array_like, shape (..., 6, n, n), optional
        :math:`\\partial J_i / \\partial q_j` as :func:`jacobian_derivative` returns it,
        for arms that are not all revolute; computed from ``jacobian`` if None.

    Returns
    -------
    ndarray, shape (..., r (r + 1) / 2, n)
    """
    jac = _geometric_jacobian(jacobian)
    ww = _weights(weights, jac.shape[-1])
    if derivative is None:
        dj = _jacobian_derivative(jac)
    else:
        dj = real_array(derivative, "derivative")
        want = jac.shape[:-2] + (6, jac.shape[-1], jac.shape[-1])
        if dj.shape != want:
            raise ValueError(f"derivative must have shape {want} (..., 6, n, n), "
                             f"d J_i / d q_j at [..., :, i, j]; found {dj.shape}")
    rows = task_rows(task)
    return _manipulability_jacobian(jac[..., rows, :], dj[..., rows, :, :], ww)


def _manipulability_jacobian(
    jt: NDArray[np.float64], djt: NDArray[np.float64], ww: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """``jt`` (..., r, n), ``djt`` (..., r, n, n) -> (..., d, n)."""
    right = jt if ww is None else jt * ww
    # dM_j = dJ_j (J W W^T)^T + its transpose, with dJ_j = djt[..., :, :, j]
    dj = np.moveaxis(djt, -1, -3)  # (..., n, r, n): dj[..., j] = dJ/dq_j
    half = dj @ np.swapaxes(right, -1, -2)[..., None, :, :]
    dm = half + np.swapaxes(half, -1, -2)
    return np.swapaxes(kernels.vec(dm), -1, -2)


#: ``S.reshape(9) @ _MANDEL3`` is the Mandel vector of a symmetric 3 x 3 ``S``.
_MANDEL3 = np.zeros((9, 6))
for _k, (_i, _j) in enumerate([(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)]):
    _MANDEL3[3 * _i + _j, _k] = 1.0 if _i == _j else np.sqrt(2.0)
del _k, _i, _j


def _product_rule_tensor() -> NDArray[np.float64]:
    """(108, 6): ``(c_j[:, None] * s_j.reshape(1, 18)).reshape(108) @ T = vec(dM/dq_j)``.

    ``c_j = (v_j, omega_j)`` is a column of the geometric Jacobian and ``s_j`` stacks
    :math:`S_j` over :math:`P_j` (:func:`_translation_ellipsoid`); the entries of
    :math:`[\\omega_j]_\\times S_j - [v_j]_\\times P_j` plus its transpose are bilinear
    in the two, :math:`[u]_\\times[a, b] = \\sum_k \\epsilon_{akb} u_k`.
    """
    eps = np.zeros((3, 3, 3))
    for a, b, c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps[a, b, c], eps[a, c, b] = 1.0, -1.0
    half = np.zeros((6, 6, 3, 3, 3))  # (component of c_j, row of s_j, column, a, column)
    for a in range(3):
        for k in range(3):
            for b in range(3):
                for col in range(3):
                    half[3 + k, b, col, a, col] += eps[a, k, b]
                    half[k, 3 + b, col, a, col] -= eps[a, k, b]
    dm = half + np.swapaxes(half, -1, -2)
    return (dm.reshape(108, 9) @ _MANDEL3)


_PRODUCT_RULE = _product_rule_tensor()
_SUM_MASKS: dict[int, NDArray[np.float64]] = {}


def _sum_mask(n: int) -> NDArray[np.float64]:
    """(n, 6, n): row j sums joints i >= j for the linear rows, i < j for the angular ones."""
    if n not in _SUM_MASKS:
        after = np.triu(np.ones((n, n)))
        mask = np.empty((n, 6, n))
        mask[:, :3] = after[:, None, :]
        mask[:, 3:] = (1.0 - after)[:, None, :]
        _SUM_MASKS[n] = mask
    return _SUM_MASKS[n]


def _translation_ellipsoid(
    jac: NDArray[np.float64], ww: NDArray[np.float64] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The translation ellipsoid of one (6, n) Jacobian and :math:`J_m^T`, without the tensor.

    Summing the product rule over the columns of :func:`jacobian_derivative`,

    .. math:: \\tfrac12 \\partial M / \\partial q_j = [\\omega_j]_\\times S_j
              - [v_j]_\\times P_j, \\qquad
              S_j = \\sum_{i \\ge j} w_i^2 v_i v_i^T, \\quad
              P_j = \\sum_{i < j} w_i^2 \\omega_i v_i^T

    plus its transpose (:math:`w_i` the weights), all :math:`S_j, P_j` in one product
    with a fixed mask and the bilinear map to Mandel coordinates in another; the
    ellipsoid is :math:`M = S_1`. Returns ``M`` (3, 3) and :math:`J_m^T` (n, 6): the
    handful of array operations a 1 kHz control loop can afford.
    """
    n = jac.shape[1]
    mask = _SUM_MASKS.get(n)
    if mask is None:
        mask = _sum_mask(n)
    right = jac[:3].T if ww is None else jac[:3].T * ww[:, None]
    sums = (mask * jac) @ right  # (n, 6, 3): S_j over P_j
    m = sums[0, :3]
    jm_t = (jac.T[:, :, None] * sums.reshape(n, 1, 18)).reshape(n, 108) @ _PRODUCT_RULE
    m = m + m.T
    m *= 0.5
    return m, jm_t


# --------------------------------------------------------------------------- inverses


def _damped_pinv(a: NDArray[np.float64], lam: float) -> NDArray[np.float64]:
    """:math:`A^T (A A^T + \\lambda^2 I)^{-1}`, batched and unvalidated, for the control loop.

    :math:`V \\mathrm{diag}(\\sigma_k / (\\sigma_k^2 + \\lambda^2)) U^T`: the gain along
    every direction is at most :math:`1 / (2\\lambda)`.
    """
    gram = a @ np.swapaxes(a, -1, -2)
    gram[..., np.arange(a.shape[-2]), np.arange(a.shape[-2])] += lam * lam
    return np.swapaxes(np.linalg.solve(gram, a), -1, -2)


# --------------------------------------------------------------------------- errors


def tracking_error(
    current: ArrayLike, desired: ArrayLike, error: Error = "geometric"
) -> NDArray[np.float64]:
    """The ellipsoid error a controller drives to zero, Mandel coordinates.

    .. math:: e = vec(\\mathrm{Log}_M(M_d)) \\;\\; (\\text{geometric}), \\qquad
              e = vec(M_d - M) \\;\\; (\\text{euclidean})

    Both are tangent vectors at :math:`M`, in the coordinates of :math:`vec(\\dot M)`;
    the first points along the affine-invariant geodesic to :math:`M_d`, the second
    along the straight line.

    Parameters
    ----------
    current, desired : array_like, shape (..., r, r)
        SPD matrices :math:`M` and :math:`M_d`.
    error : {"geometric", "euclidean"}
    """
    one_of(error, "error", ERRORS)
    if error == "geometric":
        return manifold.vec(manifold.log_map(base=current, point=desired))
    cur = manifold.check_spd(current, "current")
    des = manifold.check_spd(desired, "desired")
    return kernels.vec(des - cur)


# --------------------------------------------------------------------------- control


def _log_map(base: NDArray[np.float64], point: NDArray[np.float64]) -> NDArray[np.float64]:
    """:math:`\\mathrm{Log}_M(M_d) = (M V) \\log\\Lambda\\, (M V)^T`, :math:`M_d V = M V \\Lambda`.

    The affine-invariant logarithm of :func:`spd_envs.manifold.log_map` from the
    generalized eigenproblem of the pencil :math:`(M_d, M)` with :math:`V^T M V = I`
    (LAPACK ``dsygv``): :math:`M^{-1} M_d = V \\Lambda V^{-1}` and :math:`V^{-1} = V^T M`,
    so :math:`M \\log(M^{-1} M_d) = M V \\log\\Lambda\\, V^T M`. One LAPACK call and two
    products, without the validation and rescaling of the public function (whose cost
    would dominate a 1 kHz control step). Reads the lower triangles only.
    """
    w, v, info = lapack.dsygv(point, base)
    if info > w.shape[0]:
        raise ValueError(f"the current ellipsoid is not positive definite (LAPACK dsygv "
                         f"info {info}): the arm is at a singular configuration")
    if info or w[0] <= 0:
        raise ValueError("the desired ellipsoid must be positive definite; found eigenvalues "
                         f"{w} of its whitened form")
    mv = base @ v
    return (mv * np.log(w)) @ mv.T


@dataclass(frozen=True)
class ManipulabilityController:
    """Joint velocities that track a manipulability ellipsoid (module docstring).

    Parameters
    ----------
    mode : {"main", "secondary", "posture"}
        ``"main"``: the ellipsoid is the only task; ``"secondary"``: below the tip
        task; ``"posture"``: the tip task with :math:`K_q (q_{rest} - q)` in its null
        space and no ellipsoid task (the baseline).
    error : {"geometric", "euclidean"}
        :func:`tracking_error` of the ellipsoid task.
    gain : float
        :math:`K_m`, 1/s.
    position_gain : float
        :math:`K_p` of the tip task, 1/s.
    posture_gain : float
        :math:`K_q` of the posture, 1/s (``"posture"`` mode).
    rest_posture : array_like, optional
        :math:`q_{rest}` (``"posture"`` mode).
    damping : float
        :math:`\\lambda` of the damped inverse of :math:`J_m` (units of :math:`J_m`,
        m^2/rad for the translation ellipsoid).
    position_damping : float
        :math:`\\lambda` of the damped inverse of the tip Jacobian (m/rad).
    nullspace : {"projected", "task-priority"}
        How the secondary task enters the tip task's null space.
    task, weights
        The ellipsoid, as :func:`manipulability`.
    tip_task : str or sequence of int
        Rows of the geometric Jacobian of the tip task (:func:`task_rows`):
        ``"translation"`` (default) or ``"planar"`` for a planar arm.
    lower, upper : array_like, optional
        Joint limits, radians; both or neither.
    """

    mode: Mode = "main"
    error: Error = "geometric"
    gain: float = 3.0
    position_gain: float = 8.0
    posture_gain: float = 1.0
    rest_posture: ArrayLike | None = None
    damping: float = 1e-3
    position_damping: float = 1e-3
    nullspace: NullspaceForm = "projected"
    task: str | Sequence[int] = "translation"
    weights: ArrayLike | None = None
    tip_task: str | Sequence[int] = "translation"
    lower: ArrayLike | None = None
    upper: ArrayLike | None = None
    _rows: tuple[int, ...] = field(init=False, repr=False)
    _tip_rows: tuple[int, ...] = field(init=False, repr=False)
    _tip_index: slice | list[int] = field(init=False, repr=False)
    _ww: NDArray[np.float64] | None = field(init=False, repr=False, default=None)
    _mandel_gain: NDArray[np.float64] = field(init=False, repr=False)
    _translation: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        one_of(self.mode, "mode", MODES)
        one_of(self.error, "error", ERRORS)
        one_of(self.nullspace, "nullspace", NULLSPACE_FORMS)
        for name in ("gain", "position_gain", "posture_gain"):
            positive_float(getattr(self, name), name)
        for name in ("damping", "position_damping"):
            value = finite_float(getattr(self, name), name)
            if value < 0:
                raise ValueError(f"{name} must be >= 0; found {value}")
        object.__setattr__(self, "_rows", task_rows(self.task))
        tip = task_rows(self.tip_task)
        if max(tip) > 2:
            raise ValueError(f"tip_task must select position rows 0-2; found {list(tip)}")
        object.__setattr__(self, "_tip_rows", tip)
        contiguous = tip == tuple(range(len(tip)))
        object.__setattr__(self, "_tip_index", slice(0, len(tip)) if contiguous else list(tip))
        if self.weights is not None:
            object.__setattr__(self, "_ww", _weights(self.weights, np.size(self.weights)))
        object.__setattr__(self, "_mandel_gain", self.gain * _MANDEL3)
        object.__setattr__(self, "_translation", self._rows == TASKS["translation"])
        if (self.lower is None) != (self.upper is None):
            raise ValueError("lower and upper must be given together (joint limits, "
                             "radians); found only one")
        if self.lower is not None:
            lo, hi = real_array(self.lower, "lower"), real_array(self.upper, "upper")
            if lo.shape != hi.shape or lo.ndim != 1 or np.any(lo >= hi):
                raise ValueError("lower and upper must be vectors of one length with "
                                 f"lower < upper; found {lo} and {hi}")
            object.__setattr__(self, "lower", lo)
            object.__setattr__(self, "upper", hi)
        if self.mode == "posture":
            if self.rest_posture is None:
                raise ValueError("mode='posture' needs rest_posture (the joint posture "
                                 "held in the tip task's null space); found None")
            object.__setattr__(self, "rest_posture", real_array(self.rest_posture,
                                                                "rest_posture"))

    # ------------------------------------------------------------------ one step

    def velocity(
        self,
        q: NDArray[np.float64],
        jacobian: NDArray[np.float64],
        desired: NDArray[np.float64] | None,
        *,
        position: NDArray[np.float64] | None = None,
        target: NDArray[np.float64] | None = None,
        target_velocity: NDArray[np.float64] | None = None,
        dt: float | None = None,
        current: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Joint velocity at ``q`` (no validation: the inner loop of :func:`track`).

        Parameters
        ----------
        q : ndarray, shape (n,)
        jacobian : ndarray, shape (6, n)
            Geometric Jacobian at ``q``.
        desired : ndarray, shape (r, r) or None
            :math:`M_d` (None in ``"posture"`` mode).
        position, target, target_velocity : ndarray, shape (3,), optional
            Tip position :math:`x`, :math:`x_d` and :math:`\\dot x_d` (tip task).
        dt : float, optional
            The step the velocity is applied for; with joint limits, a joint whose
            step would cross its limit is stopped at it (clamping).
        current : ndarray, shape (r, r), optional
            :math:`M(q)` if the caller has it already.
        """
        return self._step(q, jacobian, desired, position, target, target_velocity, dt,
                          current)[0]

    def _step(self, q, jacobian, desired, position, target, target_velocity, dt,
              current=None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`velocity` and the ellipsoid :math:`M(q)` (``current`` if given)."""
        parts = self._parts(q, jacobian, desired, position, target, target_velocity, current)
        qdot = self._solve(parts, None, None)
        if self.lower is None or dt is None:
            return qdot, parts["M"]
        nxt = q + qdot * dt
        if not (np.count_nonzero(nxt > self.upper) or np.count_nonzero(nxt < self.lower)):
            return qdot, parts["M"]
        n = q.shape[0]
        active = np.ones(n, dtype=bool)
        fixed = np.zeros(n)
        for _ in range(n):
            over = active & ((nxt > self.upper) | (nxt < self.lower))
            if not over.any():
                return qdot, parts["M"]
            fixed[over] = (np.clip(nxt[over], self.lower[over], self.upper[over]) - q[over]) / dt
            active &= ~over
            if not active.any():
                return fixed, parts["M"]
            qdot = fixed.copy()
            qdot[active] = self._solve(parts, active, fixed)
            nxt = q + qdot * dt
        return qdot, parts["M"]

    def _parts(self, q, jacobian, desired, position, target, target_velocity,
               current) -> dict:
        parts: dict = {"q": q}
        if self.mode != "main":
            rows = self._tip_index
            xr = self.position_gain * (target[rows] - position[rows])
            if target_velocity is not None:
                xr = xr + target_velocity[rows]
            parts["J"] = jacobian[rows]
            parts["xr"] = xr
        ww = self._ww
        if self.mode == "posture":
            parts["M"] = (_manipulability(jacobian[self._rows, :], ww) if current is None
                          else current)
            return parts
        if self._translation:
            M, jm_t = _translation_ellipsoid(jacobian, ww)
            M = M if current is None else current
            parts["Jm"] = jm_t.T
            diff = _log_map(M, desired) if self.error == "geometric" else desired - M
            parts["em"] = diff.reshape(9) @ self._mandel_gain
        else:
            jt = jacobian[self._rows, :]
            M = _manipulability(jt, ww) if current is None else current
            parts["Jm"] = _manipulability_jacobian(
                jt, _jacobian_derivative(jacobian)[self._rows, :, :], ww)
            diff = _log_map(M, desired) if self.error == "geometric" else desired - M
            parts["em"] = self.gain * kernels.vec(diff)
        parts["M"] = M
        return parts

    def _solve(self, parts: dict, active: NDArray[np.bool_] | None,
               fixed: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """The tasks solved for the ``active`` joints, the others moving at ``fixed``."""
        if active is None:
            j, xr = parts.get("J"), parts.get("xr")
            jm, em = parts.get("Jm"), parts.get("em")
        else:
            j = parts["J"][:, active] if "J" in parts else None
            xr = parts["xr"] - parts["J"] @ fixed if "J" in parts else None
            jm = parts["Jm"][:, active] if "Jm" in parts else None
            em = parts["em"] - parts["Jm"] @ fixed if "Jm" in parts else None
        if self.mode == "main":
            return _dls(jm, em, self.damping)
        qdot, proj = _tip_task(j, xr, self.position_damping)
        if self.mode == "posture":
            q = parts["q"] if active is None else parts["q"][active]
            rest = self.rest_posture if active is None else self.rest_posture[active]
            return qdot + proj @ (self.posture_gain * (rest - q))
        if self.nullspace == "projected":
            # the published law: the gain K_m applies to J_m^+ vec(Log), inside em here
            return qdot + proj @ _dls(jm, em, self.damping)
        return qdot + _dls(jm @ proj, em - jm @ qdot, self.damping)


def _tip_task(j: NDArray[np.float64], xr: NDArray[np.float64],
              lam: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_dls` of the tip task and its :func:`_nullspace_projector`, one Gram matrix."""
    gram = j @ j.T
    if lam == 0:
        qdot = np.linalg.pinv(j) @ xr
    else:
        _, x, info = lapack.dposv(gram + (lam * lam) * _eye(gram.shape[0]), xr)
        qdot = np.linalg.pinv(j) @ xr if info else j.T @ x
    _, y, info = lapack.dposv(gram, j)
    if info:
        return qdot, _eye(j.shape[1]) - np.linalg.pinv(j) @ j
    return qdot, _eye(j.shape[1]) - j.T @ y


_EYES: dict[int, NDArray[np.float64]] = {}


def _eye(n: int) -> NDArray[np.float64]:
    """A shared, read-only identity of size ``n`` (the loop makes one per step otherwise)."""
    eye = _EYES.get(n)
    if eye is None:
        eye = _EYES[n] = np.eye(n)
        eye.flags.writeable = False
    return eye


def _nullspace_projector(j: NDArray[np.float64]) -> NDArray[np.float64]:
    """:math:`I - J^{+} J` with the exact :math:`J^{+} = J^T (J J^T)^{-1}` (Cholesky solve)."""
    _, x, info = lapack.dposv(j @ j.T, j)
    if info:
        return np.eye(j.shape[1]) - np.linalg.pinv(j) @ j
    return np.eye(j.shape[1]) - j.T @ x


def _dls(a: NDArray[np.float64], b: NDArray[np.float64], lam: float) -> NDArray[np.float64]:
    """:math:`A^{+} b` by damped least squares; the Moore-Penrose solution for ``lam = 0``.

    :math:`A^T (A A^T + \\lambda^2 I)^{-1} b` by LAPACK's Cholesky solve (``dposv``),
    falling back to the pseudo-inverse where :math:`A A^T + \\lambda^2 I` is singular.
    """
    if lam == 0:
        return np.linalg.pinv(a) @ b
    gram = a @ a.T
    gram.flat[:: gram.shape[0] + 1] += lam * lam
    _, x, info = lapack.dposv(gram, b)
    if info:
        return np.linalg.pinv(a) @ b
    return a.T @ x


# --------------------------------------------------------------------------- fast loop


#: Smallest pivot ``mju_cholFactor`` accepts: it counts pivots below ``mindiag`` as rank
#: lost, so at 0 an exactly zero pivot passes (and the solve divides by it); LAPACK's
#: ``dposv`` refuses pivots <= 0.
_PIVOT = float(np.finfo(np.float64).tiny)


class _TranslationStepper:
    """:meth:`ManipulabilityController._step` for the translation ellipsoid, in place.

    The same law as :meth:`ManipulabilityController._solve` (the tests compare the two)
    on preallocated arrays, with MuJoCo's ``mju_*`` routines for the small products
    and Cholesky solves (numpy's per-call overhead exceeds their arithmetic), the null
    space projector applied to vectors rather than formed where the law allows, and
    the joint limits checked on Python floats. A step whose joints would cross a limit,
    or whose Gram matrix is not positive definite, is handed to the general
    :meth:`~ManipulabilityController._step` (clamping, pseudo-inverse fall-backs).
    """

    def __init__(self, controller: ManipulabilityController, n: int) -> None:
        self.c = controller
        self.n = n
        self.mode = controller.mode
        self.geometric = controller.error == "geometric"
        self.task_priority = controller.nullspace == "task-priority"
        self.ww = controller._ww
        self.mandel_gain = controller._mandel_gain
        lam, lam_p = controller.damping, controller.position_damping
        self.damping6 = (lam * lam) * np.eye(6).reshape(36)
        self.damping3 = (lam_p * lam_p) * np.eye(3).reshape(9)
        self.kp = controller.position_gain
        self.kq = controller.posture_gain
        self.rest = (None if controller.rest_posture is None
                     else np.ascontiguousarray(controller.rest_posture, dtype=np.float64))
        self.limits = (None if controller.lower is None
                       else (controller.lower.tolist(), controller.upper.tolist()))
        self.gram6 = np.empty((6, 6))
        self.raw3 = np.empty((3, 3))
        self.gram3 = np.empty((3, 3))
        self.chol3 = np.empty((3, 3))
        self.a = np.empty((6, n))
        self.proj = np.empty((n, n))
        self.j = np.empty((3, n))
        self.em = np.empty(6)
        self.x6 = np.empty(6)
        self.x3 = np.empty(3)
        self.w3 = np.empty(3)
        self.xr = np.empty(3)
        self.qdot = np.empty(n)
        self.z = np.empty(n)
        self.m = np.empty((3, 3))
        self.mask = _sum_mask(n)
        self.masked = np.empty((n, 6, n))
        self.sums = np.empty((6 * n, 3))
        self.bilinear = np.empty((n, 6, 18))
        self.jm_t = np.empty((n, 6))
        self.mv = np.empty((3, 3))
        self.scaled = np.empty((3, 3))
        self.diff = np.empty((3, 3))

    def __call__(self, q, jacobian, desired, position, target, target_velocity, dt):
        c = self.c
        mode = self.mode
        if mode == "posture":
            if self.ww is None:
                j = self.j
                j[:] = jacobian[:3]
                m = self.m
                mujoco.mju_mulMatMatT(m, j, j)
            else:
                m = _manipulability(jacobian[:3], self.ww)
        else:
            m, jm_t = self._ellipsoid(jacobian)
            if self.geometric:
                diff = self._log_map(m, desired)
            else:
                diff = self.diff
                np.subtract(desired, m, out=diff)
            np.dot(diff.reshape(9), self.mandel_gain, out=self.em)
        if mode == "main":
            qdot = self._dls_t(jm_t, self.em, self.qdot)
        else:
            qdot = self._secondary(q, jacobian, position, target, target_velocity,
                                   None if mode == "posture" else jm_t)
        if qdot is None:
            return c._step(q, jacobian, desired, position, target, target_velocity, dt, m)
        nxt = q + qdot * dt
        if self.limits is not None:
            lower, upper = self.limits
            for value, lo, hi in zip(nxt.tolist(), lower, upper):
                if value > hi or value < lo:
                    return c._step(q, jacobian, desired, position, target,
                                   target_velocity, dt, m)
        return qdot, m

    def _ellipsoid(self, jac):
        """:func:`_translation_ellipsoid` into the stepper's arrays (``np.dot`` with ``out``)."""
        n = self.n
        right = jac[:3].T if self.ww is None else jac[:3].T * self.ww[:, None]
        np.multiply(self.mask, jac, out=self.masked)
        sums = self.sums
        np.dot(self.masked.reshape(6 * n, n), right, out=sums)
        np.multiply(jac.T[:, :, None], sums.reshape(n, 1, 18), out=self.bilinear)
        np.dot(self.bilinear.reshape(n, 108), _PRODUCT_RULE, out=self.jm_t)
        m = self.m
        np.add(sums[:3], sums[:3].T, out=m)
        m *= 0.5
        return m, self.jm_t

    def _log_map(self, base, point):
        """:func:`_log_map` into the stepper's arrays."""
        w, v, info = lapack.dsygv(point, base)
        if info or w[0] <= 0:
            return _log_map(base, point)  # raises the error of the general function
        mv, diff = self.mv, self.diff
        np.dot(base, v, out=mv)
        np.multiply(mv, np.log(w), out=self.scaled)
        np.dot(self.scaled, mv.T, out=diff)
        return diff

    def _dls_t(self, a_t, b, out):
        """:func:`_dls` of :math:`A` = ``a_t.T`` (``a_t`` (n, 6) contiguous), into ``out``."""
        gram = self.gram6
        mujoco.mju_mulMatTMat(gram, a_t, a_t)
        gram.reshape(36)[:] += self.damping6
        if mujoco.mju_cholFactor(gram, _PIVOT) < 6:
            return None
        mujoco.mju_cholSolve(self.x6, gram, b)
        mujoco.mju_mulMatVec(out, a_t, self.x6)
        return out

    def _secondary(self, q, jacobian, position, target, target_velocity, jm_t):
        """The tip task and the null space law of :meth:`ManipulabilityController._solve`."""
        j, xr, qdot = self.j, self.xr, self.qdot
        j[:] = jacobian[:3]
        mujoco.mju_sub3(xr, target, position)
        mujoco.mju_scl3(xr, xr, self.kp)
        if target_velocity is not None:
            mujoco.mju_addTo3(xr, target_velocity)
        raw, gram, chol = self.raw3, self.gram3, self.chol3
        mujoco.mju_mulMatMatT(raw, j, j)
        chol[:] = raw
        chol.reshape(9)[:] += self.damping3
        gram[:] = raw
        if mujoco.mju_cholFactor(chol, _PIVOT) < 3 or mujoco.mju_cholFactor(gram, _PIVOT) < 3:
            return None
        mujoco.mju_cholSolve(self.x3, chol, xr)
        mujoco.mju_mulMatTVec(qdot, j, self.x3)  # J^+ x_r, damped
        if jm_t is None:
            z = self.z
            np.subtract(self.rest, q, out=z)
            z *= self.kq
            return self._project_add(z, qdot)
        if not self.task_priority:
            z = self._dls_t(jm_t, self.em, self.z)
            return None if z is None else self._project_add(z, qdot)
        # task-priority: A = J_m N with N = I - J^T (J J^T)^{-1} J, formed explicitly
        proj = self.proj
        _, y, info = lapack.dposv(raw, j)
        if info:
            return None
        np.matmul(j.T, y, out=proj)
        np.negative(proj, out=proj)
        proj.reshape(-1)[:: self.n + 1] += 1.0
        a = self.a
        mujoco.mju_mulMatTMat(a, jm_t, proj)
        em = self.em
        em -= jm_t.T @ qdot
        gram6 = self.gram6
        mujoco.mju_mulMatMatT(gram6, a, a)
        gram6.reshape(36)[:] += self.damping6
        if mujoco.mju_cholFactor(gram6, _PIVOT) < 6:
            return None
        mujoco.mju_cholSolve(self.x6, gram6, em)
        z = self.z
        mujoco.mju_mulMatTVec(z, a, self.x6)
        qdot += z
        return qdot

    def _project_add(self, z, qdot):
        """``qdot + (I - J^+ J) z`` with the exact :math:`J^+ = J^T (J J^T)^{-1}`."""
        w3 = self.w3
        mujoco.mju_mulMatVec(w3, self.j, z)
        mujoco.mju_cholSolve(self.x3, self.gram3, w3)
        qdot += z
        mujoco.mju_mulMatTVec(z, self.j, self.x3)
        qdot -= z
        return qdot


# --------------------------------------------------------------------------- the loop


@dataclass(frozen=True)
class TrackingResult:
    """A tracking run: one row per control step, the state before the step.

    Attributes
    ----------
    t : ndarray, shape (T,)
    q : ndarray, shape (T, n)
    position : ndarray, shape (T, 3)
        Tip positions.
    manipulability : ndarray, shape (T, r, r)
    distance : ndarray, shape (T,)
        Affine-invariant distance :math:`\\|\\log(M_d^{-1/2} M M_d^{-1/2})\\|_F` to the
        desired ellipsoid of the step (NaN in ``"posture"`` mode without a desired one).
    position_error : ndarray, shape (T,)
        :math:`\\|x_d - x\\|` over the tip task's rows, metres (NaN without a tip task).
    control_loop : str
        The loop that ran: ``"c"`` (the compiled step) or ``"python"``.
    control_loop_fallback : str or None
        Why ``"auto"`` ran the numpy loop (no compiler, a controller the compiled step
        does not cover...); None otherwise.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    position: NDArray[np.float64]
    manipulability: NDArray[np.float64]
    distance: NDArray[np.float64]
    position_error: NDArray[np.float64]
    control_loop: str = "python"
    control_loop_fallback: str | None = None


def _per_step(value: ArrayLike | None, name: str, n_steps: int, shape: tuple[int, ...]):
    """A constant broadcast to every step, or one value per step, as float arrays."""
    if value is None:
        return None
    arr = real_array(value, name)
    if arr.shape == shape:
        return np.broadcast_to(arr, (n_steps,) + shape)
    if arr.shape == (n_steps,) + shape:
        return arr
    raise ValueError(f"{name} must have shape {shape} (constant) or {(n_steps,) + shape} "
                     f"(one per step); found {arr.shape}")


def track(
    kinematics: Kinematics,
    q0: ArrayLike,
    controller: ManipulabilityController,
    *,
    n_steps: int,
    dt: float,
    desired: ArrayLike | None = None,
    target: ArrayLike | None = None,
    target_velocity: ArrayLike | None = None,
    control_loop: str | None = None,
) -> TrackingResult:
    """Integrate the controller's joint velocity, :math:`q \\leftarrow q + \\dot q\\, dt`.

    Parameters
    ----------
    kinematics : callable
        ``kinematics(q) -> (tip_position (3,), geometric_jacobian (6, n))``, e.g.
        :meth:`spd_envs.robot.planar.PlanarArm.kinematics`.
    q0 : array_like, shape (n,)
    controller : ManipulabilityController
    n_steps : int
        Control steps; the result holds the states before each of them.
    dt : float
        Control period, seconds.
    desired : array_like, shape (r, r) or (n_steps, r, r)
        :math:`M_d`, constant or a profile (required unless ``mode="posture"``).
    target, target_velocity : array_like, shape (3,) or (n_steps, 3), optional
        :math:`x_d` and :math:`\\dot x_d` of the tip task (``target`` required
        unless ``mode="main"``); a constant target is held.
    control_loop : {"auto", "python", "c"}, optional
        The loop, as the robot environments' switch (None: the environment variable
        ``SPD_ENVS_CONTROL_LOOP``, else ``"auto"``). ``"c"``: the compiled step of
        :mod:`spd_envs.robot.compiled_tracking` (the translation ellipsoid and tip task,
        damped inverses), with a :class:`~spd_envs.robot.kinematics.PandaModel`'s
        ``tip_kinematics`` MuJoCo's kinematics in the same call; the steps it does not
        take (a joint clamped at its limit, a singular Gram matrix) go through the
        controller's numpy step; :class:`~spd_envs.robot.compiled_loop.CompiledLoopUnavailable`
        where it cannot run. ``"python"``: the numpy loop, the reference (equal to
        round-off, the products summed in another order). ``"auto"``: the compiled step
        where it applies and builds (one warning if it does not build), else numpy.

    Returns
    -------
    TrackingResult
    """
    q = real_array(q0, "q0").copy()
    if q.ndim != 1:
        raise ValueError(f"q0 must be a joint vector of shape (n,); found {q.shape}")
    n_steps = int(n_steps)
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1; found {n_steps}")
    dt = positive_float(dt, "dt")
    r = len(controller._rows)
    if desired is None and controller.mode != "posture":
        raise ValueError(f"mode={controller.mode!r} needs desired (the ellipsoid M_d); "
                         "found None")
    if target is None and controller.mode != "main":
        raise ValueError(f"mode={controller.mode!r} needs target (the tip position x_d); "
                         "found None")
    des = _per_step(desired, "desired", n_steps, (r, r))
    if des is not None:
        manifold.check_spd(des, "desired")
    tgt = _per_step(target, "target", n_steps, (3,))
    vel = _per_step(target_velocity, "target_velocity", n_steps, (3,))
    if controller.lower is not None and controller.lower.shape != q.shape:
        raise ValueError(f"the controller's joint limits are for {controller.lower.shape[0]} "
                         f"joints; q0 has {q.shape[0]}")
    qs = np.empty((n_steps, q.size))
    xs = np.empty((n_steps, 3))
    ms = np.empty((n_steps, r, r))
    loop, fallback = _compiled_tracker(control_loop, controller, kinematics, qs, xs, ms, dt,
                                       des, tgt, vel)
    if loop is not None:
        _track_compiled(loop, kinematics, q, controller, qs, xs, ms, dt, des, tgt, vel)
    else:
        _track_python(kinematics, q, controller, qs, xs, ms, dt, des, tgt, vel)
    dist = (manifold.affine_invariant(des, ms) if des is not None
            else np.full(n_steps, np.nan))
    rows = list(controller._tip_rows)
    perr = (np.linalg.norm(tgt[:, rows] - xs[:, rows], axis=1)
            if tgt is not None and controller.mode != "main" else np.full(n_steps, np.nan))
    return TrackingResult(t=dt * np.arange(n_steps), q=qs, position=xs, manipulability=ms,
                          distance=np.asarray(dist), position_error=perr,
                          control_loop="python" if loop is None else "c",
                          control_loop_fallback=fallback)


def _compiled_tracker(control_loop, controller, kinematics, qs, xs, ms, dt, des, tgt, vel):
    """The compiled step's :class:`~spd_envs.robot.compiled_tracking.Tracker` for this run,
    or None and the reason for the numpy loop (None if asked for): ``control_loop``
    resolved as the robot environments' switch."""
    choice = compiled_loop.resolve_control_loop(control_loop)
    if choice == "python":
        return None, None
    if mujoco is None:
        reason = "the robot extra (mujoco) is not installed"
    else:
        why = compiled_tracking.unsupported(controller, qs.shape[1])
        reason = (None if why is None
                  else f"the compiled tracking step cannot run this controller: {why}")
    if reason is not None:
        if choice == "c":
            raise compiled_loop.CompiledLoopUnavailable(
                f"control_loop='c' was asked for, but {reason}")
        return None, reason
    lib, reason = native.select(choice, compiled_tracking.load, argument="control_loop",
                                warn=_warn_fallback,
                                error=compiled_loop.CompiledLoopUnavailable)
    if lib is None:
        return None, reason
    from spd_envs.robot.kinematics import N_JOINTS, PandaModel

    arm = getattr(kinematics, "__self__", None)
    if (isinstance(arm, PandaModel) and getattr(kinematics, "__func__", None)
            is PandaModel.tip_kinematics and qs.shape[1] == N_JOINTS):
        return compiled_tracking.Tracker(lib, controller, qs, xs, ms, dt, des, tgt, vel,
                                         model=arm.model, data=arm.data,
                                         site=arm.site), None
    return compiled_tracking.Tracker(lib, controller, qs, xs, ms, dt, des, tgt, vel), None


def _warn_fallback(reason: str) -> None:
    native.warn_fallback("spd_envs.robot: the compiled tracking step", reason,
                         env_var=compiled_loop.CONTROL_LOOP_ENV, instead="the numpy step",
                         stacklevel=5)


def _track_compiled(loop, kinematics, q, controller, qs, xs, ms, dt, des, tgt, vel) -> None:
    """The loop of :func:`track` with the compiled step; the steps it leaves in numpy.

    With the Panda's kinematics the kernel runs until a step it does not take; else
    each step calls ``kinematics`` in Python, then the kernel.
    """
    n_steps = qs.shape[0]

    def general(k, x, jac):
        return controller._step(qs[k], jac, None if des is None else des[k], x,
                                None if tgt is None else tgt[k],
                                None if vel is None else vel[k], dt, ms[k].copy())

    if loop.ctx.m:
        qs[0] = q
        k = loop.run(0)
        while k < n_steps:
            qdot, ms[k] = general(k, xs[k].copy(), loop.jac.copy())
            if k + 1 < n_steps:
                qs[k + 1] = qs[k] + qdot * dt
            k = loop.run(k + 1) if k + 1 < n_steps else n_steps
        return
    jac_c, step = loop.jac, loop.step
    for k in range(n_steps):
        x, jac = kinematics(q)
        qs[k] = q
        xs[k] = x
        jac_c[:] = jac
        if step(k):
            q = loop.next.copy()
        else:
            qdot, ms[k] = general(k, x, jac)
            q = q + qdot * dt


def _track_python(kinematics, q, controller, qs, xs, ms, dt, des, tgt, vel) -> None:
    """The loop of :func:`track` in Python: the in-place stepper or the general step."""
    step = controller._step
    if (mujoco is not None and controller._translation and controller.damping > 0
            and controller.position_damping > 0 and controller._tip_index == slice(0, 3)):
        step = _TranslationStepper(controller, q.size)
    for k in range(qs.shape[0]):
        x, jac = kinematics(q)
        qs[k] = q
        xs[k] = x
        qdot, ms[k] = step(q, jac, None if des is None else des[k], x,
                           None if tgt is None else tgt[k], None if vel is None else vel[k],
                           dt)
        q = q + qdot * dt

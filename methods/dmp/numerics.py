"""Numerics of the geometry-aware SPD-DMP as free functions.

The canonical system, the radial basis functions, the forcing-term
regression and one integration step of the transformation system of
Section III of Abu-Dakka & Kyrki (ICRA 2020), with the departures from the
paper's text described in docs/conventions.md ("State velocity", "Forcing
term scaling", "Goal filter", "Phase", "Discretization", "Whitened tangent
coordinates"). :class:`methods.SPDDMP` only holds parameters and state
and calls these functions.

**The frame.** The paper expresses velocities, goal terms and forcing terms
in the tangent space at the first sample :math:`X_1` (the *base*). The
affine-invariant Log and Exp maps and the parallel transport commute with
the congruence :math:`X \\mapsto W X W^T` (it is an isometry), so with
:math:`W = X_1^{-1/2}` every state :math:`Y = W X W` lives in a frame where
the base is the identity. There the operations of the paper collapse to

.. math::

    B_{Y \\to I}(\\mathrm{Log}_Y(G)) = \\mathrm{logm}(Y^{-1/2} G Y^{-1/2}),
    \\qquad
    \\mathrm{Exp}_Y(B_{I \\to Y}(V)) = Y^{1/2} \\mathrm{expm}(V) Y^{1/2},

because :math:`B_{I \\to Y}(V) = Y^{1/2} V Y^{1/2}`. A tangent vector
:math:`V` at :math:`X_1` appears in the frame as :math:`W V W`, whose Mandel
vector is its whitened coordinate (see "Whitened tangent coordinates" in
docs/conventions.md). Every step therefore costs one
square root of the state and two spectral functions, and the result is the
paper's step :math:`X \\leftarrow \\mathrm{Exp}_X(B_{X_1 \\to X}(mat(z))\\,
\\delta t / \\tau)` exactly (checked against the public functions of
:mod:`spd_envs.manifold` in the tests).

Inner loops use the private kernels of :mod:`spd_envs.manifold` (no input
validation); the public entry points of :class:`methods.SPDDMP` validate.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from methods.dmp import compiled_rollout
from spd_envs.geometry import spd2
from spd_envs.geometry.kernels import (
    apply,
    congruence,
    sqrt_invsqrt,
    vec,
    whitened_exp,
    whitened_log,
)

__all__ = [
    "phase",
    "rbf_basis",
    "forcing_features",
    "ridge_weights",
    "to_frame",
    "from_frame",
    "frame_velocities",
    "goal_terms",
    "forcing_targets",
    "integration_step",
    "rollout",
    "rollout2_batched_kernel",
    "max_stable_step",
    "StepSizeWarning",
    "single_step",
    "goal_filter_fractions",
]

_SQRT2 = math.sqrt(2.0)
#: Below this, exp underflows to exactly 0.0 (e^-746 < 2^-1076, a quarter of the
#: smallest subnormal).
_EXP_ZERO = -746.0


# ---------------------------------------------------------------------------
# Canonical system and basis functions
# ---------------------------------------------------------------------------


def phase(t: ArrayLike, *, tau: float, alpha_x: float, t0: float = 0.0) -> NDArray[np.float64]:
    """Exact solution of the canonical system, eq. (3) of the paper.

    .. math:: \\tau \\dot x = -\\alpha_x x,\\quad x(t_0) = 1
              \\;\\Rightarrow\\; x(t) = \\exp(-\\alpha_x (t - t_0) / \\tau)

    The same function serves fitting and reproduction (see "Phase" in
    docs/conventions.md), so the forcing
    term sees the same phase at the same time in both.

    Parameters
    ----------
    t : array_like, shape (T,)
        Times in seconds.
    tau : float
        Time constant in seconds (the movement duration by default in SPDDMP).
    alpha_x : float
        Decay rate of the phase.
    t0 : float
        Time at which the phase is 1.

    Returns
    -------
    ndarray, shape (T,)
    """
    t = np.asarray(t, dtype=np.float64)
    return np.exp(-alpha_x * ((t - t0) / tau))


def rbf_basis(n_basis: int, alpha_x: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centres and widths of the radial basis functions (Section II-A of the paper).

    .. math:: c_i = \\exp\\Big(-\\alpha_x \\frac{i - 1}{N - 1}\\Big),\\qquad
              h_i = \\frac{1}{(c_{i+1} - c_i)^2},\\quad h_N = h_{N-1}

    so that the centres are evenly spaced in time over ``[t0, t0 + tau]``.

    Parameters
    ----------
    n_basis : int
        Number N of basis functions, >= 2.
    alpha_x : float
        Decay rate of the phase.

    Returns
    -------
    centers, widths : ndarray, shape (N,)
    """
    centers = np.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))
    gaps = np.diff(centers)
    widths = np.empty(n_basis)
    widths[:-1] = 1.0 / gaps**2
    widths[-1] = widths[-2]
    return centers, widths


def forcing_features(
    x: ArrayLike, centers: NDArray[np.float64], widths: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Normalized, phase-weighted activations: the design matrix of eqs. (4), (14).

    .. math:: \\phi_i(x) = \\frac{\\Psi_i(x)}{\\sum_j \\Psi_j(x)}\\, x,\\qquad
              \\Psi_i(x) = \\exp(-h_i (x - c_i)^2)

    so that the forcing term is :math:`\\mathcal{F}(x) = \\phi(x)^T W`.

    Parameters
    ----------
    x : array_like, shape (...)
        Phases in ``(0, 1]``.
    centers, widths : ndarray, shape (N,)
        From :func:`rbf_basis`.

    Returns
    -------
    ndarray, shape (..., N)
    """
    x = np.asarray(x, dtype=np.float64)[..., None]
    psi = x - centers
    psi *= psi
    psi *= -widths
    # Shifting the exponents by their maximum leaves the ratio unchanged and
    # keeps the sum away from zero far from every centre (small phases).
    psi -= psi.max(axis=-1, keepdims=True)
    # exp is exactly 0 below _EXP_ZERO (far from a centre: a quarter of the entries
    # on the paper's demonstration); leaving those at 0 gives the same values
    # without libm's slow underflow path, a third of the time of the exponentials
    out = np.zeros_like(psi)
    np.exp(psi, out=out, where=~(psi < _EXP_ZERO))
    out *= x / out.sum(axis=-1, keepdims=True)
    return out


#: Largest m * n * k of a matrix product that OpenBLAS runs on one thread.
_SINGLE_THREAD_GEMM = 262_143


def _block_rows(n_rows: int, inner: int, outer: int) -> range:
    """Starts of row blocks whose products stay on one BLAS thread.

    A multithreaded BLAS splits a product over its threads once
    ``rows * inner * outer`` passes a threshold; on a loaded machine waiting
    for them costs ten times the product itself, and from about 3,500
    samples it made fitting and reproduction grow faster than linearly.
    """
    return range(0, n_rows, max(1, _SINGLE_THREAD_GEMM // max(1, inner * outer)))


def _gram(features: NDArray[np.float64], other: NDArray[np.float64] | None = None) -> NDArray:
    """:math:`\\Phi^T B` (:math:`\\Phi^T \\Phi` by default), summed over row blocks."""
    other = features if other is None else other
    starts = _block_rows(features.shape[0], features.shape[1], other.shape[1])
    out = np.zeros((features.shape[1], other.shape[1]))
    for start in starts:
        stop = start + starts.step
        out += features[start:stop].T @ other[start:stop]
    return out


def blocked_matmul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a @ b`` for a tall ``a`` of shape ``(..., K, N)``, by row blocks.

    See :func:`_block_rows` for why.
    """
    out = np.empty(a.shape[:-1] + b.shape[-1:])
    starts = _block_rows(a.shape[-2], a.shape[-1], b.shape[-1])
    for start in starts:
        stop = start + starts.step
        out[..., start:stop, :] = a[..., start:stop, :] @ b
    return out


def ridge_weights(
    features: NDArray[np.float64], targets: NDArray[np.float64], regularization: float
) -> NDArray[np.float64]:
    """Weights of the forcing term by ridge regression, jointly for all coordinates.

    .. math:: W = (\\Phi^T \\Phi + \\lambda I)^{-1} \\Phi^T F

    With one design matrix for all coordinates the solution is linear in the
    targets, so a linear change of tangent coordinates (the whitening)
    changes the weights by the same map and leaves the forcing term as a
    tangent vector unchanged.

    Parameters
    ----------
    features : ndarray, shape (K, N)
        Design matrix from :func:`forcing_features`, one row per sample.
    targets : ndarray, shape (K, n)
        Forcing-term targets from :func:`forcing_targets`.
    regularization : float
        :math:`\\lambda \\ge 0`; 0 gives the least-squares solution.

    Returns
    -------
    ndarray, shape (N, n)
    """
    gram = _gram(features)
    gram.reshape(-1)[:: gram.shape[0] + 1] += regularization  # the diagonal (a view)
    rhs = _gram(features, targets)
    try:
        return np.linalg.solve(gram, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(gram, rhs, rcond=None)[0]


# ---------------------------------------------------------------------------
# Frame and coordinates
# ---------------------------------------------------------------------------


def to_frame(x: NDArray[np.float64], inv_root_base: NDArray[np.float64]) -> NDArray[np.float64]:
    """SPD matrices in the base frame: :math:`Y = X_1^{-1/2} X X_1^{-1/2}`."""
    return congruence(inv_root_base, x)


def from_frame(y: NDArray[np.float64], root_base: NDArray[np.float64]) -> NDArray[np.float64]:
    """Back from the base frame: :math:`X = X_1^{1/2} Y X_1^{1/2}`."""
    return congruence(root_base, y)


def _inv_sqrt(y: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    return apply(y, lambda w: 1.0 / np.sqrt(w), name=name)


def _whitened_logs(
    y: NDArray[np.float64], targets: Sequence[NDArray[np.float64]]
) -> list[NDArray[np.float64]]:
    """:math:`\\mathrm{logm}(Y^{-1/2} G Y^{-1/2})` for each ``G`` of ``targets``.

    For 2x2 the arithmetic of the kernel
    :func:`spd_envs.geometry.spd2.whitened_log_pauli` on arrays
    (:func:`_pauli_whitened_logs`): about a third of the numpy calls of an
    inverse square root, a congruence and a logarithm by :mod:`spd_envs.manifold`.
    """
    if y.shape[-1] == 2:
        logs = _pauli_whitened_logs(spd2.pauli(y), [spd2.pauli(g) for g in targets])
        return [spd2.from_pauli(np.stack(np.broadcast_arrays(*c), axis=-1)) for c in logs]
    inv_root = _inv_sqrt(y, "X")
    return [apply(congruence(inv_root, g), np.log, name="X") for g in targets]


def _pauli_whitened_logs(
    yc: NDArray[np.float64], targets: Sequence[NDArray[np.float64]]
) -> list[tuple[NDArray[np.float64], ...]]:
    """:func:`_whitened_logs` of 2x2 matrices in Pauli coordinates ``(..., 3)``, as the
    coordinates ``(h, lz, lx)`` of each logarithm; the structure of ``Y``
    (:func:`spd2.pauli_structure`) is computed once for every ``G``."""
    y0 = yc[..., 0]
    structure = spd2.pauli_structure((y0, yc[..., 1], yc[..., 2]), spd2.ArrayOps)
    return [spd2.whitened_log_by(y0, structure, (gc[..., 0], gc[..., 1], gc[..., 2]),
                                 spd2.ArrayOps) for gc in targets]


def _pauli_mandel(h: NDArray[np.float64], lz: NDArray[np.float64],
                  lx: NDArray[np.float64]) -> NDArray[np.float64]:
    """``vec(from_pauli((h, lz, lx)))`` with the same roundings, without the matrices."""
    out = np.empty(np.broadcast_shapes(h.shape, lz.shape, lx.shape) + (3,))
    out[..., 0] = h + lz
    out[..., 1] = h - lz
    out[..., 2] = lx * _SQRT2
    return out


def frame_velocities(y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Transported displacements between consecutive samples, in the frame.

    .. math:: V_l = B_{Y_l \\to I}(\\mathrm{Log}_{Y_l}(Y_{l+1}))
              = \\mathrm{logm}(Y_l^{-1/2} Y_{l+1} Y_l^{-1/2})

    (the paper's :math:`\\mathrm{Log}_{X_{l-1}}(X_l)` transported to
    :math:`X_1`, before the division by the time step).

    Parameters
    ----------
    y : ndarray, shape (..., T, m, m)
        Samples in the base frame.

    Returns
    -------
    ndarray, shape (..., T - 1, m, m)
    """
    return _whitened_logs(y[..., :-1, :, :], [y[..., 1:, :, :]])[0]


def goal_terms(y: NDArray[np.float64], goal: NDArray[np.float64]) -> NDArray[np.float64]:
    """Transported goal terms in the frame, as Mandel vectors.

    .. math:: vec(B_{Y \\to I}(\\mathrm{Log}_{Y}(G)))
              = vec(\\mathrm{logm}(Y^{-1/2} G Y^{-1/2}))

    the paper's :math:`vec(B_{X_l \\to X_1}(\\mathrm{Log}_{X_l}(X_g)))` of
    eq. (12), in whitened coordinates.

    Parameters
    ----------
    y : ndarray, shape (..., m, m)
        States in the base frame.
    goal : ndarray, shape (..., m, m)
        Goals in the base frame, broadcast against ``y``.

    Returns
    -------
    ndarray, shape (..., n)
    """
    return vec(_whitened_logs(y, [goal])[0])


def forcing_targets(
    y: NDArray[np.float64],
    t: NDArray[np.float64],
    goal: NDArray[np.float64],
    *,
    tau: float,
    alpha_z: float,
    beta_z: float,
) -> NDArray[np.float64]:
    """Forcing-term targets consistent with :func:`integration_step`.

    With the scaled velocity :math:`z = \\tau \\dot X` as state (see "State
    velocity" and "Discretization" in docs/conventions.md) and the
    semi-implicit Euler step of
    :func:`integration_step`, the demonstration is reproduced exactly when

    .. math::

        z_0 = 0,\\qquad z_{l+1} = \\frac{V_l}{s_l},\\qquad
        \\mathcal{F}_l = \\frac{z_{l+1} - z_l}{s_l}
        - \\alpha_z\\big(\\beta_z\\, G_l - z_l\\big),

    with :math:`s_l = (t_{l+1} - t_l) / \\tau`, :math:`V_l` from
    :func:`frame_velocities` and :math:`G_l` from :func:`goal_terms`: the
    forward differences for eq. (14) that the forward Exp-map integrator
    inverts, so the reproduction error is that of the basis functions only.

    Parameters
    ----------
    y : ndarray, shape (T, m, m)
        Demonstration in the base frame.
    t : ndarray, shape (T,)
        Its times.
    goal : ndarray, shape (m, m)
        Its goal in the base frame.
    tau, alpha_z, beta_z : float
        Time constant and gains of the transformation system.

    Returns
    -------
    ndarray, shape (T - 1, n)
        Targets at the phases of ``t[:-1]``.
    """
    s = (np.diff(t) / tau)[:, None]
    z = np.zeros((y.shape[0], y.shape[-1] * (y.shape[-1] + 1) // 2))
    if y.shape[-1] == 2:
        yc = spd2.pauli(y)  # once for Y_l and Y_{l+1}
        # Y_{l+1} and the goal as one stack of targets: each numpy call serves both
        targets = np.empty((2,) + yc[1:].shape)
        targets[0] = yc[1:]
        targets[1] = spd2.pauli(goal)
        velocity, g = _pauli_mandel(*_pauli_whitened_logs(yc[:-1], [targets])[0])
        z[1:] = velocity / s
    else:
        velocity, goal_term = _whitened_logs(y[:-1], [y[1:], goal])
        z[1:] = vec(velocity) / s
        g = vec(goal_term)
    return (z[1:] - z[:-1]) / s - alpha_z * (beta_z * g - z[:-1])


# ---------------------------------------------------------------------------
# Integration
# ---------------------------------------------------------------------------


def integration_step(
    y: NDArray[np.float64],
    z: NDArray[np.float64],
    goal: NDArray[np.float64],
    forcing: NDArray[np.float64],
    s: float,
    alpha_z: float,
    beta_z: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One semi-implicit Euler step of eqs. (12), (13), (15) in the base frame.

    .. math::

        z' = z + s\\big(\\alpha_z(\\beta_z\\, vec(\\mathrm{logm}(Y^{-1/2} G Y^{-1/2}))
        - z) + \\mathcal{F}\\big),\\qquad
        Y' = Y^{1/2}\\, \\mathrm{expm}(s\\, mat(z'))\\, Y^{1/2},

    with :math:`s = \\delta t / \\tau`: in the original coordinates,
    :math:`X' = \\mathrm{Exp}_X(B_{X_1 \\to X}(mat(z'))\\, \\delta t / \\tau)`
    (eq. (15) with the scaled velocity as state). The square root of ``y`` serves both the
    goal term and the Exp map.

    Parameters
    ----------
    y : ndarray, shape (..., m, m)
        States in the base frame.
    z : ndarray, shape (..., n)
        Scaled velocities (whitened Mandel coordinates).
    goal : ndarray, shape (..., m, m)
        Goals in the base frame.
    forcing : ndarray, shape (..., n)
        Forcing term at the current phase (whitened coordinates).
    s : float
        :math:`\\delta t / \\tau`.
    alpha_z, beta_z : float
        Gains.

    Returns
    -------
    y_next : ndarray, shape (..., m, m)
    z_next : ndarray, shape (..., n)
    """
    root, inv_root = sqrt_invsqrt(y, "X")
    g = whitened_log(inv_root, goal, name="goal")
    z_next = z + s * (alpha_z * (beta_z * g - z) + forcing)
    return whitened_exp(root, s * z_next), z_next


def _step_pauli(
    y: tuple, z: tuple, g: tuple, f: tuple, sl: float, az: float, azbz: float, ops: type
) -> tuple[tuple, tuple]:
    """One step of :func:`integration_step` in the coordinates of :func:`_rollout2`."""
    (h, lz, lx), (r, cu, su, sq) = spd2.whitened_log_pauli(y, g, ops)
    z0, zz, zx = z
    f0, fz, fx = f
    # transformation system
    z0 = z0 + sl * (azbz * h - az * z0 + f0)
    zz = zz + sl * (azbz * lz - az * zz + fz)
    zx = zx + sl * (azbz * lx - az * zx + fx)
    w = (sl * z0, sl * zz, sl * zx)
    y_next = spd2.sqrt_congruence_exp_pauli(y[0], (r, cu, su, sq), w, ops)
    return y_next, (z0, zz, zx)


def _rollout2(
    y0: Sequence[float],
    goals: Iterable[Sequence[float]],
    forcing: Sequence[Sequence[float]],
    s: Sequence[float],
    alpha_z: float,
    beta_z: float,
    z0: Sequence[float] = (0.0, 0.0, 0.0),
) -> tuple[list[tuple[float, float, float]], tuple[float, float, float]]:
    """:func:`rollout` of one 2x2 state in scalar arithmetic.

    numpy's per-call overhead dominates on a single 2x2 matrix, so the step of
    :func:`integration_step` is written out in the coordinates
    ``(c0, cz, cx)`` of ``c0 I + cz sz + cx sx`` (``sz = diag(1, -1)``,
    ``sx = [[0, 1], [1, 0]]``), for states, goals, forcing terms and scaled
    velocities alike. A symmetric ``A = a0 I + a.s`` has eigenvalues
    ``a0 -+ |a|`` and ``f(A) = (f_+ + f_-)/2 I + (f_+ - f_-)/(2 |a|) a.s``;
    two matrices ``P = p0 I + p u.s`` and ``E = e0 I + e.s`` with a unit
    ``u`` give

    ``P E P = ((p0^2 + p^2) e0 + 2 p0 p u.e) I
    + ((p0^2 - p^2) e + 2 p (p0 e0 + p u.e) u).s``,

    and for :math:`P = Y^{\\pm 1/2}` the scalars ``p0^2 +- p^2`` and
    ``2 p0 p`` are rational in the eigenvalues of ``Y`` and
    ``sqrt(det Y)``, so one square root serves both :math:`Y^{1/2}` and
    :math:`Y^{-1/2}`. :func:`_rollout2_batched` runs the same step
    (:func:`_step_pauli`) on arrays.

    Returns the states at every grid point (one more than steps) and the final
    scaled velocity, all in these coordinates.

    The loop is :func:`_step_pauli` with :class:`~spd_envs.geometry.spd2.ScalarOps`
    written out, the same operations in the same order (on one 2x2 state the
    calls cost more than the arithmetic); the tests check that both agree to
    the last bit.
    """
    sqrt, log, exp, hypot, atanh = math.sqrt, math.log, math.exp, math.hypot, math.atanh
    y0_, yz, yx = y0
    z0_, zz, zx = z0
    az, azbz = alpha_z, alpha_z * beta_z
    out = [(y0_, yz, yx)]
    append = out.append
    for (g0, gz, gx), (f0, fz, fx), sl in zip(goals, forcing, s):
        # whitened log of the goal (spd2.whitened_log_pauli)
        r = hypot(yz, yx)
        cu, su = (yz / r, yx / r) if r > 0.0 else (1.0, 0.0)
        det = (y0_ + r) * (y0_ - r)
        sq = sqrt(det)
        ug = cu * gz + su * gx
        inv_det = 1.0 / det
        m0 = (y0_ * g0 - r * ug) * inv_det
        tm = ((y0_ - sq) * ug - r * g0) * inv_det
        mz = gz / sq + tm * cu
        mx = gx / sq + tm * su
        rm = hypot(mz, mx)
        h = 0.5 * (log(m0 + rm) + log(m0 - rm))
        kr = atanh(rm / m0) / rm if rm > 0.0 else 1.0 / m0
        # transformation system
        z0_ = z0_ + sl * (azbz * h - az * z0_ + f0)
        zz = zz + sl * (azbz * (kr * mz) - az * zz + fz)
        zx = zx + sl * (azbz * (kr * mx) - az * zx + fx)
        w0, wz, wx = sl * z0_, sl * zz, sl * zx
        # Y^{1/2} expm(W) Y^{1/2} (spd2.sqrt_congruence_exp_pauli)
        re = hypot(wz, wx)
        xh, xl = exp(w0 + re), exp(w0 - re)
        e0 = 0.5 * (xh + xl)
        ke = 0.5 * (xh - xl) / re if re > 0.0 else xh
        ez, ex = ke * wz, ke * wx
        ue = cu * ez + su * ex
        tp = r * e0 + (y0_ - sq) * ue
        y0_, yz, yx = y0_ * e0 + r * ue, sq * ez + tp * cu, sq * ex + tp * su
        append((y0_, yz, yx))
    return out, (z0_, zz, zx)


def _rollout2_batched(
    y0: NDArray[np.float64],
    goals: NDArray[np.float64],
    forcing: NDArray[np.float64],
    s: NDArray[np.float64],
    alpha_z: float,
    beta_z: float,
    z0: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_rollout2` of a batch of B rollouts, vectorized over the batch.

    Parameters
    ----------
    y0, z0 : ndarray, shape (B, 3)
        Start states and scaled velocities (Pauli coordinates).
    goals : ndarray, shape (K or 1, B, 3)
    forcing : ndarray, shape (K, 3) or (K, B, 3)
        One forcing term for the whole batch, or one per rollout (a population of
        DMPs with different weights).
    s : ndarray, shape (K,)
    alpha_z, beta_z : float

    Returns
    -------
    y : ndarray, shape (B, K + 1, 3)
    z : ndarray, shape (B, 3)
    """
    k = s.shape[0]
    az, azbz = alpha_z, alpha_z * beta_z
    out = np.empty((k + 1, 3) + y0.shape[:1])
    out[0] = y0.T
    # coordinates as contiguous rows (B,): a strided view of (B, 3) costs every
    # array operation more; a forcing term shared by the batch as Python floats
    y, z = tuple(np.ascontiguousarray(y0.T)), tuple(np.ascontiguousarray(z0.T))
    goal_rows = np.ascontiguousarray(np.moveaxis(goals, -1, -2))
    if forcing.ndim == 2:
        forcing_rows = forcing.tolist()
    else:
        forcing_rows = np.ascontiguousarray(np.moveaxis(forcing, -1, -2))
    goal_per_step = goals.shape[0] == k
    for j, sl in enumerate(s.tolist()):
        g = goal_rows[j] if goal_per_step else goal_rows[0]
        y, z = _step_pauli(y, z, tuple(g), tuple(forcing_rows[j]), sl, az, azbz, spd2.ArrayOps)
        out[j + 1] = y
    return np.transpose(out, (2, 0, 1)), np.stack(z, axis=-1)


def rollout2_batched_kernel(kernel: str | None = None) -> Callable[..., tuple[NDArray, NDArray]]:
    """:func:`_rollout2_batched`, or its compiled form (the same arguments and
    results) where ``kernel`` selects it (see :func:`rollout`)."""
    lib = compiled_rollout.library(kernel)
    return _rollout2_batched if lib is None else functools.partial(
        compiled_rollout.rollout2_batch, lib)


def single_step(
    y: NDArray[np.float64],
    z: NDArray[np.float64],
    goal: NDArray[np.float64],
    forcing: NDArray[np.float64],
    s: float,
    alpha_z: float,
    beta_z: float,
    *,
    kernel: str | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`integration_step` for one state, by the kernel :func:`rollout` uses.

    The online form of the policy calls this once per control period; it runs
    the same arithmetic as one step of :func:`rollout` (the scalar kernel for
    2x2, compiled or in Python as ``kernel`` selects), so both give the same
    profile.

    Parameters
    ----------
    y : ndarray, shape (m, m)
    z : ndarray, shape (n,)
    goal : ndarray, shape (m, m)
    forcing : ndarray, shape (n,)
    s, alpha_z, beta_z : float
        As in :func:`integration_step`.
    kernel : {"auto", "python", "c"}, optional
        As in :func:`rollout`.

    Returns
    -------
    y_next : ndarray, shape (m, m)
    z_next : ndarray, shape (n,)
    """
    if y.shape[-1] != 2:
        ys, z_next = rollout(y, goal[None], forcing[None], np.array([s]), alpha_z, beta_z, z0=z)
        return ys[-1], z_next
    lib = compiled_rollout.library(kernel)
    if lib is not None:
        done = compiled_rollout.rollout2(
            lib, y, goal[None], (forcing @ spd2.MANDEL_TO_PAULI.T)[None], np.array([s]),
            alpha_z, beta_z, z @ spd2.MANDEL_TO_PAULI.T,
        )
        if done is None:
            raise _diverged()
        y_next = done[0][-1]
        if not np.all(np.isfinite(y_next)):
            raise _diverged()
        return y_next, done[1] @ spd2.PAULI_TO_MANDEL.T
    try:
        states, z_next = _rollout2(
            tuple(spd2.pauli(y).tolist()),
            (tuple(spd2.pauli(goal).tolist()),),
            (tuple((forcing @ spd2.MANDEL_TO_PAULI.T).tolist()),),
            (s,),
            alpha_z,
            beta_z,
            tuple((z @ spd2.MANDEL_TO_PAULI.T).tolist()),
        )
    except (OverflowError, ValueError, ZeroDivisionError):
        raise _diverged() from None
    y_next = spd2.from_pauli(np.array(states[-1]))
    if not np.all(np.isfinite(y_next)):
        raise _diverged()
    return y_next, np.array(z_next) @ spd2.PAULI_TO_MANDEL.T


class StepSizeWarning(UserWarning):
    """The time step is too large for the Euler integration to be stable."""


def max_stable_step(alpha_z: float, beta_z: float) -> float:
    """Largest :math:`s = \\delta t / \\tau` for which the Euler step is stable.

    On the linear part of the transformation system, with the error
    :math:`e = y - g`, the semi-implicit step of :func:`integration_step` is
    :math:`(e, z) \\leftarrow A (e, z)` with

    .. math:: A = \\begin{pmatrix} 1 - s^2 \\alpha_z \\beta_z & s (1 - s \\alpha_z) \\\\
              -s \\alpha_z \\beta_z & 1 - s \\alpha_z \\end{pmatrix},
              \\quad \\det A = 1 - u,\\quad \\mathrm{tr} A = 2 - u - r u^2,

    :math:`u = s \\alpha_z`, :math:`r = \\beta_z / \\alpha_z`. Jury's conditions
    :math:`|\\det A| < 1` and :math:`|\\mathrm{tr} A| < 1 + \\det A` give
    :math:`u < 2` and :math:`r u^2 + 2 u - 4 < 0`, so
    :math:`u_{max} = \\min(2, (\\sqrt{1 + 4 r} - 1) / r)`: 1.657 at critical
    damping (:math:`r = 1/4`). Near the goal the SPD system linearizes to this
    one in the base frame; beyond the bound, errors grow along the movement.
    """
    r = beta_z / alpha_z
    return min(2.0, (math.sqrt(1.0 + 4.0 * r) - 1.0) / r) / alpha_z


def _diverged() -> ValueError:
    return ValueError(
        "the DMP integration overflowed (the state is no longer a finite SPD matrix); "
        "use a smaller time step dt / tau or smaller gains"
    )


def spd_or_diverged(out: NDArray[np.float64]) -> NDArray[np.float64]:
    """``out`` if every matrix is finite and positive definite, else the divergence error.

    A step too coarse for the gains can take the state so far out that its
    exponential overflows or underflows: finite entries, no longer SPD. The
    2x2 test is Sylvester's criterion (NaN fails it); larger matrices use
    ``eigvalsh``.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        if out.shape[-1] == 2:
            a, b, d = out[..., 0, 0], out[..., 0, 1], out[..., 1, 1]
            ok = bool((a > 0.0).all()) and bool((a * d - b * b > 0.0).all())
        else:
            ok = bool(np.isfinite(out).all()) and bool(
                (np.linalg.eigvalsh(out)[..., 0] > 0.0).all())
    if not ok or not np.isfinite(out).all():
        raise _diverged()
    return out


def _from_pauli_frame(y: NDArray[np.float64], root: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`from_frame` of the matrices of Pauli coordinates ``y`` (..., 3), one product.

    :math:`R (c_0 I + c_z \\sigma_z + c_x \\sigma_x) R^T` is linear in the
    coordinates: the images of ``I``, ``sz``, ``sx`` give the entries directly.
    """
    basis = spd2.from_pauli(np.eye(3))
    images = congruence(np.broadcast_to(root, (3, 2, 2)), basis).reshape(3, 4)
    flat = y.reshape(-1, 3)
    return blocked_matmul(flat, images).reshape(y.shape[:-1] + (2, 2))


def rollout(
    y0: NDArray[np.float64],
    goals: NDArray[np.float64],
    forcing: NDArray[np.float64],
    s: NDArray[np.float64],
    alpha_z: float,
    beta_z: float,
    z0: NDArray[np.float64] | None = None,
    *,
    root: NDArray[np.float64] | None = None,
    kernel: str | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Integrate the transformation system over a time grid, in the base frame.

    Repeats :func:`integration_step` for every interval of the grid, all
    rollouts of a batch in one vectorized step (one Python iteration per time
    step, none per rollout). A single 2x2 rollout runs in scalar arithmetic,
    which is several times faster than numpy on one small matrix. For 2x2
    states the loops run compiled (:mod:`methods.dmp.compiled_rollout`) where
    ``kernel`` selects it: the same operations, in the same order.

    Parameters
    ----------
    y0 : ndarray, shape (..., m, m)
        Start states in the base frame.
    goals : ndarray, shape (K, ..., m, m)
        Goal of each of the ``K = T - 1`` steps (batch axes broadcast).
    forcing : ndarray, shape (K, n)
        Forcing term of each step.
    s : ndarray, shape (K,)
        :math:`\\delta t_l / \\tau` of each step.
    alpha_z, beta_z : float
        Gains.
    z0 : ndarray, shape (..., n), optional
        Start scaled velocity; zero (at rest) by default.
    root : ndarray, shape (m, m), optional
        :math:`X_1^{1/2}`: return the states mapped back from the base frame
        (:func:`from_frame`), for a batch of 2x2 states in one product with
        the Pauli coordinates (:func:`_from_pauli_frame`).
    kernel : {"auto", "python", "c"}, optional
        The 2x2 loops: compiled where available (``"auto"``, the default, else
        ``$SPD_DMP_KERNEL``), in Python and numpy (``"python"``, the
        reference), or compiled or an error (``"c"``); see
        :mod:`methods.dmp.compiled_rollout`.

    Returns
    -------
    y : ndarray, shape (..., T, m, m)
        States at every grid point, ``y0`` first.
    z : ndarray, shape (..., n)
        Scaled velocity after the last step.

    Raises
    ------
    ValueError
        If the integration overflows (a time step far too large for the gains).
    """
    m = y0.shape[-1]
    n = m * (m + 1) // 2
    batch = np.broadcast_shapes(y0.shape[:-2], goals.shape[1:-2])
    if z0 is None:
        z0 = np.zeros(batch + (n,))
    else:
        batch = np.broadcast_shapes(batch, z0.shape[:-1])
    k = s.shape[0]
    if m == 2 and batch != () and math.prod(batch) == 1:
        # a batch of one takes the scalar path below, 50 times faster than numpy's
        y, z = rollout(
            np.broadcast_to(y0, batch + (2, 2)).reshape(2, 2),
            np.broadcast_to(goals, goals.shape[:1] + batch + (2, 2)).reshape(-1, 2, 2),
            forcing,
            s,
            alpha_z,
            beta_z,
            np.broadcast_to(z0, batch + (n,)).reshape(n),
            root=root,
            kernel=kernel,
        )
        return y.reshape(batch + y.shape), z.reshape(batch + (n,))
    if m == 2 and batch != ():
        size = math.prod(batch)
        flat_goals = np.broadcast_to(goals, goals.shape[:1] + batch + (2, 2))
        batched = rollout2_batched_kernel(kernel)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            y, z = batched(
                spd2.pauli(np.broadcast_to(y0, batch + (2, 2)).reshape(size, 2, 2)),
                spd2.pauli(flat_goals.reshape(goals.shape[0], size, 2, 2)),
                forcing @ spd2.MANDEL_TO_PAULI.T,
                s,
                alpha_z,
                beta_z,
                np.broadcast_to(z0, batch + (n,)).reshape(size, n) @ spd2.MANDEL_TO_PAULI.T,
            )
        if root is None:
            out = spd2.from_pauli(y).reshape(batch + (k + 1, 2, 2))
        else:
            out = _from_pauli_frame(y, root).reshape(batch + (k + 1, 2, 2))
        if not np.all(np.isfinite(out[..., -1, :, :])):
            raise _diverged()
        return out, (z @ spd2.PAULI_TO_MANDEL.T).reshape(batch + (n,))
    if m == 2 and batch == ():
        lib = compiled_rollout.library(kernel)
        if lib is not None:
            done = compiled_rollout.rollout2(
                lib, y0, goals if goals.shape[0] == k else goals[:1],
                forcing @ spd2.MANDEL_TO_PAULI.T, s, alpha_z, beta_z,
                np.broadcast_to(z0, (3,)) @ spd2.MANDEL_TO_PAULI.T, root,
            )
            if done is None or not np.isfinite(done[0][-1]).all():
                raise _diverged()
            return done[0], done[1] @ spd2.PAULI_TO_MANDEL.T
        if goals.shape[0] == k:
            goal_coords = spd2.pauli(goals).tolist()
        else:
            goal_coords = itertools.repeat(spd2.pauli(goals[0]).tolist(), k)
        try:
            states, z_end = _rollout2(
                tuple(spd2.pauli(y0).tolist()),
                goal_coords,
                (forcing @ spd2.MANDEL_TO_PAULI.T).tolist(),
                s.tolist(),
                alpha_z,
                beta_z,
                tuple((np.broadcast_to(z0, (3,)) @ spd2.MANDEL_TO_PAULI.T).tolist()),
            )
        except (OverflowError, ValueError, ZeroDivisionError):
            raise _diverged() from None
        # fromiter of the flattened states: np.array parses 400 tuples three times slower
        flat = np.fromiter(itertools.chain.from_iterable(states), np.float64, 3 * len(states))
        out = spd2.from_pauli(flat.reshape(-1, 3))
        if not np.all(np.isfinite(out[-1])):
            raise _diverged()
        return _mapped_back(out, root), np.array(z_end) @ spd2.PAULI_TO_MANDEL.T
    out = np.empty(batch + (k + 1, m, m))
    y = np.broadcast_to(y0, batch + (m, m))
    z = np.broadcast_to(z0, batch + (n,))
    out[..., 0, :, :] = y
    goal_per_step = goals.shape[0] == k
    # overflow shows as inf or NaN in the state, reported once after the loop
    with np.errstate(over="ignore", invalid="ignore"):
        try:
            for j in range(k):
                goal = goals[j] if goal_per_step else goals[0]
                y, z = integration_step(y, z, goal, forcing[j], s[j], alpha_z, beta_z)
                out[..., j + 1, :, :] = y
        except (np.linalg.LinAlgError, ValueError):
            # a state that degenerated by overflow or underflow
            raise _diverged() from None
    if not np.all(np.isfinite(y)):
        raise _diverged()
    return _mapped_back(out, root), z


def _mapped_back(y: NDArray[np.float64], root: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """``y`` mapped back from the base frame (:func:`from_frame`) where ``root`` is given."""
    return y if root is None else from_frame(y, root)


# ---------------------------------------------------------------------------
# Goal filter
# ---------------------------------------------------------------------------


def goal_filter_fractions(c: ArrayLike) -> NDArray[np.float64]:
    """Fractions of the way to the new goal after each step of the goal filter.

    The discrete goal filter (see "Goal filter" in docs/conventions.md),
    :math:`g_{l+1} = \\mathrm{Exp}_{g_l}(c_l\\, \\mathrm{Log}_{g_l}(g_{new}))`
    with :math:`c_l = \\alpha_g \\delta t_l / \\tau`, keeps :math:`g` on the
    geodesic from the old goal to the new one; after steps
    :math:`0, \\dots, l` it is at fraction
    :math:`u_{l+1} = 1 - \\prod_{j \\le l} (1 - c_j)`.

    Parameters
    ----------
    c : array_like, shape (K,)
        :math:`c_l` of each step since the switch.

    Returns
    -------
    ndarray, shape (K,)
    """
    return 1.0 - np.cumprod(1.0 - np.asarray(c, dtype=np.float64))

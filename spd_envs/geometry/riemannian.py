"""Riemannian operations under the affine-invariant metric (Pennec et al. 2006):
Log and Exp maps, parallel transport, geodesics and whitened tangent coordinates.

Base point first, as in the maths: ``log_map(base, point)`` is
:math:`\\mathrm{Log}_{base}(point)`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import real_array
from spd_envs.geometry import kernels, spd2
from spd_envs.geometry.kernels import (
    LN2,
    apply,
    checked_exp,
    congruence,
    det_2x2,
    exponent,
    finite_result,
    geodesic_at,
    geodesic_factors,
    inv_sqrt,
    rescale,
    sqrt_invsqrt,
    whitened_apply,
)
from spd_envs.geometry.validation import check_same_m, check_spd, check_symmetric

__all__ = [
    "log_map",
    "exp_map",
    "transport",
    "geodesic",
    "whitened_log",
    "whitened_exp",
]


def log_map(base: ArrayLike, point: ArrayLike) -> NDArray[np.float64]:
    """Logarithmic map at ``base`` (eq. (6) of the paper).

    .. math:: \\mathrm{Log}_{\\Gamma}(Q) = \\Gamma^{1/2}
              \\mathrm{logm}(\\Gamma^{-1/2} Q \\Gamma^{-1/2}) \\Gamma^{1/2}

    Both arguments are first rescaled by powers of two,
    :math:`\\Gamma = 2^{a} \\Gamma'`, :math:`Q = 2^{b} Q'`, and
    :math:`\\mathrm{Log}_{\\Gamma}(Q) = 2^{a} (\\mathrm{Log}_{\\Gamma'}(Q') + (b - a) \\log 2\\;
    \\Gamma')`, so no intermediate overflows.

    Parameters
    ----------
    base : array_like, shape (..., m, m)
        SPD base points :math:`\\Gamma`.
    point : array_like, shape (..., m, m)
        SPD points :math:`Q`; broadcast against ``base``.

    Returns
    -------
    ndarray, shape (..., m, m)
        Symmetric tangent vectors at ``base``.
    """
    base = check_symmetric(base, "base")
    point = check_symmetric(point, "point")
    check_same_m(base, point, "base", "point")
    ea, eb = exponent(base), exponent(point)
    base, point = rescale(base, -ea), rescale(point, -eb)
    root, inv_root = sqrt_invsqrt(base, "base")
    (inner,) = whitened_apply(inv_root, det_2x2(base), point, (np.log,), "point")
    out = congruence(root, inner) + ((eb - ea) * LN2)[..., None, None] * base
    return finite_result(rescale(out, ea), "log_map")


def exp_map(base: ArrayLike, tangent: ArrayLike) -> NDArray[np.float64]:
    """Exponential map at ``base`` (eq. (7) of the paper).

    .. math:: \\mathrm{Exp}_{\\Gamma}(\\Delta) = \\Gamma^{1/2}
              \\mathrm{expm}(\\Gamma^{-1/2} \\Delta \\Gamma^{-1/2}) \\Gamma^{1/2}

    Parameters
    ----------
    base : array_like, shape (..., m, m)
        SPD base points :math:`\\Gamma`.
    tangent : array_like, shape (..., m, m)
        Symmetric tangent vectors :math:`\\Delta` at ``base``.

    Returns
    -------
    ndarray, shape (..., m, m)
        SPD matrices.

    Raises
    ------
    ValueError
        If the result overflows (or its smallest eigenvalue underflows to 0).
    """
    base = check_symmetric(base, "base")
    tangent = check_symmetric(tangent, "tangent")
    check_same_m(base, tangent, "base", "tangent")
    root, inv_root = sqrt_invsqrt(base, "base")
    inner = apply(congruence(inv_root, tangent), checked_exp("exp_map"), positive=False)
    return finite_result(congruence(root, inner), "exp_map")


def transport(start: ArrayLike, end: ArrayLike, tangent: ArrayLike) -> NDArray[np.float64]:
    """Parallel transport of tangent vectors along the geodesic ``start -> end``.

    Eq. (8) of the paper, :math:`B_{G \\to Q}(V) = C V C^T` with
    :math:`C = (Q G^{-1})^{1/2}`. In whitened coordinates the transport is a
    rotation: :math:`Q^{-1/2} C G^{1/2} = R`, the orthogonal polar factor of
    :math:`Q^{1/2} G^{-1/2}`, so it is computed as

    .. math:: B_{G \\to Q}(V) = Q^{1/2} R\\, (G^{-1/2} V G^{-1/2})\\, R^T Q^{1/2},

    an isometry up to the rounding of the square roots however ill-conditioned
    ``G`` and ``Q`` are (``R`` in closed form for 2x2, from an SVD otherwise).
    The arguments are rescaled by powers of two first
    (:math:`B_{2^a G \\to 2^b Q}(V) = 2^{b - a} B_{G \\to Q}(V)`).

    Parameters
    ----------
    start : array_like, shape (..., m, m)
        SPD matrices :math:`G` where ``tangent`` lives.
    end : array_like, shape (..., m, m)
        SPD matrices :math:`Q` to transport to.
    tangent : array_like, shape (..., m, m)
        Symmetric tangent vectors at ``start``.

    Returns
    -------
    ndarray, shape (..., m, m)
        Symmetric tangent vectors at ``end``.
    """
    start = check_symmetric(start, "start")
    end = check_symmetric(end, "end")
    tangent = check_symmetric(tangent, "tangent")
    check_same_m(start, end, "start", "end")
    check_same_m(start, tangent, "start", "tangent")
    ea, eb = exponent(start), exponent(end)
    start, end = rescale(start, -ea), rescale(end, -eb)
    inv_root = apply(start, inv_sqrt, name="start")
    root_end = apply(end, np.sqrt, name="end")
    f = root_end @ inv_root
    if f.shape[-1] == 2:
        rotation = spd2.polar_rotation(f)
    else:
        u, _, vt = np.linalg.svd(f)
        rotation = u @ vt
    whitened = congruence(inv_root, tangent)
    out = congruence(root_end @ rotation, whitened)
    return finite_result(rescale(out, eb - ea), "transport")


def geodesic(start: ArrayLike, end: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Point at time ``t`` on the affine-invariant geodesic from ``start`` to ``end``.

    .. math:: \\gamma(t) = \\mathrm{Exp}_{A}(t\\, \\mathrm{Log}_{A}(B))
              = A^{1/2} (A^{-1/2} B A^{-1/2})^{t} A^{1/2}

    Parameters
    ----------
    start, end : array_like, shape (..., m, m)
        SPD end points (``t = 0`` and ``t = 1``).
    t : array_like, shape (...)
        Times, broadcast against the leading axes of ``start`` and ``end``;
        values outside ``[0, 1]`` extrapolate along the geodesic.

    Returns
    -------
    ndarray, shape (..., m, m)

    Raises
    ------
    ValueError
        On invalid input, or if the (extrapolated) point overflows.
    """
    start = check_symmetric(start, "start")
    end = check_symmetric(end, "end")
    check_same_m(start, end, "start", "end")
    t = real_array(t, "t", finite=False, copy=False)
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite")
    with np.errstate(over="ignore"):
        out = geodesic_at(geodesic_factors(start, end), t)
    return finite_result(out, "geodesic")


def whitened_log(base: ArrayLike, point: ArrayLike) -> NDArray[np.float64]:
    """Whitened Mandel coordinates of ``point`` in the tangent space at ``base``.

    .. math:: y = \\mathrm{vec}\\big(B^{-1/2} \\mathrm{Log}_B(P) B^{-1/2}\\big)
              = \\mathrm{vec}\\,\\mathrm{logm}(B^{-1/2} P B^{-1/2})

    Orthonormal coordinates for the affine-invariant metric at ``B``
    (:math:`\\|y\\|_2 = d_{AI}(B, P)`); ``congruence_matrix(sqrtm(base)) @ y``
    gives the plain ones, ``vec(log_map(base, point))`` (see "Whitened tangent
    coordinates" in docs/conventions.md). Both arguments are rescaled by powers
    of two first, as in :func:`log_map`; ill-conditioned pairs are decomposed as in
    :func:`~spd_envs.manifold.affine_invariant`.

    Parameters
    ----------
    base, point : array_like, shape (..., m, m)
        SPD matrices :math:`B` and :math:`P`, broadcast against each other.

    Returns
    -------
    ndarray, shape (..., n)
        With ``n = m (m + 1) / 2``.
    """
    base = check_spd(base, "base")
    point = check_spd(point, "point")
    check_same_m(base, point, "base", "point")
    ea, eb = exponent(base), exponent(point)
    base, point = rescale(base, -ea), rescale(point, -eb)
    inv_root = apply(base, inv_sqrt, name="base")
    (log_w,) = whitened_apply(inv_root, det_2x2(base), point, (np.log,), "point")
    log_w = log_w + ((eb - ea) * LN2)[..., None, None] * np.eye(base.shape[-1])
    return kernels.vec(log_w)


def whitened_exp(base: ArrayLike, coords: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`whitened_log`: the point with whitened coordinates ``coords``.

    .. math:: P = B^{1/2} \\mathrm{expm}(\\mathrm{mat}(y)) B^{1/2}
              = \\mathrm{Exp}_B\\big(B^{1/2} \\mathrm{mat}(y) B^{1/2}\\big)

    Parameters
    ----------
    base : array_like, shape (..., m, m)
        SPD matrices :math:`B`.
    coords : array_like, shape (..., n)
        Whitened Mandel coordinates, ``n = m (m + 1) / 2``, broadcast against
        the batch shape of ``base``.

    Returns
    -------
    ndarray, shape (..., m, m)

    Raises
    ------
    ValueError
        On invalid input, or if the result overflows.
    """
    base = check_spd(base, "base")
    coords = real_array(coords, "coords", copy=False)
    m = base.shape[-1]
    n = m * (m + 1) // 2
    if coords.ndim < 1 or coords.shape[-1] != n:
        raise ValueError(
            f"coords must have shape (..., {n}) for {m}x{m} base matrices "
            f"(n = m (m + 1) / 2); found shape {coords.shape}"
        )
    tangent = kernels.mat(coords, m)
    check_same_m(base, tangent, "base", "coords")
    root = apply(base, np.sqrt, name="base")
    inner = apply(tangent, checked_exp("whitened_exp"), positive=False)
    return finite_result(congruence(root, inner), "whitened_exp")

"""Mandel vectorization of symmetric matrices and congruences in Mandel coordinates.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import real_array
from spd_envs.geometry import kernels
from spd_envs.geometry.validation import as_square, check_symmetric

__all__ = [
    "vec",
    "mat",
    "congruence_matrix",
]


def vec(sym: ArrayLike) -> NDArray[np.float64]:
    """Mandel vectorization of symmetric matrices (eq. (10) of the paper).

    The diagonal first, then :math:`\\sqrt{2}` times each superdiagonal in turn:
    ``[a, d, sqrt2 b]`` for ``[[a, b], [b, d]]`` and
    ``[x11, x22, x33, sqrt2 x12, sqrt2 x23, sqrt2 x13]`` for 3x3, so that
    :math:`\\|vec(S)\\|_2 = \\|S\\|_F`.

    Parameters
    ----------
    sym : array_like, shape (..., m, m)
        Symmetric matrices.

    Returns
    -------
    ndarray, shape (..., n)
        With ``n = m (m + 1) / 2``.
    """
    return kernels.vec(check_symmetric(sym, "sym"))


def mat(v: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`vec`: symmetric matrices from Mandel vectors.

    Parameters
    ----------
    v : array_like, shape (..., n)
        Mandel vectors; ``m`` is inferred from ``n = m (m + 1) / 2``.

    Returns
    -------
    ndarray, shape (..., m, m)
    """
    arr = real_array(v, "v", finite=False, copy=False)
    if arr.ndim < 1:
        raise ValueError("v must have shape (..., n); found a scalar")
    n = arr.shape[-1]
    m = int(round((np.sqrt(8 * n + 1) - 1) / 2))
    if n == 0 or m * (m + 1) // 2 != n:
        raise ValueError(
            f"v must have a last axis of length n = m (m + 1) / 2 (1, 3, 6, 10, ...); "
            f"found {n}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("v must contain only finite values; found NaN or inf")
    return kernels.mat(arr, m)


def congruence_matrix(a: ArrayLike) -> NDArray[np.float64]:
    """Matrix of the congruence :math:`S \\mapsto A S A^T` in Mandel coordinates.

    .. math:: \\mathrm{vec}(A S A^T) = L(A)\\, \\mathrm{vec}(S)

    With :math:`A = M^{1/2}` it takes the whitened coordinates of a tangent
    vector at ``M``, :math:`\\mathrm{vec}(M^{-1/2} V M^{-1/2})`, to the plain
    ones :math:`\\mathrm{vec}(V)` (see "Whitened tangent coordinates" in
    docs/conventions.md); with an orthogonal ``A`` it transports covariances
    (:math:`\\Sigma \\mapsto L \\Sigma L^T`).

    Parameters
    ----------
    a : array_like, shape (..., m, m)
        Any real square matrices.

    Returns
    -------
    ndarray, shape (..., n, n)
        With ``n = m (m + 1) / 2``; orthogonal when ``a`` is.
    """
    return kernels.congruence_matrix(as_square(a, "a"))

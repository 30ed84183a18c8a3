"""Matrix functions of SPD and symmetric matrices: square roots, logarithm,
exponential and real powers, each from one eigendecomposition.

Inputs are rescaled by an exact power of two first where that keeps an
intermediate from overflowing (see "Numerical range" in docs/conventions.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import finite_float
from spd_envs.geometry.kernels import (
    LN2,
    apply,
    checked_exp,
    exponent,
    finite_result,
    inv_sqrt,
    per_matrix,
    rescale,
)
from spd_envs.geometry.validation import check_symmetric

__all__ = [
    "sqrtm",
    "invsqrtm",
    "logm",
    "expm",
    "powm",
]


def sqrtm(x: ArrayLike) -> NDArray[np.float64]:
    """Principal square root of SPD matrices, :math:`V \\Lambda^{1/2} V^T`.

    Computed on ``x 2^{-e}`` (an exact rescaling by an even power of two) and
    multiplied back by ``2^{e/2}``, so no intermediate overflows.

    Parameters
    ----------
    x : array_like, shape (..., m, m)

    Returns
    -------
    ndarray, shape (..., m, m)
    """
    x = check_symmetric(x, "x")
    e = exponent(x)
    return rescale(apply(rescale(x, -e), np.sqrt), e // 2)


def invsqrtm(x: ArrayLike) -> NDArray[np.float64]:
    """Inverse principal square root of SPD matrices, :math:`V \\Lambda^{-1/2} V^T`.

    Rescaled as :func:`sqrtm`; raises a ``ValueError`` if the result overflows
    (eigenvalues below about ``1e-308``).
    """
    x = check_symmetric(x, "x")
    e = exponent(x)
    return finite_result(rescale(apply(rescale(x, -e), inv_sqrt), -(e // 2)), "invsqrtm")


def logm(x: ArrayLike) -> NDArray[np.float64]:
    """Principal logarithm of SPD matrices, :math:`V \\log(\\Lambda) V^T`.

    Computed as :math:`\\mathrm{logm}(x 2^{-e}) + e \\log 2\\, I` (exact rescaling).
    """
    x = check_symmetric(x, "x")
    e = exponent(x)
    out = apply(rescale(x, -e), np.log)
    out += (e * LN2)[..., None, None] * np.eye(x.shape[-1])
    return out


def expm(x: ArrayLike) -> NDArray[np.float64]:
    """Exponential of symmetric matrices, :math:`V \\exp(\\Lambda) V^T`.

    Parameters
    ----------
    x : array_like, shape (..., m, m)
        Symmetric matrices (any sign).

    Returns
    -------
    ndarray, shape (..., m, m)
        SPD matrices.

    Raises
    ------
    ValueError
        If an eigenvalue of the result overflows (an eigenvalue of ``x`` above
        about 709.78) or underflows to zero (below about -708.4).
    """
    x = check_symmetric(x, "x")
    return finite_result(apply(x, checked_exp("expm"), positive=False), "expm")


def powm(x: ArrayLike, p: float) -> NDArray[np.float64]:
    """Real power of SPD matrices, :math:`V \\Lambda^{p} V^T`.

    Evaluated as :math:`V \\exp(p \\log \\Lambda) V^T` on ``x 2^{-e}`` with the
    scale put back in the exponent, so a finite result never overflows on the way.

    Raises
    ------
    ValueError
        If ``p`` is not a finite real number, or the result overflows.
    """
    p = finite_float(p, "p")
    x = check_symmetric(x, "x")
    e = exponent(x)
    offset = per_matrix(p * e * LN2, x.shape[-1])
    exp = checked_exp("powm")
    out = apply(rescale(x, -e), lambda w: exp(p * np.log(w) + offset))
    return finite_result(out, "powm")

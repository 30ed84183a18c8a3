"""Distances and divergences between SPD matrices: Log-Euclidean, Jensen-Bregman
LogDet and affine-invariant.
"""

from __future__ import annotations

from typing import Callable, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs.geometry.kernels import (
    LN2,
    apply,
    det_2x2,
    eigvalsh,
    exponent,
    inv_sqrt,
    raise_not_pd,
    rescale,
    whitened_eigvalsh,
)
from spd_envs.geometry.validation import check_same_m, check_symmetric

__all__ = [
    "Metric",
    "log_euclidean",
    "jbld",
    "affine_invariant",
    "distance",
]


Metric = Literal["log_euclidean", "jbld", "affine_invariant"]


def _pair(a: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a = check_symmetric(a, "a")
    b = check_symmetric(b, "b")
    check_same_m(a, b, "a", "b")
    return a, b


def log_euclidean(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Log-Euclidean distance (Arsigny et al. 2006), not squared.

    .. math:: d_{LE}(A, B) = \\| \\mathrm{logm} A - \\mathrm{logm} B \\|_F

    Parameters
    ----------
    a, b : array_like, shape (..., m, m)
        SPD matrices, broadcast against each other.

    Returns
    -------
    ndarray, shape (...)
    """
    a, b = _pair(a, b)
    diff = apply(a, np.log, name="a") - apply(b, np.log, name="b")
    return np.linalg.norm(diff, axis=(-2, -1))


def jbld(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Jensen-Bregman LogDet divergence (Cherian et al. 2011), the divergence itself.

    .. math:: J(A, B) = \\log\\det\\frac{A + B}{2} - \\frac{1}{2}\\log\\det(A B)

    Negative round-off (``J`` is >= 0 in exact arithmetic) is clipped at 0.
    pyRiemann's ``distance_logdet`` is :math:`\\sqrt{J}`.

    Parameters
    ----------
    a, b : array_like, shape (..., m, m)
        SPD matrices, broadcast against each other.

    Returns
    -------
    ndarray, shape (...)
    """
    a, b = _pair(a, b)
    # A matrix with two negative eigenvalues has a positive determinant, so
    # positive definiteness is checked on the eigenvalues, not on slogdet's sign.
    raise_not_pd("a", eigvalsh(a), a.shape[:-2])
    raise_not_pd("b", eigvalsh(b), b.shape[:-2])
    logdet_a = np.linalg.slogdet(a)[1]
    logdet_b = np.linalg.slogdet(b)[1]
    value = np.linalg.slogdet(0.5 * a + 0.5 * b)[1] - 0.5 * (logdet_a + logdet_b)
    return np.maximum(value, 0.0)


def affine_invariant(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Affine-invariant Riemannian distance (Pennec et al. 2006).

    .. math:: d_{AI}(A, B) = \\| \\mathrm{logm}(A^{-1/2} B A^{-1/2}) \\|_F
              = \\Big(\\sum_i \\log^2 \\lambda_i(A^{-1} B)\\Big)^{1/2}

    The generalized eigenvalues :math:`\\lambda_i(A^{-1} B)` are taken on
    :math:`2^{-a} A` and :math:`2^{-b} B` (exact rescalings) and shifted by
    :math:`(b - a) \\log 2` in the logarithm, so the distance stays finite
    for any finite SPD pair (``d(1e-300 I, 1e300 I)`` is 1953.8 for 2x2).
    For ``m >= 3``, when :math:`A^{-1/2} B A^{-1/2}` has a condition number
    above ``1e4`` its eigenvalues are the squared singular values of
    :math:`A^{-1/2} B^{1/2}`, accurate to about ``eps * sqrt(cond)`` relative
    (``eigh`` of the whitened matrix, as :func:`scipy.linalg.eigh` of the pair,
    only to ``eps * cond``): at condition number ``1e6`` of both inputs the
    distance is accurate, and symmetric, to about ``1e-11`` relative.

    Parameters
    ----------
    a, b : array_like, shape (..., m, m)
        SPD matrices, broadcast against each other.

    Returns
    -------
    ndarray, shape (...)
    """
    a, b = _pair(a, b)
    ea, eb = exponent(a), exponent(b)
    a, b = rescale(a, -ea), rescale(b, -eb)
    inv_root = apply(a, inv_sqrt, name="a")
    w = whitened_eigvalsh(inv_root, det_2x2(a), b, "b")
    shift = ((eb - ea) * LN2)[..., None]
    return np.sqrt(np.sum((np.log(w) + shift) ** 2, axis=-1))


_DISTANCES: dict[str, Callable[[ArrayLike, ArrayLike], NDArray[np.float64]]] = {
    "log_euclidean": log_euclidean,
    "jbld": jbld,
    "affine_invariant": affine_invariant,
}


def distance(a: ArrayLike, b: ArrayLike, metric: Metric = "log_euclidean") -> NDArray[np.float64]:
    """Distance or divergence between SPD matrices by name.

    Parameters
    ----------
    a, b : array_like, shape (..., m, m)
        SPD matrices, broadcast against each other.
    metric : {"log_euclidean", "jbld", "affine_invariant"}
        See :func:`log_euclidean`, :func:`jbld` (the divergence, not its square
        root) and :func:`affine_invariant`.

    Returns
    -------
    ndarray, shape (...)
    """
    try:
        fn = _DISTANCES[metric]
    except (KeyError, TypeError):
        raise ValueError(
            f"metric must be one of {sorted(_DISTANCES)}; found {metric!r}"
        ) from None
    return fn(a, b)

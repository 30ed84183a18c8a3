"""Validation of SPD and symmetric matrices, and the projection onto the SPD cone.

Every public geometry function validates its matrix arguments with
:func:`check_symmetric` or :func:`check_spd`: finite, real (complex values
refused, not cut to their real part), square and symmetric to a relative
tolerance; errors name the argument and give the index of the first
offending matrix of a batch.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs._validation import positive_float, real_array
from spd_envs.geometry.kernels import (
    apply,
    batch_index,
    eigvalsh,
    positive_definite,
    raise_not_pd,
)

__all__ = [
    "SYMMETRY_RTOL",
    "check_symmetric",
    "check_spd",
    "is_spd",
    "project_spd",
]


#: Relative tolerance on ``|x - x^T|`` (scaled by ``max |x|``) for symmetry.
SYMMETRY_RTOL = 1e-8


_RTOL_REMEDY = f"it bounds max|x - x^T| / max|x| (default {SYMMETRY_RTOL:g})"


def as_square(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return ``x`` as a float64 array of shape ``(..., m, m)`` with finite values."""
    arr = real_array(x, name, finite=False, copy=False)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2] or arr.shape[-1] == 0:
        raise ValueError(
            f"{name} must have shape (..., m, m) with m >= 1; found shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=(-2, -1)))[0]
        raise ValueError(
            f"{name} must contain only finite values; found NaN or inf in the matrix "
            f"at index {batch_index(int(bad), arr.shape[:-2])}"
        )
    return arr


def _asymmetry(arr: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``max |x - x^T|`` and ``max |x|`` of each matrix."""
    m = arr.shape[-1]
    flat = (arr.shape[:-2]) + (m * m,)
    upper = np.triu_indices(m, 1)
    asym = np.abs(arr[..., upper[0], upper[1]] - arr[..., upper[1], upper[0]])
    asym = asym.max(axis=-1) if m > 1 else np.zeros(arr.shape[:-2])
    return asym, np.abs(arr).reshape(flat).max(axis=-1)


def check_symmetric(
    x: ArrayLike, name: str = "x", *, rtol: float = SYMMETRY_RTOL
) -> NDArray[np.float64]:
    """Validate a batch of symmetric matrices and return it as float64.

    Parameters
    ----------
    x : array_like, shape (..., m, m)
        Matrices to check.
    name : str
        Argument name used in error messages.
    rtol : float
        Largest accepted ``max |x - x^T|`` relative to ``max |x|`` of each matrix.

    Returns
    -------
    ndarray, shape (..., m, m)
        The input as a float64 array (not copied when already float64).

    Raises
    ------
    ValueError
        If ``x`` is not square, holds NaN or inf, or is not symmetric.
    """
    rtol = positive_float(rtol, "rtol", allow_zero=True, remedy=_RTOL_REMEDY)
    arr = as_square(x, name)
    asym, scale = _asymmetry(arr)
    scale = np.maximum(scale, np.finfo(float).tiny)
    bad = asym > rtol * scale
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        rel = float(np.ravel(asym / scale)[k])
        raise ValueError(
            f"{name} must be symmetric; the matrix at index "
            f"{batch_index(k, arr.shape[:-2])} has max|x - x^T| / max|x| = {rel:.3g} "
            f"> {rtol:.1g} (symmetrize with (x + x^T) / 2, or use "
            "spd_envs.manifold.project_spd)"
        )
    return arr


def check_spd(
    x: ArrayLike, name: str = "x", *, rtol: float = SYMMETRY_RTOL
) -> NDArray[np.float64]:
    """Validate a batch of SPD matrices and return it as float64.

    Parameters
    ----------
    x : array_like, shape (..., m, m)
        Matrices to check.
    name : str
        Argument name used in error messages.
    rtol : float
        Symmetry tolerance, as in :func:`check_symmetric`.

    Returns
    -------
    ndarray, shape (..., m, m)
        The validated input as float64.

    Raises
    ------
    ValueError
        If ``x`` is not square, not finite, not symmetric, or has an eigenvalue
        ``<= 0``; the message gives the index of the first offending matrix.
    """
    arr = check_symmetric(x, name, rtol=rtol)
    raise_not_pd(name, eigvalsh(arr), arr.shape[:-2])
    return arr


def is_spd(x: ArrayLike, *, rtol: float = SYMMETRY_RTOL) -> NDArray[np.bool_] | bool:
    """Tell which matrices of a batch are symmetric positive definite.

    A matrix is SPD here when it is finite, symmetric up to ``rtol`` (relative to
    its largest entry) and all its eigenvalues are strictly positive.

    Parameters
    ----------
    x : array_like, shape (..., m, m)
    rtol : float
        Symmetry tolerance.

    Returns
    -------
    bool or ndarray of bool, shape (...)
    """
    rtol = positive_float(rtol, "rtol", allow_zero=True, remedy=_RTOL_REMEDY)
    arr = real_array(x, "x", finite=False, copy=False)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2] or arr.shape[-1] == 0:
        raise ValueError(f"x must have shape (..., m, m); found shape {arr.shape}")
    finite = np.all(np.isfinite(arr), axis=(-2, -1))
    safe = np.where(finite[..., None, None], arr, 1.0)
    asym, scale = _asymmetry(safe)
    symmetric = asym <= rtol * scale
    sym = 0.5 * (safe + np.swapaxes(safe, -1, -2))
    positive = positive_definite(sym)
    out = finite & symmetric & positive
    return bool(out) if out.ndim == 0 else out


def project_spd(x: ArrayLike, min_eig: float = 1e-8) -> NDArray[np.float64]:
    """Project matrices onto the SPD cone by flooring their eigenvalues.

    .. math:: P(X) = V \\max(\\Lambda, \\lambda_{min}) V^T,
              \\quad V \\Lambda V^T = (X + X^T) / 2

    This is the explicit, opt-in remedy that the validation errors point to;
    no function of this module projects silently.

    Parameters
    ----------
    x : array_like, shape (..., m, m)
        Finite square matrices (symmetrized first).
    min_eig : float
        Smallest eigenvalue of the result, > 0.

    Returns
    -------
    ndarray, shape (..., m, m)
    """
    min_eig = positive_float(min_eig, "min_eig", remedy="the floor of the eigenvalues, e.g. 1e-8")
    arr = as_square(x, "x")
    sym = 0.5 * (arr + np.swapaxes(arr, -1, -2))
    return apply(sym, lambda w: np.maximum(w, min_eig), positive=False)


def check_same_m(a: NDArray, b: NDArray, name_a: str, name_b: str) -> None:
    if a.shape[-1] != b.shape[-1]:
        raise ValueError(
            f"{name_a} and {name_b} must hold matrices of the same size; found "
            f"{a.shape[-1]}x{a.shape[-1]} and {b.shape[-1]}x{b.shape[-1]}"
        )
    try:
        np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    except ValueError:
        raise ValueError(
            f"{name_a} and {name_b} must have broadcastable batch shapes; found "
            f"{a.shape[:-2]} and {b.shape[:-2]}"
        ) from None

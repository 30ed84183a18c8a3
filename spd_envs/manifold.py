"""Geometry of the manifold of symmetric positive definite (SPD) matrices.

Plain functions over batches: every function takes arrays of shape
``(..., m, m)`` (tangent vectors are symmetric ``(..., m, m)`` arrays, Mandel
vectors are ``(..., n)`` arrays with ``n = m (m + 1) / 2``) and broadcasts over
the leading axes.

Log/Exp maps and parallel transport use the affine-invariant metric
(Pennec et al. 2006), base point first as in the maths:
``log_map(base, point)`` is :math:`\\mathrm{Log}_{base}(point)`.

Matrix functions of symmetric matrices are computed from one symmetric
eigendecomposition (the closed forms of :mod:`spd_envs._spd2` for ``m = 2``,
:func:`numpy.linalg.eigh` otherwise) and the results are symmetrized.

Numerical range: every function accepts any finite input its validator
accepts and returns finite values or raises a ``ValueError`` that says the
result overflows (never NaN or inf). Inputs are rescaled by powers of two
first (exact), so ``logm``, ``sqrtm``, ``log_map``, ``transport`` and the
distances work across the whole float64 range; a whitened matrix
:math:`A^{-1/2} B A^{-1/2}` of an SPD pair is never refused as indefinite,
however ill-conditioned the pair (see "Numerical range" in
docs/conventions.md). Complex input is refused, not cut to its real part.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs import _spd2
from spd_envs._validation import finite_float, positive_float, positive_int

__all__ = [
    "ConvergenceWarning",
    "ConvergenceError",
    "FrechetMeanInfo",
    "sqrtm",
    "invsqrtm",
    "logm",
    "expm",
    "powm",
    "log_map",
    "exp_map",
    "transport",
    "geodesic",
    "vec",
    "mat",
    "congruence_matrix",
    "log_euclidean",
    "jbld",
    "affine_invariant",
    "distance",
    "frechet_mean",
    "is_spd",
    "check_spd",
    "check_symmetric",
    "project_spd",
    "random_spd",
]

Metric = Literal["log_euclidean", "jbld", "affine_invariant"]

#: Relative tolerance on ``|x - x^T|`` (scaled by ``max |x|``) for symmetry.
SYMMETRY_RTOL = 1e-8

#: Largest condition number :func:`random_spd` draws: every draw is then SPD
#: (the rounding of ``Q diag(w) Q^T`` is ~``m eps cond`` relative to the
#: smallest eigenvalue).
MAX_RANDOM_COND = 1e14


_RTOL_REMEDY = f"it bounds max|x - x^T| / max|x| (default {SYMMETRY_RTOL:g})"


class ConvergenceWarning(UserWarning):
    """An iterative geometric algorithm stopped at ``max_iter`` before ``tol``."""


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------


def _batch_index(flat_index: int, batch_shape: tuple[int, ...]) -> tuple[int, ...] | int:
    if len(batch_shape) == 0:
        return ()
    index = np.unravel_index(flat_index, batch_shape)
    return int(index[0]) if len(index) == 1 else tuple(int(i) for i in index)


def _real_array(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return ``x`` as a float64 array, refusing complex values rather than dropping
    their imaginary part (numpy's cast would keep only the real part)."""
    if type(x) is np.ndarray and x.dtype.kind in "fiub":
        return x.astype(np.float64, copy=False)
    try:
        raw = np.asarray(x)
        if np.iscomplexobj(raw) or (
            raw.dtype == object and any(isinstance(v, complex) for v in raw.flat)
        ):
            raise ValueError(
                f"{name} must be real; found dtype {raw.dtype} (complex values are not "
                "supported: pass the real matrix, e.g. x.real if the imaginary part is zero)"
            )
        return np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        if "must be real" in str(exc):
            raise
        raise ValueError(f"{name} must be a real numeric array; {exc}") from None


def _as_square(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return ``x`` as a float64 array of shape ``(..., m, m)`` with finite values."""
    arr = _real_array(x, name)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2] or arr.shape[-1] == 0:
        raise ValueError(
            f"{name} must have shape (..., m, m) with m >= 1; found shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=(-2, -1)))[0]
        raise ValueError(
            f"{name} must contain only finite values; found NaN or inf in the matrix "
            f"at index {_batch_index(int(bad), arr.shape[:-2])}"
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
    arr = _as_square(x, name)
    asym, scale = _asymmetry(arr)
    scale = np.maximum(scale, np.finfo(float).tiny)
    bad = asym > rtol * scale
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        rel = float(np.ravel(asym / scale)[k])
        raise ValueError(
            f"{name} must be symmetric; the matrix at index "
            f"{_batch_index(k, arr.shape[:-2])} has max|x - x^T| / max|x| = {rel:.3g} "
            f"> {rtol:.1g} (symmetrize with (x + x^T) / 2, or use "
            "spd_envs.manifold.project_spd)"
        )
    return arr


def _raise_not_pd(name: str, eigvals: NDArray[np.float64], batch_shape: tuple[int, ...]) -> None:
    smallest = eigvals.min(axis=-1)
    bad = smallest <= 0
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{name} must be symmetric positive definite; smallest eigenvalue "
            f"{float(np.ravel(smallest)[k]):.6g} at index {_batch_index(k, batch_shape)} "
            "(use spd_envs.manifold.project_spd to floor the eigenvalues)"
        )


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
    _raise_not_pd(name, _eigvalsh(arr), arr.shape[:-2])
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
    arr = _real_array(x, "x")
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2] or arr.shape[-1] == 0:
        raise ValueError(f"x must have shape (..., m, m); found shape {arr.shape}")
    finite = np.all(np.isfinite(arr), axis=(-2, -1))
    safe = np.where(finite[..., None, None], arr, 1.0)
    asym, scale = _asymmetry(safe)
    symmetric = asym <= rtol * scale
    sym = 0.5 * (safe + np.swapaxes(safe, -1, -2))
    positive = _eigvalsh(sym).min(axis=-1) > 0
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
    arr = _as_square(x, "x")
    sym = 0.5 * (arr + np.swapaxes(arr, -1, -2))
    return _apply(sym, lambda w: np.maximum(w, min_eig), positive=False)


# ---------------------------------------------------------------------------
# Eigendecomposition kernels
# ---------------------------------------------------------------------------


def _eigvalsh(x: NDArray[np.float64], det: _spd2.Det | None = None) -> NDArray[np.float64]:
    """Eigenvalues in ascending order; the accurate closed form of :mod:`_spd2` for 2x2."""
    if x.shape[-1] == 2:
        return _spd2.eigvalsh(x, det)
    return np.linalg.eigvalsh(x)


def _from_eig(w: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the symmetric matrix ``V diag(w) V^T``."""
    out = (v * w[..., None, :]) @ np.swapaxes(v, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def _apply_many(
    x: NDArray[np.float64],
    fns: tuple[Callable[[NDArray[np.float64]], NDArray[np.float64]], ...],
    *,
    name: str = "x",
    positive: bool = True,
    det: _spd2.Det | None = None,
) -> list[NDArray[np.float64]]:
    """Scalar functions of the eigenvalues of symmetric matrices, one decomposition.

    With ``positive``, raise the positive-definiteness error for ``name`` when
    an eigenvalue is ``<= 0``. For 2x2 the closed form of :mod:`_spd2`
    (``det``: the determinants, when known more accurately than from the
    entries, as for a whitened matrix), :func:`numpy.linalg.eigh` otherwise.
    """
    if x.shape[-1] == 2:
        lo, hi, c2, s2, cs = _spd2.eig(x, det)
        if positive:
            _raise_not_pd(name, lo[..., None], x.shape[:-2])
        return [_spd2.assemble(fn(lo), fn(hi), c2, s2, cs) for fn in fns]
    w, v = np.linalg.eigh(x)
    if positive:
        _raise_not_pd(name, w, x.shape[:-2])
    return [_from_eig(fn(w), v) for fn in fns]


def _apply(
    x: NDArray[np.float64],
    fn: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    *,
    name: str = "x",
    positive: bool = True,
    det: _spd2.Det | None = None,
) -> NDArray[np.float64]:
    """:func:`_apply_many` of one function."""
    return _apply_many(x, (fn,), name=name, positive=positive, det=det)[0]


def _inv_sqrt(w: NDArray[np.float64]) -> NDArray[np.float64]:
    return 1.0 / np.sqrt(w)


def _sqrt_invsqrt(
    x: NDArray[np.float64], name: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Square root and inverse square root from one eigendecomposition."""
    root, inv_root = _apply_many(x, (np.sqrt, _inv_sqrt), name=name)
    return root, inv_root


def _congruence(a: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the symmetric matrix ``a x a^T`` for symmetric ``x``."""
    if a.shape[-1] == 2:
        return _spd2.congruence(a, x)
    out = a @ x @ np.swapaxes(a, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def _whiten(
    inv_root: NDArray[np.float64], point: NDArray[np.float64], det_base: _spd2.Det | None
) -> tuple[NDArray[np.float64], _spd2.Det | None]:
    """``F^{-1} point F^{-T}`` for ``inv_root`` :math:`= F^{-1}` with :math:`F F^T` = base,
    and, for 2x2, its determinant ``det point / det base``.

    The determinant from the inputs keeps the whitened matrix's smaller
    eigenvalue positive and accurate where its rounded entries would not.
    """
    whitened = _congruence(inv_root, point)
    if point.shape[-1] != 2 or det_base is None:
        return whitened, None
    return whitened, _spd2.det_ratio(_spd2.det(point), det_base)


def _det(x: NDArray[np.float64]) -> _spd2.Det | None:
    """Determinant for :func:`_whiten` (2x2 only)."""
    return _spd2.det(x) if x.shape[-1] == 2 else None


def _exponent(x: NDArray[np.float64]) -> NDArray[np.int_]:
    """Even ``e`` per matrix with ``max |x 2^-e|`` in ``[1/4, 1)`` (exact rescaling)."""
    top = np.max(np.abs(x), axis=(-2, -1))
    e = np.frexp(np.where(top > 0, top, 1.0))[1]
    return e + (e % 2)


def _rescale(x: NDArray[np.float64], e: NDArray[np.int_]) -> NDArray[np.float64]:
    """``x 2^e`` per matrix (exact)."""
    return np.ldexp(x, np.asarray(e)[..., None, None])


def _finite_result(out: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    """``out``, or the ValueError that ``what`` overflows (never inf or NaN returned)."""
    if not np.all(np.isfinite(out)):
        raise ValueError(
            f"{what} overflows: the result has entries beyond the float64 range "
            f"(about 1.8e308); rescale the input"
        )
    return out


# ---------------------------------------------------------------------------
# Matrix functions
# ---------------------------------------------------------------------------


_LN2 = float(np.log(2.0))
_LOG_MAX = float(np.log(np.finfo(float).max))
_LOG_TINY = float(np.log(np.finfo(float).tiny))


def _per_matrix(v: NDArray, m: int) -> NDArray:
    """A per-matrix scalar shaped for the eigenvalue arrays of :func:`_apply` (``(...)``
    for the 2x2 closed form, ``(..., m)`` for ``eigh``)."""
    v = np.asarray(v, dtype=np.float64)
    return v if m == 2 else v[..., None]


def _checked_exp(what: str) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """``exp`` of eigenvalues that raises instead of overflowing to inf or underflowing to 0."""

    def fn(w: NDArray[np.float64]) -> NDArray[np.float64]:
        if np.any(w > _LOG_MAX) or np.any(w < _LOG_TINY):
            worst = float(np.max(w)) if np.any(w > _LOG_MAX) else float(np.min(w))
            raise ValueError(
                f"{what} overflows: an eigenvalue of the result would be exp({worst:.6g}), "
                f"outside the float64 range (exponents in [{_LOG_TINY:.1f}, {_LOG_MAX:.1f}]); "
                "scale the input down"
            )
        return np.exp(w)

    return fn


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
    e = _exponent(x)
    return _rescale(_apply(_rescale(x, -e), np.sqrt), e // 2)


def invsqrtm(x: ArrayLike) -> NDArray[np.float64]:
    """Inverse principal square root of SPD matrices, :math:`V \\Lambda^{-1/2} V^T`.

    Rescaled as :func:`sqrtm`; raises a ``ValueError`` if the result overflows
    (eigenvalues below about ``1e-308``).
    """
    x = check_symmetric(x, "x")
    e = _exponent(x)
    return _finite_result(_rescale(_apply(_rescale(x, -e), _inv_sqrt), -(e // 2)), "invsqrtm")


def logm(x: ArrayLike) -> NDArray[np.float64]:
    """Principal logarithm of SPD matrices, :math:`V \\log(\\Lambda) V^T`.

    Computed as :math:`\\mathrm{logm}(x 2^{-e}) + e \\log 2\\, I` (exact rescaling).
    """
    x = check_symmetric(x, "x")
    e = _exponent(x)
    out = _apply(_rescale(x, -e), np.log)
    out += (e * _LN2)[..., None, None] * np.eye(x.shape[-1])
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
    return _finite_result(_apply(x, _checked_exp("expm"), positive=False), "expm")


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
    e = _exponent(x)
    offset = _per_matrix(p * e * _LN2, x.shape[-1])
    exp = _checked_exp("powm")
    out = _apply(_rescale(x, -e), lambda w: exp(p * np.log(w) + offset))
    return _finite_result(out, "powm")


# ---------------------------------------------------------------------------
# Whitened matrices
# ---------------------------------------------------------------------------


#: Whitened matrices of larger condition number are decomposed from an SVD of a
#: factor instead of ``eigh``: ``eigh`` gets their smallest eigenvalue only to about
#: ``eps * cond`` relative (1e-4 at cond 1e12, far samples of a weighted mean), the
#: SVD of the factor to about ``eps * sqrt(cond)``.
_EIGH_MAX_COND = 1e4


def _whitened_factor(
    inv_root: NDArray[np.float64], point: NDArray[np.float64], bad: NDArray[np.bool_], name: str
) -> NDArray[np.float64]:
    """:math:`C = B^{-1/2} P^{1/2}` of the pairs selected by ``bad`` (broadcast first)."""
    shape = bad.shape + point.shape[-2:]
    point = np.broadcast_to(point, shape)[bad]
    return np.broadcast_to(inv_root, shape)[bad] @ _apply(point, np.sqrt, name=name)


def _factor_eigh(c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eigenvalues (ascending) and eigenvectors of :math:`C C^T` from the SVD of ``C``."""
    u, sigma, _ = np.linalg.svd(c)
    return (sigma**2)[..., ::-1], u[..., ::-1]


def _whitened_apply(
    inv_root: NDArray[np.float64],
    det_base: _spd2.Det | None,
    point: NDArray[np.float64],
    fns: tuple[Callable[[NDArray[np.float64]], NDArray[np.float64]], ...],
    name: str,
    point_factor: NDArray[np.float64] | None = None,
) -> list[NDArray[np.float64]]:
    """Spectral functions of :math:`M = B^{-1/2} P B^{-1/2}` for SPD ``B``, ``P``.

    ``M`` is SPD, but for ill-conditioned pairs its rounded entries need not
    be, and ``eigh`` of them resolves the small eigenvalues only to
    ``eps * cond(M)`` relative. The 2x2 closed form takes
    ``det M = det P / det B`` from the inputs. For ``m >= 3`` the matrices of
    condition number above ``1e4`` (or with an eigenvalue ``<= 0``) are redone
    from the SVD of :math:`C = B^{-1/2} R`, :math:`R R^T = P`
    (:math:`M = C C^T`: the eigenvalues are the squared singular values,
    never negative, with relative error ``eps * cond(C) = eps * sqrt(cond M)``).
    ``point_factor`` is ``R`` (``P^{1/2}`` is computed where needed if None);
    with it, ``M`` is formed as :math:`C C^T` too.
    """
    m = point.shape[-1]
    if m == 2:
        whitened, det = _whiten(inv_root, point, det_base)
        return _apply_many(whitened, fns, name=name, det=det)
    if point_factor is None:
        whitened = _congruence(inv_root, point)
    else:
        c = inv_root @ point_factor
        whitened = _congruence(c, np.eye(m))
    w, v = np.linalg.eigh(whitened)
    bad = w[..., 0] <= w[..., -1] / _EIGH_MAX_COND
    if np.any(bad):
        c_bad = c[bad] if point_factor is not None else _whitened_factor(inv_root, point, bad, name)
        w[bad], v[bad] = _factor_eigh(c_bad)
        _raise_not_pd(name, w, whitened.shape[:-2])
    return [_from_eig(fn(w), v) for fn in fns]


def _whitened_eigvalsh(
    inv_root: NDArray[np.float64],
    det_base: _spd2.Det | None,
    point: NDArray[np.float64],
    name: str,
) -> NDArray[np.float64]:
    """Eigenvalues of :math:`B^{-1/2} P B^{-1/2}` as in :func:`_whitened_apply`."""
    whitened, det = _whiten(inv_root, point, det_base)
    w = _eigvalsh(whitened, det)
    bad = w[..., 0] <= w[..., -1] / _EIGH_MAX_COND
    if point.shape[-1] != 2 and np.any(bad):
        c = _whitened_factor(inv_root, point, bad, name)
        w[bad] = np.sort(np.linalg.svd(c, compute_uv=False) ** 2, axis=-1)
    _raise_not_pd(name, w, whitened.shape[:-2])
    return w


# ---------------------------------------------------------------------------
# Riemannian operations (affine-invariant metric)
# ---------------------------------------------------------------------------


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
    _check_same_m(base, point, "base", "point")
    ea, eb = _exponent(base), _exponent(point)
    base, point = _rescale(base, -ea), _rescale(point, -eb)
    root, inv_root = _sqrt_invsqrt(base, "base")
    (inner,) = _whitened_apply(inv_root, _det(base), point, (np.log,), "point")
    out = _congruence(root, inner) + ((eb - ea) * _LN2)[..., None, None] * base
    return _finite_result(_rescale(out, ea), "log_map")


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
    _check_same_m(base, tangent, "base", "tangent")
    root, inv_root = _sqrt_invsqrt(base, "base")
    inner = _apply(_congruence(inv_root, tangent), _checked_exp("exp_map"), positive=False)
    return _finite_result(_congruence(root, inner), "exp_map")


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
    _check_same_m(start, end, "start", "end")
    _check_same_m(start, tangent, "start", "tangent")
    ea, eb = _exponent(start), _exponent(end)
    start, end = _rescale(start, -ea), _rescale(end, -eb)
    inv_root = _apply(start, _inv_sqrt, name="start")
    root_end = _apply(end, np.sqrt, name="end")
    f = root_end @ inv_root
    if f.shape[-1] == 2:
        rotation = _spd2.polar_rotation(f)
    else:
        u, _, vt = np.linalg.svd(f)
        rotation = u @ vt
    whitened = _congruence(inv_root, tangent)
    out = _congruence(root_end @ rotation, whitened)
    return _finite_result(_rescale(out, eb - ea), "transport")


def _geodesic_factors(
    start: NDArray[np.float64], end: NDArray[np.float64], name: str = "end"
) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
    """:math:`A^{1/2}` and the eigendecomposition of :math:`A^{-1/2} B A^{-1/2}`.

    For validated SPD ``start`` (A) and ``end`` (B); with them
    :func:`_geodesic_at` evaluates points of the geodesic without decomposing
    again (the goal filter of the DMP calls it at every step).
    """
    root, inv_root = _sqrt_invsqrt(start, "start")
    whitened, det = _whiten(inv_root, end, _det(start))
    if end.shape[-1] == 2:
        lo, hi, c2, s2, cs = _spd2.eig(whitened, det)
        _raise_not_pd(name, lo[..., None], whitened.shape[:-2])
        return root, [np.log(lo), np.log(hi), c2, s2, cs]
    w, v = np.linalg.eigh(whitened)
    if np.any(w[..., 0] <= 0):
        (log_m,) = _whitened_apply(inv_root, None, end, (np.log,), name)
        w, v = np.linalg.eigh(log_m)
        return root, [w, v]
    return root, [np.log(w), v]


def _geodesic_at(
    factors: tuple[NDArray[np.float64], list[NDArray[np.float64]]], t: ArrayLike
) -> NDArray[np.float64]:
    """:math:`\\gamma(t) = A^{1/2} \\exp(t \\log M) A^{1/2}` from :func:`_geodesic_factors`.

    ``t`` broadcasts against the batch shape of the end points (a leading
    axis of times gives a ``(K, ..., m, m)`` result).
    """
    root, parts = factors
    t = np.asarray(t, dtype=np.float64)
    if len(parts) == 5:
        log_lo, log_hi, c2, s2, cs = parts
        inner = _spd2.assemble(np.exp(t * log_lo), np.exp(t * log_hi), c2, s2, cs)
    else:
        log_w, v = parts
        inner = _from_eig(np.exp(t[..., None] * log_w), v)
    return _congruence(root, inner)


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
    _check_same_m(start, end, "start", "end")
    t = _real_array(t, "t")
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite")
    with np.errstate(over="ignore"):
        out = _geodesic_at(_geodesic_factors(start, end), t)
    return _finite_result(out, "geodesic")


def _check_same_m(a: NDArray, b: NDArray, name_a: str, name_b: str) -> None:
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


# ---------------------------------------------------------------------------
# Mandel vectorization
# ---------------------------------------------------------------------------


@lru_cache(maxsize=None)
def _mandel_indices(m: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Row and column indices and weights: diagonal first, then each superdiagonal."""
    rows = [np.arange(m - k) for k in range(m)]
    cols = [np.arange(k, m) for k in range(m)]
    row = np.concatenate(rows)
    col = np.concatenate(cols)
    weight = np.where(row == col, 1.0, np.sqrt(2.0))
    for arr in (row, col, weight):
        arr.flags.writeable = False
    return row, col, weight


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
    return _vec(check_symmetric(sym, "sym"))


def _vec(sym: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`vec` without validation, for inner loops."""
    row, col, weight = _mandel_indices(sym.shape[-1])
    return sym[..., row, col] * weight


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
    arr = _real_array(v, "v")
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
    return _mat(arr, m)


def _mat(v: NDArray[np.float64], m: int) -> NDArray[np.float64]:
    """:func:`mat` without validation, for inner loops (``m`` given)."""
    row, col, weight = _mandel_indices(m)
    out = np.empty(v.shape[:-1] + (m, m))
    scaled = v / weight
    out[..., row, col] = scaled
    out[..., col, row] = scaled
    return out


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
    a = _as_square(a, "a")
    m = a.shape[-1]
    n = m * (m + 1) // 2
    basis = _mat(np.eye(n), m)  # basis[j] = mat(e_j)
    images = a[..., None, :, :] @ basis @ np.swapaxes(a, -1, -2)[..., None, :, :]
    return np.swapaxes(_vec(images), -1, -2)


# ---------------------------------------------------------------------------
# Distances
# ---------------------------------------------------------------------------


def _pair(a: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a = check_symmetric(a, "a")
    b = check_symmetric(b, "b")
    _check_same_m(a, b, "a", "b")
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
    diff = _apply(a, np.log, name="a") - _apply(b, np.log, name="b")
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
    _raise_not_pd("a", _eigvalsh(a), a.shape[:-2])
    _raise_not_pd("b", _eigvalsh(b), b.shape[:-2])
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
    ea, eb = _exponent(a), _exponent(b)
    a, b = _rescale(a, -ea), _rescale(b, -eb)
    inv_root = _apply(a, _inv_sqrt, name="a")
    w = _whitened_eigvalsh(inv_root, _det(a), b, "b")
    shift = ((eb - ea) * _LN2)[..., None]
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


# ---------------------------------------------------------------------------
# Means
# ---------------------------------------------------------------------------


class FrechetMeanInfo(NamedTuple):
    """Convergence report of :func:`frechet_mean` (with ``return_info=True``).

    Attributes
    ----------
    converged : ndarray of bool, shape (...)
        Whether each mean reached the tolerance.
    n_iter : int
        Iterations run (step trials, accepted or not).
    grad_norm : ndarray, shape (...)
        Final :math:`\\|\\sum_i w_i \\mathrm{logm}(M^{-1/2} X_i M^{-1/2})\\|_F`
        of each mean (half the Riemannian gradient norm of the cost).
    rms_distance : ndarray, shape (...)
        Final :math:`(\\sum_i w_i d_{AI}^2(M, X_i))^{1/2}`.
    """

    converged: NDArray[np.bool_]
    n_iter: int
    grad_norm: NDArray[np.float64]
    rms_distance: NDArray[np.float64]


class ConvergenceError(RuntimeError):
    """An iterative geometric algorithm stopped at ``max_iter`` before ``tol``."""


#: Sufficient-decrease constant of the backtracking line search (Armijo).
_ARMIJO = 1e-4
_TINY = np.finfo(float).tiny
_SQRT_EPS = float(np.sqrt(np.finfo(float).eps))


def _frechet_terms(
    x: NDArray[np.float64],
    root_x: NDArray[np.float64] | None,
    w: NDArray[np.float64],
    factor: NDArray[np.float64],
    log_det: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The step ``J`` and the cost of :func:`frechet_mean` at :math:`M = F F^T`.

    ``factor`` is ``F``, ``log_det`` is :math:`\\log\\det F` and ``root_x`` the
    square roots of the samples (for ``m >= 3``). Whitening by ``F`` instead of
    :math:`M^{1/2}` rotates ``J`` (:math:`F = M^{1/2} Q`, ``Q`` orthogonal) but
    changes neither its norm nor the cost, and the iterate stays positive
    definite by construction however ill-conditioned it is.
    """
    inv_f = np.linalg.inv(factor)[:, None]
    det = _spd2.det_from_log(2.0 * log_det[:, None]) if x.shape[-1] == 2 else None
    (logs,) = _whitened_apply(inv_f, det, x[None], (np.log,), "x", point_factor=root_x)
    step = np.einsum("kn,knij->kij", w, logs)
    cost = np.einsum("kn,kn->k", w, np.sum(logs * logs, axis=(-2, -1)))
    return step, cost


def frechet_mean(
    x: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    max_iter: int = 100,
    tol: float = 1e-10,
    return_info: bool = False,
) -> NDArray[np.float64] | tuple[NDArray[np.float64], FrechetMeanInfo]:
    """Weighted Fréchet (Karcher) mean under the affine-invariant metric.

    Minimizes :math:`f(M) = \\sum_i w_i\\, d_{AI}^2(M, X_i)` by Riemannian
    gradient descent with the Gauss-Newton direction (Pennec et al. 2006) and
    a backtracking line search, started at the weighted Log-Euclidean mean:

    .. math:: J = \\sum_i w_i\\, \\mathrm{logm}(M^{-1/2} X_i M^{-1/2}),\\qquad
              M \\leftarrow M^{1/2} \\mathrm{expm}(t J) M^{1/2},

    where :math:`-2 M^{1/2} J M^{1/2}` is the Riemannian gradient of ``f``.
    The step ``t`` starts at 1 (the plain Gauss-Newton step). A trial step is
    accepted when the Armijo condition :math:`f(M_t) \\le f(M) - 2 \\cdot
    10^{-4}\\, t \\|J\\|_F^2` holds or, within :math:`\\sqrt{\\epsilon}\\, f`
    of ``f`` (where ``f`` is flat to its round-off), when
    :math:`\\|J_t\\|_F < \\|J\\|_F`. The next trial step zeroes the secant
    model :math:`J_t \\approx (1 - t h) J` along the step: at most 1 after an
    accepted step, in ``[t/10, t/2]`` after a refused one. The unit step alone
    diverges on spread samples; with the line search no accepted step
    increases ``f`` beyond its round-off.
    Iterations stop when :math:`\\|J\\|_F \\le \\mathrm{tol}\\,
    \\max(1, \\sqrt{f(M)})`, a tolerance relative to the root-mean-square
    distance of the samples (see "Fréchet mean" in docs/conventions.md).

    ``J`` and ``f`` are needed to ``1e-10`` however far a lightly weighted
    sample lies: its whitened matrix :math:`F^{-1} X_i F^{-T}` may have a
    condition number of ``1e12`` (samples and mean at ``1e6``), whose smallest
    eigenvalue ``eigh`` resolves only to ``1e-4``. Such matrices are decomposed
    from the SVD of :math:`F^{-1} X_i^{1/2}` instead (see
    :func:`affine_invariant`), so the line search and the stopping test see
    ``f`` and ``J``, not their round-off.

    Parameters
    ----------
    x : array_like, shape (N, m, m)
        SPD samples.
    weights : array_like, shape (N,) or (..., N), optional
        Non-negative weights, normalized to sum to one along the last axis; each
        row of a ``(..., N)`` array gives one mean (one per mixture component,
        say), all computed in one batched iteration. Uniform by default.
    max_iter : int
        Largest number of iterations (step trials), >= 1.
    tol : float
        Relative tolerance on :math:`\\|J\\|_F`, > 0.
    return_info : bool
        Return a :class:`FrechetMeanInfo` beside the mean instead of raising
        when a mean does not converge; the caller then checks
        ``info.converged``.

    Returns
    -------
    mean : ndarray, shape (m, m) or (..., m, m)
    info : FrechetMeanInfo
        Only with ``return_info=True``.

    Raises
    ------
    ConvergenceError
        Without ``return_info``, if a mean does not reach ``tol`` within
        ``max_iter`` iterations.
    ValueError
        On invalid samples, weights or settings.
    """
    x = check_spd(x, "x")
    if x.ndim != 3 or x.shape[0] == 0:
        raise ValueError(f"x must have shape (N, m, m) with N >= 1; found {x.shape}")
    n, m = x.shape[0], x.shape[-1]
    if weights is None:
        w = np.full(n, 1.0 / n)
    else:
        w = _real_array(weights, "weights")
        if w.ndim == 0 or w.shape[-1] != n:
            raise ValueError(
                f"weights must have shape (N,) or (..., N) with N = {n}; found {w.shape}"
            )
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and non-negative")
        total = w.sum(axis=-1, keepdims=True)
        if np.any(total <= 0):
            raise ValueError("weights must have a positive sum along the last axis")
        w = w / total
    max_iter = positive_int(max_iter, "max_iter", remedy="the default is 100")
    tol = positive_float(tol, "tol", remedy="a relative gradient-norm tolerance, e.g. 1e-10")

    batch = w.shape[:-1]
    w = w.reshape(-1, n)
    log_x, root_x = _apply_many(x, (np.log, np.sqrt))
    root_x = None if m == 2 else root_x
    mean_log = np.einsum("kn,nij->kij", w, log_x)
    factor = _apply(0.5 * mean_log, np.exp, positive=False)
    log_det = 0.5 * np.trace(mean_log, axis1=-2, axis2=-1)
    step, cost = _frechet_terms(x, root_x, w, factor, log_det)
    gnorm = np.linalg.norm(step, axis=(-2, -1))
    t = np.ones(w.shape[0])
    done = gnorm <= tol * np.maximum(1.0, np.sqrt(cost))
    n_iter = 0
    while not np.all(done) and n_iter < max_iter:
        n_iter += 1
        k = np.flatnonzero(~done)
        # Exp_M(t F J F^T) = F expm(t J) F^T: the new factor is F expm(t J / 2)
        half = 0.5 * t[k, None, None] * step[k]
        t_factor = factor[k] @ _apply(half, np.exp, positive=False)
        t_log_det = log_det[k] + np.trace(half, axis1=-2, axis2=-1)
        t_step, t_cost = _frechet_terms(x, root_x, w[k], t_factor, t_log_det)
        t_gnorm = np.linalg.norm(t_step, axis=(-2, -1))
        # Near the mean f is flat to its round-off (which grows with the
        # conditioning of the whitened samples, ~1e-12 relative at cond 1e6):
        # within sqrt(eps) of f, a smaller gradient norm decides.
        slack = _SQRT_EPS * cost[k]
        accept = (t_cost <= cost[k] - 2.0 * _ARMIJO * t[k] * gnorm[k] ** 2) | (
            (t_cost <= cost[k] + slack) & (t_gnorm < gnorm[k])
        )
        # Curvature along J from the change of the gradient: J_t ~ (1 - t h) J,
        # so 1 / h is the step that zeroes the linear model.
        rho = np.einsum("kij,kij->k", t_step, step[k]) / np.maximum(gnorm[k] ** 2, _TINY)
        newton = t[k] / np.maximum(1.0 - rho, 0.25)
        a = k[accept]
        factor[a], log_det[a], step[a] = t_factor[accept], t_log_det[accept], t_step[accept]
        cost[a], gnorm[a] = t_cost[accept], t_gnorm[accept]
        t[a] = np.minimum(1.0, newton[accept])
        r = k[~accept]
        t[r] = np.clip(newton[~accept], 0.1 * t[r], 0.5 * t[r])
        done = gnorm <= tol * np.maximum(1.0, np.sqrt(cost))
    mean = _congruence(factor, np.eye(m)).reshape(batch + (m, m))
    info = FrechetMeanInfo(
        done.reshape(batch), n_iter, gnorm.reshape(batch), np.sqrt(cost).reshape(batch)
    )
    if return_info:
        return mean, info
    if not np.all(done):
        worst = float(np.max(gnorm / np.maximum(1.0, np.sqrt(cost))))
        raise ConvergenceError(
            f"frechet_mean did not reach tol={tol:g} in max_iter={max_iter} iterations "
            f"(relative gradient norm {worst:.3g}); increase max_iter or tol, or pass "
            "return_info=True to accept the inexact mean"
        )
    return mean


# ---------------------------------------------------------------------------
# Random matrices
# ---------------------------------------------------------------------------


def random_spd(
    m: int,
    size: int | tuple[int, ...] | None = None,
    *,
    rng: np.random.Generator | int | None = None,
    cond: float = 10.0,
    scale: float = 1.0,
) -> NDArray[np.float64]:
    """Draw random SPD matrices with a given condition number.

    Eigenvalues are ``scale`` times log-uniform values in ``[1, cond]`` with the
    two extremes pinned to 1 and ``cond`` (so the condition number is exactly
    ``cond``); eigenvectors are a Haar-random orthogonal matrix.

    Parameters
    ----------
    m : int
        Matrix size, >= 1.
    size : int or tuple of int, optional
        Batch shape; a single matrix when None.
    rng : numpy.random.Generator or int, optional
        Generator or seed; every draw comes from it.
    cond : float
        Condition number, in ``[1, 1e14]`` (:data:`MAX_RANDOM_COND`).
    scale : float
        Smallest eigenvalue, > 0, with ``scale * cond`` finite.

    Returns
    -------
    ndarray, shape ``(*size, m, m)``
    """
    m = positive_int(m, "m")
    remedy = (
        f"use a number in [1, {MAX_RANDOM_COND:g}]: beyond about 1e15 the rounding of "
        "Q diag(w) Q^T loses the smallest eigenvalue and the draw need not be positive definite"
    )
    cond = finite_float(cond, "cond", remedy=remedy)
    if not 1.0 <= cond <= MAX_RANDOM_COND:
        raise ValueError(f"cond must be in [1, {MAX_RANDOM_COND:g}]; found {cond!r}; {remedy}")
    scale = positive_float(scale, "scale")
    if not np.isfinite(scale * cond * m):
        raise ValueError(
            f"scale * cond must stay below the float64 range; found scale={scale!r}, "
            f"cond={cond!r}: the largest eigenvalue overflows (use a smaller scale)"
        )
    gen = np.random.default_rng(rng)
    batch = () if size is None else (size,) if np.isscalar(size) else tuple(size)
    gauss = gen.standard_normal(batch + (m, m))
    q, r = np.linalg.qr(gauss)
    q = q * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[..., None, :]
    u = gen.uniform(0.0, 1.0, batch + (m,))
    if m > 1:
        u[..., 0], u[..., -1] = 0.0, 1.0
    eigvals = scale * np.exp(u * np.log(cond))
    return _from_eig(eigvals, q)

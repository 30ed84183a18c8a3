"""Geometry of the manifold of symmetric positive definite (SPD) matrices.

Plain functions over batches: every function takes arrays of shape
``(..., m, m)`` (tangent vectors are symmetric ``(..., m, m)`` arrays, Mandel
vectors are ``(..., n)`` arrays with ``n = m (m + 1) / 2``) and broadcasts over
the leading axes.

Log/Exp maps and parallel transport use the affine-invariant metric
(Pennec et al. 2006), base point first as in the maths:
``log_map(base, point)`` is :math:`\\mathrm{Log}_{base}(point)`.

Matrix functions of symmetric matrices are computed from one symmetric
eigendecomposition (a closed form for ``m = 2``, :func:`numpy.linalg.eigh`
otherwise) and the results are symmetrized.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
    if not np.isfinite(min_eig) or min_eig <= 0:
        raise ValueError(f"min_eig must be a finite number > 0; found {min_eig!r}")
    arr = _as_square(x, "x")
    sym = 0.5 * (arr + np.swapaxes(arr, -1, -2))
    return _apply(sym, lambda w: np.maximum(w, min_eig), positive=False)


def _positive_scalar(value: float, name: str) -> float:
    if not np.isscalar(value) or not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0; found {value!r}")
    return float(value)


# ---------------------------------------------------------------------------
# Eigendecomposition kernels
# ---------------------------------------------------------------------------


def _eigvalsh(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eigenvalues in ascending order; closed form ``mean -+ r`` for 2x2."""
    if x.shape[-1] == 2:
        mean = 0.5 * (x[..., 0, 0] + x[..., 1, 1])
        r = np.hypot(0.5 * (x[..., 0, 0] - x[..., 1, 1]), 0.5 * (x[..., 0, 1] + x[..., 1, 0]))
        return np.stack([mean - r, mean + r], axis=-1)
    return np.linalg.eigvalsh(x)


def _from_eig(w: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the symmetric matrix ``V diag(w) V^T``."""
    out = (v * w[..., None, :]) @ np.swapaxes(v, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def _apply(
    x: NDArray[np.float64],
    fn: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    *,
    name: str = "x",
    positive: bool = True,
) -> NDArray[np.float64]:
    """Apply a scalar function to the eigenvalues of symmetric matrices.

    With ``positive``, raise the positive-definiteness error for ``name`` when
    an eigenvalue is ``<= 0``.
    """
    if x.shape[-1] == 2:
        return _apply2(x, fn, name=name, positive=positive)
    w, v = np.linalg.eigh(x)
    if positive:
        _raise_not_pd(name, w, x.shape[:-2])
    return _from_eig(fn(w), v)


def _apply2(
    x: NDArray[np.float64],
    fn: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    *,
    name: str,
    positive: bool,
) -> NDArray[np.float64]:
    """Closed form of :func:`_apply` for 2x2 matrices, without eigenvectors.

    With eigenvalues ``mean -+ r`` and ``cos 2 theta = (a - d) / (2 r)``,
    ``sin 2 theta = b / r``, the spectral formula ``f(X) = V f(L) V^T`` becomes
    ``[[h + k cos, k sin], [k sin, h - k cos]]`` with ``h = (f_+ + f_-) / 2``
    and ``k = (f_+ - f_-) / 2``: elementwise arithmetic, no trigonometry.
    """
    a = x[..., 0, 0]
    b = 0.5 * (x[..., 0, 1] + x[..., 1, 0])
    d = x[..., 1, 1]
    half_diff = 0.5 * (a - d)
    r = np.hypot(half_diff, b)
    mean = 0.5 * (a + d)
    if positive:
        _raise_not_pd(name, (mean - r)[..., None], x.shape[:-2])
    f_hi, f_lo = fn(mean + r), fn(mean - r)
    h = 0.5 * (f_hi + f_lo)
    k = 0.5 * (f_hi - f_lo)
    safe_r = np.where(r > 0, r, 1.0)
    cos2 = np.where(r > 0, half_diff / safe_r, 1.0)
    sin2 = np.where(r > 0, b / safe_r, 0.0)
    out = np.empty(x.shape, dtype=np.float64)
    out[..., 0, 0] = h + k * cos2
    out[..., 1, 1] = h - k * cos2
    out[..., 0, 1] = out[..., 1, 0] = k * sin2
    return out


def _sqrt_invsqrt(
    x: NDArray[np.float64], name: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Square root and inverse square root from one eigendecomposition."""
    if x.shape[-1] == 2:
        root = _apply2(x, np.sqrt, name=name, positive=True)
        return root, _apply2(x, lambda w: 1.0 / np.sqrt(w), name=name, positive=False)
    w, v = np.linalg.eigh(x)
    _raise_not_pd(name, w, x.shape[:-2])
    root = np.sqrt(w)
    return _from_eig(root, v), _from_eig(1.0 / root, v)


def _congruence(a: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the symmetric matrix ``a x a^T`` for symmetric ``x``."""
    if a.shape[-1] == 2:
        return _congruence2(a, x)
    out = a @ x @ np.swapaxes(a, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def _congruence2(a: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a x a^T`` for 2x2 matrices by elementwise arithmetic.

    numpy's batched matmul is slow on 2x2 blocks; with ``u = a x`` the three
    distinct entries of ``u a^T`` cost a few vector operations.
    """
    p, q, r, s = a[..., 0, 0], a[..., 0, 1], a[..., 1, 0], a[..., 1, 1]
    x11, x12, x22 = x[..., 0, 0], x[..., 0, 1], x[..., 1, 1]
    u11, u12 = p * x11 + q * x12, p * x12 + q * x22
    u21, u22 = r * x11 + s * x12, r * x12 + s * x22
    o11 = u11 * p + u12 * q
    o12 = u11 * r + u12 * s
    o22 = u21 * r + u22 * s
    out = np.empty(o11.shape + (2, 2), dtype=np.float64)
    out[..., 0, 0] = o11
    out[..., 1, 1] = o22
    out[..., 0, 1] = out[..., 1, 0] = o12
    return out


# ---------------------------------------------------------------------------
# Matrix functions
# ---------------------------------------------------------------------------


def sqrtm(x: ArrayLike) -> NDArray[np.float64]:
    """Principal square root of SPD matrices, :math:`V \\Lambda^{1/2} V^T`.

    Parameters
    ----------
    x : array_like, shape (..., m, m)

    Returns
    -------
    ndarray, shape (..., m, m)
    """
    return _apply(check_symmetric(x, "x"), np.sqrt)


def invsqrtm(x: ArrayLike) -> NDArray[np.float64]:
    """Inverse principal square root of SPD matrices, :math:`V \\Lambda^{-1/2} V^T`."""
    return _apply(check_symmetric(x, "x"), lambda w: 1.0 / np.sqrt(w))


def logm(x: ArrayLike) -> NDArray[np.float64]:
    """Principal logarithm of SPD matrices, :math:`V \\log(\\Lambda) V^T`."""
    return _apply(check_symmetric(x, "x"), np.log)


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
    """
    return _apply(check_symmetric(x, "x"), np.exp, positive=False)


def powm(x: ArrayLike, p: float) -> NDArray[np.float64]:
    """Real power of SPD matrices, :math:`V \\Lambda^{p} V^T`."""
    return _apply(check_symmetric(x, "x"), lambda w: w**p)


# ---------------------------------------------------------------------------
# Riemannian operations (affine-invariant metric)
# ---------------------------------------------------------------------------


def log_map(base: ArrayLike, point: ArrayLike) -> NDArray[np.float64]:
    """Logarithmic map at ``base`` (eq. (6) of the paper).

    .. math:: \\mathrm{Log}_{\\Gamma}(Q) = \\Gamma^{1/2}
              \\mathrm{logm}(\\Gamma^{-1/2} Q \\Gamma^{-1/2}) \\Gamma^{1/2}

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
    root, inv_root = _sqrt_invsqrt(base, "base")
    inner = _apply(_congruence(inv_root, point), np.log, name="point")
    return _congruence(root, inner)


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
    """
    base = check_symmetric(base, "base")
    tangent = check_symmetric(tangent, "tangent")
    _check_same_m(base, tangent, "base", "tangent")
    root, inv_root = _sqrt_invsqrt(base, "base")
    inner = _apply(_congruence(inv_root, tangent), np.exp, positive=False)
    return _congruence(root, inner)


def transport(start: ArrayLike, end: ArrayLike, tangent: ArrayLike) -> NDArray[np.float64]:
    """Parallel transport of tangent vectors along the geodesic ``start -> end``.

    Eq. (8) of the paper, :math:`B_{G \\to Q}(V) = C V C^T` with
    :math:`C = (Q G^{-1})^{1/2}`, computed without a non-symmetric square root as

    .. math:: C = G^{1/2} (G^{-1/2} Q G^{-1/2})^{1/2} G^{-1/2}.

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
    root, inv_root = _sqrt_invsqrt(start, "start")
    middle = _apply(_congruence(inv_root, end), np.sqrt, name="end")
    c = root @ middle @ inv_root
    return _congruence(c, tangent)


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
    """
    start = check_symmetric(start, "start")
    end = check_symmetric(end, "end")
    _check_same_m(start, end, "start", "end")
    t = np.asarray(t, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite")
    root, inv_root = _sqrt_invsqrt(start, "start")
    w, v = np.linalg.eigh(_congruence(inv_root, end))
    _raise_not_pd("end", w, end.shape[:-2])
    inner = _from_eig(np.exp(t[..., None] * np.log(w)), v)
    return _congruence(root, inner)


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
    arr = np.asarray(v, dtype=np.float64)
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
    value = np.linalg.slogdet(0.5 * (a + b))[1] - 0.5 * (logdet_a + logdet_b)
    return np.maximum(value, 0.0)


def affine_invariant(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Affine-invariant Riemannian distance (Pennec et al. 2006).

    .. math:: d_{AI}(A, B) = \\| \\mathrm{logm}(A^{-1/2} B A^{-1/2}) \\|_F
              = \\Big(\\sum_i \\log^2 \\lambda_i(A^{-1} B)\\Big)^{1/2}

    Parameters
    ----------
    a, b : array_like, shape (..., m, m)
        SPD matrices, broadcast against each other.

    Returns
    -------
    ndarray, shape (...)
    """
    a, b = _pair(a, b)
    _, inv_root = _sqrt_invsqrt(a, "a")
    w = _eigvalsh(_congruence(inv_root, b))
    _raise_not_pd("b", w, b.shape[:-2])
    return np.sqrt(np.sum(np.log(w) ** 2, axis=-1))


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
    x: NDArray[np.float64], w: NDArray[np.float64], mean: NDArray[np.float64]
) -> tuple[NDArray[np.float64], ...]:
    """Square roots of ``mean``, the step ``J`` and the cost of :func:`frechet_mean`."""
    root, inv_root = _sqrt_invsqrt(mean, "mean")
    logs = _apply(_congruence(inv_root[:, None], x[None]), np.log, name="x")
    step = np.einsum("kn,knij->kij", w, logs)
    cost = np.einsum("kn,kn->k", w, np.sum(logs * logs, axis=(-2, -1)))
    return root, step, cost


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
    The step ``t`` starts at 1 (the plain Gauss-Newton step) and is halved
    until the Armijo condition :math:`f(M_t) \\le f(M) - 2 \\cdot 10^{-4}\\, t
    \\|J\\|_F^2` holds (up to the round-off of ``f``); after an accepted step
    it doubles again, up to 1. The unit step alone diverges on spread
    samples; with the line search ``f`` decreases at every accepted step.
    Iterations stop when :math:`\\|J\\|_F \\le \\mathrm{tol}\\,
    \\max(1, \\sqrt{f(M)})`, a tolerance relative to the root-mean-square
    distance of the samples (see "Fréchet mean" in docs/conventions.md).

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
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1; found {max_iter!r}")
    _positive_scalar(tol, "tol")

    batch = w.shape[:-1]
    w = w.reshape(-1, n)
    logs = _apply(x, np.log)
    mean = _apply(np.einsum("kn,nij->kij", w, logs), np.exp, positive=False)
    root, step, cost = _frechet_terms(x, w, mean)
    gnorm = np.linalg.norm(step, axis=(-2, -1))
    t = np.ones(w.shape[0])
    done = gnorm <= tol * np.maximum(1.0, np.sqrt(cost))
    n_iter = 0
    while not np.all(done) and n_iter < max_iter:
        n_iter += 1
        k = np.flatnonzero(~done)
        trial = _congruence(root[k], _apply(t[k, None, None] * step[k], np.exp, positive=False))
        t_root, t_step, t_cost = _frechet_terms(x, w[k], trial)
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
        mean[a], root[a], step[a] = trial[accept], t_root[accept], t_step[accept]
        cost[a], gnorm[a] = t_cost[accept], t_gnorm[accept]
        t[a] = np.minimum(1.0, newton[accept])
        r = k[~accept]
        t[r] = np.clip(newton[~accept], 0.1 * t[r], 0.5 * t[r])
        done = gnorm <= tol * np.maximum(1.0, np.sqrt(cost))
    mean = mean.reshape(batch + (m, m))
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
        Condition number, >= 1.
    scale : float
        Smallest eigenvalue, > 0.

    Returns
    -------
    ndarray, shape (*size, m, m)
    """
    if not isinstance(m, (int, np.integer)) or m < 1:
        raise ValueError(f"m must be an integer >= 1; found {m!r}")
    if not np.isfinite(cond) or cond < 1:
        raise ValueError(f"cond must be a finite number >= 1; found {cond!r}")
    _positive_scalar(scale, "scale")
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

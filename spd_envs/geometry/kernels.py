"""The internal fast path of the SPD geometry: unchecked kernels for inner loops.

Every public function of :mod:`spd_envs.manifold` validates its arguments and
then calls these kernels; the methods and environments call them directly
where they have validated once and then loop (a DMP rollout, an EM
iteration, an environment step). They are internal: not part of the public
API, named without underscores because other modules of the package use them.

Preconditions (checked by no function here, except where it says so):

- arrays are float64 ndarrays of shape ``(..., m, m)`` (Mandel vectors
  ``(..., n)``, ``n = m (m + 1) / 2``) with finite entries;
- matrices are symmetric to round-off (as :func:`~spd_envs.manifold.check_symmetric`
  accepts them); results are symmetrized;
- a matrix given as SPD (a base, a point, an ``inv_root``'s square) has been
  validated by :func:`~spd_envs.manifold.check_spd` or comes from a kernel
  that keeps it SPD; with ``positive=True`` (the default) the eigenvalue
  kernels still raise the positive-definiteness error for ``name`` on an
  eigenvalue ``<= 0``;
- entries are in a range where no intermediate overflows: only the public
  functions rescale by powers of two (see "Numerical range" in
  docs/conventions.md).

Matrix functions come from one symmetric eigendecomposition: the closed forms
of :mod:`spd_envs.geometry.spd2` for ``m = 2``, :func:`numpy.linalg.eigh`
otherwise.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs.geometry import spd2

# ---------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------


def batch_index(flat_index: int, batch_shape: tuple[int, ...]) -> tuple[int, ...] | int:
    if len(batch_shape) == 0:
        return ()
    index = np.unravel_index(flat_index, batch_shape)
    return int(index[0]) if len(index) == 1 else tuple(int(i) for i in index)


def raise_not_pd(name: str, eigvals: NDArray[np.float64], batch_shape: tuple[int, ...]) -> None:
    smallest = eigvals.min(axis=-1)
    bad = smallest <= 0
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{name} must be symmetric positive definite; smallest eigenvalue "
            f"{float(np.ravel(smallest)[k]):.6g} at index {batch_index(k, batch_shape)} "
            "(use spd_envs.manifold.project_spd to floor the eigenvalues)"
        )


# ---------------------------------------------------------------------------
# Eigendecomposition kernels
# ---------------------------------------------------------------------------


def eigvalsh(x: NDArray[np.float64], det: spd2.Det | None = None) -> NDArray[np.float64]:
    """Eigenvalues in ascending order; the accurate closed form of :mod:`spd2` for 2x2."""
    if x.shape[-1] == 2:
        return spd2.eigvalsh(x, det)
    return np.linalg.eigvalsh(x)


def positive_definite(x: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether finite symmetric matrices have only positive eigenvalues, shape ``(...)``.

    For 2x2 :func:`spd2.positive_definite` (the sign of the smaller eigenvalue of
    the closed form, not its value), :func:`numpy.linalg.eigvalsh` otherwise.
    """
    if x.shape[-1] == 2:
        return spd2.positive_definite(x)
    return np.linalg.eigvalsh(x).min(axis=-1) > 0


def from_eig(w: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the symmetric matrix ``V diag(w) V^T``."""
    out = (v * w[..., None, :]) @ np.swapaxes(v, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def apply_many(
    x: NDArray[np.float64],
    fns: tuple[Callable[[NDArray[np.float64]], NDArray[np.float64]], ...],
    *,
    name: str = "x",
    positive: bool = True,
    det: spd2.Det | None = None,
) -> list[NDArray[np.float64]]:
    """Scalar functions of the eigenvalues of symmetric matrices, one decomposition.

    With ``positive``, raise the positive-definiteness error for ``name`` when
    an eigenvalue is ``<= 0``. For 2x2 the closed form of :mod:`spd2`
    (``det``: the determinants, when known more accurately than from the
    entries, as for a whitened matrix), :func:`numpy.linalg.eigh` otherwise.
    """
    if x.shape[-1] == 2:
        lo, hi, c2, s2, cs = spd2.eig(x, det)
        if positive:
            raise_not_pd(name, lo[..., None], x.shape[:-2])
        return [spd2.assemble(fn(lo), fn(hi), c2, s2, cs) for fn in fns]
    w, v = np.linalg.eigh(x)
    if positive:
        raise_not_pd(name, w, x.shape[:-2])
    return [from_eig(fn(w), v) for fn in fns]


def apply(
    x: NDArray[np.float64],
    fn: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    *,
    name: str = "x",
    positive: bool = True,
    det: spd2.Det | None = None,
) -> NDArray[np.float64]:
    """:func:`apply_many` of one function."""
    return apply_many(x, (fn,), name=name, positive=positive, det=det)[0]


def inv_sqrt(w: NDArray[np.float64]) -> NDArray[np.float64]:
    return 1.0 / np.sqrt(w)


def sqrt_invsqrt(
    x: NDArray[np.float64], name: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Square root and inverse square root from one eigendecomposition."""
    if x.shape == (2, 2):
        one = spd2.sqrt_invsqrt_one(x)
        if one is not None:
            return one[0], one[1]
    root, inv_root = apply_many(x, (np.sqrt, inv_sqrt), name=name)
    return root, inv_root


def congruence(a: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the symmetric matrix ``a x a^T`` for symmetric ``x``."""
    if a.shape[-1] == 2:
        return spd2.congruence(a, x)
    out = a @ x @ np.swapaxes(a, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def whiten(
    inv_root: NDArray[np.float64], point: NDArray[np.float64], det_base: spd2.Det | None
) -> tuple[NDArray[np.float64], spd2.Det | None]:
    """``F^{-1} point F^{-T}`` for ``inv_root`` :math:`= F^{-1}` with :math:`F F^T` = base,
    and, for 2x2, its determinant ``det point / det base``.

    The determinant from the inputs keeps the whitened matrix's smaller
    eigenvalue positive and accurate where its rounded entries would not.
    """
    whitened = congruence(inv_root, point)
    if point.shape[-1] != 2 or det_base is None:
        return whitened, None
    return whitened, spd2.det_ratio(spd2.det(point), det_base)


def det_2x2(x: NDArray[np.float64]) -> spd2.Det | None:
    """Determinant for :func:`whiten` (2x2 only)."""
    return spd2.det(x) if x.shape[-1] == 2 else None


def exponent(x: NDArray[np.float64]) -> NDArray[np.int_]:
    """Even ``e`` per matrix with ``max |x 2^-e|`` in ``[1/4, 1)`` (exact rescaling)."""
    top = np.max(np.abs(x), axis=(-2, -1))
    e = np.frexp(np.where(top > 0, top, 1.0))[1]
    return e + (e % 2)


def rescale(x: NDArray[np.float64], e: NDArray[np.int_]) -> NDArray[np.float64]:
    """``x 2^e`` per matrix (exact)."""
    return np.ldexp(x, np.asarray(e)[..., None, None])


def finite_result(out: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    """``out``, or the ValueError that ``what`` overflows (never inf or NaN returned)."""
    if not np.all(np.isfinite(out)):
        raise ValueError(
            f"{what} overflows: the result has entries beyond the float64 range "
            f"(about 1.8e308); rescale the input"
        )
    return out


LN2 = float(np.log(2.0))
LOG_MAX = float(np.log(np.finfo(float).max))
LOG_TINY = float(np.log(np.finfo(float).tiny))


def per_matrix(v: NDArray, m: int) -> NDArray:
    """A per-matrix scalar shaped for the eigenvalue arrays of :func:`apply` (``(...)``
    for the 2x2 closed form, ``(..., m)`` for ``eigh``)."""
    v = np.asarray(v, dtype=np.float64)
    return v if m == 2 else v[..., None]


def checked_exp(what: str) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """``exp`` of eigenvalues that raises instead of overflowing to inf or underflowing to 0."""

    def fn(w: NDArray[np.float64]) -> NDArray[np.float64]:
        if np.any(w > LOG_MAX) or np.any(w < LOG_TINY):
            worst = float(np.max(w)) if np.any(w > LOG_MAX) else float(np.min(w))
            raise ValueError(
                f"{what} overflows: an eigenvalue of the result would be exp({worst:.6g}), "
                f"outside the float64 range (exponents in [{LOG_TINY:.1f}, {LOG_MAX:.1f}]); "
                "scale the input down"
            )
        return np.exp(w)

    return fn


# ---------------------------------------------------------------------------
# Whitened matrices
# ---------------------------------------------------------------------------


#: Whitened matrices of larger condition number are decomposed from an SVD of a
#: factor instead of ``eigh``: ``eigh`` gets their smallest eigenvalue only to about
#: ``eps * cond`` relative (1e-4 at cond 1e12, far samples of a weighted mean), the
#: SVD of the factor to about ``eps * sqrt(cond)``.
EIGH_MAX_COND = 1e4


def _whitened_factor(
    inv_root: NDArray[np.float64], point: NDArray[np.float64], bad: NDArray[np.bool_], name: str
) -> NDArray[np.float64]:
    """:math:`C = B^{-1/2} P^{1/2}` of the pairs selected by ``bad`` (broadcast first)."""
    shape = bad.shape + point.shape[-2:]
    point = np.broadcast_to(point, shape)[bad]
    return np.broadcast_to(inv_root, shape)[bad] @ apply(point, np.sqrt, name=name)


def _factor_eigh(c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eigenvalues (ascending) and eigenvectors of :math:`C C^T` from the SVD of ``C``."""
    u, sigma, _ = np.linalg.svd(c)
    return (sigma**2)[..., ::-1], u[..., ::-1]


def whitened_apply(
    inv_root: NDArray[np.float64],
    det_base: spd2.Det | None,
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
        whitened, det = whiten(inv_root, point, det_base)
        return apply_many(whitened, fns, name=name, det=det)
    if point_factor is None:
        whitened = congruence(inv_root, point)
    else:
        c = inv_root @ point_factor
        whitened = congruence(c, np.eye(m))
    w, v = np.linalg.eigh(whitened)
    bad = w[..., 0] <= w[..., -1] / EIGH_MAX_COND
    if np.any(bad):
        c_bad = c[bad] if point_factor is not None else _whitened_factor(inv_root, point, bad, name)
        w[bad], v[bad] = _factor_eigh(c_bad)
        raise_not_pd(name, w, whitened.shape[:-2])
    return [from_eig(fn(w), v) for fn in fns]


def whitened_eigvalsh(
    inv_root: NDArray[np.float64],
    det_base: spd2.Det | None,
    point: NDArray[np.float64],
    name: str,
) -> NDArray[np.float64]:
    """Eigenvalues of :math:`B^{-1/2} P B^{-1/2}` as in :func:`whitened_apply`."""
    whitened, det = whiten(inv_root, point, det_base)
    w = eigvalsh(whitened, det)
    bad = w[..., 0] <= w[..., -1] / EIGH_MAX_COND
    if point.shape[-1] != 2 and np.any(bad):
        c = _whitened_factor(inv_root, point, bad, name)
        w[bad] = np.sort(np.linalg.svd(c, compute_uv=False) ** 2, axis=-1)
    raise_not_pd(name, w, whitened.shape[:-2])
    return w


# ---------------------------------------------------------------------------
# Geodesics
# ---------------------------------------------------------------------------


def geodesic_factors(
    start: NDArray[np.float64], end: NDArray[np.float64], name: str = "end"
) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
    """:math:`A^{1/2}` and the eigendecomposition of :math:`A^{-1/2} B A^{-1/2}`.

    For validated SPD ``start`` (A) and ``end`` (B); with them
    :func:`geodesic_at` evaluates points of the geodesic without decomposing
    again (the goal filter of the DMP calls it at every step).
    """
    root, inv_root = sqrt_invsqrt(start, "start")
    whitened, det = whiten(inv_root, end, det_2x2(start))
    if end.shape[-1] == 2:
        lo, hi, c2, s2, cs = spd2.eig(whitened, det)
        raise_not_pd(name, lo[..., None], whitened.shape[:-2])
        return root, [np.log(lo), np.log(hi), c2, s2, cs]
    w, v = np.linalg.eigh(whitened)
    if np.any(w[..., 0] <= 0):
        (log_m,) = whitened_apply(inv_root, None, end, (np.log,), name)
        w, v = np.linalg.eigh(log_m)
        return root, [w, v]
    return root, [np.log(w), v]


def geodesic_at(
    factors: tuple[NDArray[np.float64], list[NDArray[np.float64]]], t: ArrayLike
) -> NDArray[np.float64]:
    """:math:`\\gamma(t) = A^{1/2} \\exp(t \\log M) A^{1/2}` from :func:`geodesic_factors`.

    ``t`` broadcasts against the batch shape of the end points (a leading
    axis of times gives a ``(K, ..., m, m)`` result).
    """
    root, parts = factors
    t = np.asarray(t, dtype=np.float64)
    if len(parts) == 5:
        log_lo, log_hi, c2, s2, cs = parts
        inner = spd2.assemble(np.exp(t * log_lo), np.exp(t * log_hi), c2, s2, cs)
    else:
        log_w, v = parts
        inner = from_eig(np.exp(t[..., None] * log_w), v)
    return congruence(root, inner)


# ---------------------------------------------------------------------------
# Mandel vectors
# ---------------------------------------------------------------------------


@lru_cache(maxsize=None)
def mandel_indices(m: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Row and column indices and weights: diagonal first, then each superdiagonal."""
    rows = [np.arange(m - k) for k in range(m)]
    cols = [np.arange(k, m) for k in range(m)]
    row = np.concatenate(rows)
    col = np.concatenate(cols)
    weight = np.where(row == col, 1.0, np.sqrt(2.0))
    for arr in (row, col, weight):
        arr.flags.writeable = False
    return row, col, weight


def vec(sym: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`spd_envs.manifold.vec` without validation, for inner loops."""
    row, col, weight = mandel_indices(sym.shape[-1])
    return sym[..., row, col] * weight


def mat(v: NDArray[np.float64], m: int) -> NDArray[np.float64]:
    """:func:`spd_envs.manifold.mat` without validation, for inner loops (``m`` given)."""
    row, col, weight = mandel_indices(m)
    out = np.empty(v.shape[:-1] + (m, m))
    scaled = v / weight
    out[..., row, col] = scaled
    out[..., col, row] = scaled
    return out


# ---------------------------------------------------------------------------
# Whitened tangent coordinates
# ---------------------------------------------------------------------------


def congruence_matrix(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`~spd_envs.manifold.congruence_matrix` of square float64 ``a``, unchecked."""
    m = a.shape[-1]
    n = m * (m + 1) // 2
    basis = mat(np.eye(n), m)  # basis[j] = mat(e_j)
    images = a[..., None, :, :] @ basis @ np.swapaxes(a, -1, -2)[..., None, :, :]
    return np.swapaxes(vec(images), -1, -2)


def whitened_log(
    inv_root: NDArray[np.float64], point: NDArray[np.float64], name: str = "X"
) -> NDArray[np.float64]:
    """Whitened Mandel coordinates of ``point`` at a base :math:`B`.

    .. math:: y = \\mathrm{vec}\\,\\mathrm{logm}(B^{-1/2} P B^{-1/2})

    ``inv_root`` is :math:`B^{-1/2}` (from :func:`sqrt_invsqrt`); ``name`` names
    ``point`` in the positive-definiteness error. The validated, range-safe
    version is :func:`spd_envs.manifold.whitened_log`.
    """
    return vec(apply(congruence(inv_root, point), np.log, name=name))


def whitened_exp(root: NDArray[np.float64], coords: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of :func:`whitened_log`: :math:`B^{1/2} \\mathrm{expm}(\\mathrm{mat}(y)) B^{1/2}`.

    ``root`` is :math:`B^{1/2}`; the validated version is
    :func:`spd_envs.manifold.whitened_exp`.
    """
    return congruence(root, apply(mat(coords, root.shape[-1]), np.exp, positive=False))

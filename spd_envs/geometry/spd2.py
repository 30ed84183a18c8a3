"""Closed forms for symmetric 2x2 matrices: the kernels of every 2x2 fast path.

numpy's batched ``eigh`` and ``matmul`` are slow on 2x2 blocks, so the 2x2
paths of :mod:`spd_envs.manifold`, the DMP and GMM numerics, the action space
and the wrappers use the formulas of this module instead. Nothing here
validates its input.

Accuracy
--------
A symmetric ``X = [[a, b], [b, d]]`` has eigenvalues ``mean -+ r`` with
``mean = (a + d) / 2`` and ``r = hypot((a - d) / 2, b)``. Computed that way
the smaller one loses all accuracy once ``X`` is ill-conditioned
(``mean - r`` cancels), and products of such matrices are no longer positive
definite in floating point. Here

- the entries are first scaled by a power of two (exact), so nothing
  overflows on the way;
- the eigenvalue of larger magnitude is ``mean -+ r`` (no cancellation) and
  the other one is ``det / big``, with ``det = a d - b^2`` evaluated with an
  error-free product (Dekker's splitting), so it is accurate to a few ulps
  even when ``a d`` and ``b^2`` agree in every digit;
- the spectral projectors are formed without ``1 - cos`` cancellation;
- the determinant of a whitened matrix ``P^{-1/2} Q P^{-1/2}`` is passed in
  as ``det Q / det P`` (exact up to rounding) instead of being recomputed from
  its rounded entries: its smaller eigenvalue stays positive and accurate even
  when ``cond`` reaches ``1e20``, so a pair that passed the SPD check is never
  refused later.

See "Numerical range" in docs/conventions.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
#: A determinant ``mantissa * 2**exponent`` (the exponent keeps it from
#: overflowing or underflowing).
Det = tuple[Array, Array]

_SPLIT = 134217729.0  # 2**27 + 1, Dekker's splitting constant
_CANCELLATION = 2.0**-10
_SQRT_HALF = math.sqrt(0.5)


# ---------------------------------------------------------------------------
# Entries, scaling and the determinant
# ---------------------------------------------------------------------------


#: Entries within ``2**-_SAFE_EXP .. 2**_SAFE_EXP`` need no rescaling: nothing
#: in :func:`eig` can overflow or lose bits to underflow.
_SAFE_EXP = 400


def _scaled_entries(x: Array) -> tuple[Array, Array, Array, Array | int]:
    """``a, b, d`` divided by ``2**e`` with ``e`` such that ``max |.| < 1``, and ``e``.

    ``e`` is 0 (no rescaling, the common case) when every matrix has its
    largest entry within ``2**-400 .. 2**400``.
    """
    a, b1, b2, d = x[..., 0, 0], x[..., 0, 1], x[..., 1, 0], x[..., 1, 1]
    # elementwise: a reduction over the two trailing axes of length 2 is ~20x slower
    top = np.maximum(np.maximum(np.abs(a), np.abs(d)), np.maximum(np.abs(b1), np.abs(b2)))
    if top.size == 0 or (top.min() > 2.0**-_SAFE_EXP and top.max() < 2.0**_SAFE_EXP):
        return a, 0.5 * (b1 + b2), d, 0
    e = np.frexp(np.where(top > 0, top, 1.0))[1]
    # average after scaling: halving a subnormal entry would round it
    b = 0.5 * (np.ldexp(b1, -e) + np.ldexp(b2, -e))
    return np.ldexp(a, -e), b, np.ldexp(d, -e), e


def _product_error(x: Array | float, y: Array | float, p: Array | float) -> Array | float:
    """The rounding error ``x y - fl(x y)``, exactly (Dekker 1971).

    For arrays or Python floats (the scalar kernels use it too) whose
    magnitudes stay below about ``1e150``, so that the split cannot overflow.
    """
    t = _SPLIT * x
    xh = t - (t - x)
    xl = x - xh
    t = _SPLIT * y
    yh = t - (t - y)
    yl = y - yh
    return ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


def _det_scaled(a: Array, b: Array, d: Array) -> Array:
    """``a d - b^2`` to a few ulps (error-free products, then one rounding).

    The correction is evaluated only where more than 10 bits cancel.
    """
    p = a * d
    q = b * b
    dm = p - q
    cancels = np.abs(dm) < _CANCELLATION * np.abs(p)
    if np.any(cancels):
        exact = dm + (_product_error(a, d, p) - _product_error(b, b, q))
        dm = np.where(cancels, exact, dm)
    return dm


def det(x: Array) -> Det:
    """Determinant of symmetric 2x2 matrices as ``(mantissa, exponent)``.

    ``det x = mantissa * 2**exponent`` with a relative error of a few ulps.
    """
    a, b, d, e = _scaled_entries(x)
    return _det_scaled(a, b, d), 2 * e


def det_from_log(log_det: Array) -> Det:
    """The :func:`det` form of ``exp(log_det)`` (no overflow or underflow)."""
    e = np.floor(log_det / math.log(2.0))
    return np.exp(log_det - e * math.log(2.0)), e.astype(np.int64)


def det_ratio(num: Det, den: Det) -> Det:
    """``num / den`` of two determinants of :func:`det`."""
    return num[0] / den[0], num[1] - den[1]


# ---------------------------------------------------------------------------
# Eigendecomposition and spectral functions
# ---------------------------------------------------------------------------


def eig(x: Array, det_x: Det | None = None) -> tuple[Array, Array, Array, Array, Array]:
    """Eigenvalues and the spectral projector of the larger one.

    Parameters
    ----------
    x : ndarray, shape (..., 2, 2)
        Symmetric matrices (the off-diagonal entries are averaged).
    det_x : (ndarray, ndarray), optional
        Their determinants as from :func:`det`, when known more accurately
        than from the entries (a whitened matrix).

    Returns
    -------
    lo, hi : ndarray, shape (...)
        Eigenvalues, ``lo <= hi``.
    c2, s2, cs : ndarray, shape (...)
        :math:`\\cos^2\\theta, \\sin^2\\theta, \\sin\\theta\\cos\\theta` of the
        eigenvector ``(cos theta, sin theta)`` of ``hi``: the projector onto it
        is ``[[c2, cs], [cs, s2]]``, the one of ``lo`` is ``[[s2, -cs], [-cs, c2]]``.
    """
    a, b, d, e = _scaled_entries(x)
    half = 0.5 * (a - d)
    mean = 0.5 * (a + d)
    r = np.hypot(half, b)
    if det_x is None:
        dm = _det_scaled(a, b, d)
    else:
        dm = np.ldexp(det_x[0], det_x[1] - 2 * e)
    upper = mean >= 0
    big = mean + r
    if upper.all() and big.all():
        # every matrix with a positive trace (all SPD ones): each np.where below
        # would pick the same operand everywhere, bit for bit
        lo, hi = np.asarray(dm / big), np.asarray(big)  # 0-d arrays as np.where gives
    else:
        big = np.where(upper, big, mean - r)
        safe_big = np.where(big != 0, big, 1.0)
        small = np.where(big != 0, dm / safe_big, 0.0)
        lo = np.where(upper, small, big)
        hi = np.where(upper, big, small)
    if not np.isscalar(e) or e != 0:
        lo, hi = np.ldexp(lo, e), np.ldexp(hi, e)
    # cos^2 and sin^2 of the angle: the larger one is (r + |half|) / (2 r), the
    # smaller b^2 / (2 r (r + |half|)), no 1 - cos cancellation; r = 0 (a
    # multiple of I, any projector) gives c2 = 1, s2 = cs = 0 without a 0 / 0
    u = r + np.abs(half)
    degenerate = u == 0
    u = u + degenerate
    two_r = 2.0 * r + degenerate
    along = u / two_r
    across = b * b / (two_r * u)
    flip = half < 0
    c2 = np.where(flip, across, along)
    s2 = np.where(flip, along, across)
    return lo, hi, c2, s2, b / two_r


def sqrt_invsqrt_one(x: NDArray[np.float64]) -> tuple[Array, Array, float] | None:
    """Square root and inverse square root of one matrix of shape (2, 2), by :func:`eig`
    and :func:`assemble` in Python floats (the same operations, so the same bits: a
    tenth of the numpy calls' time on one matrix), and its smaller eigenvalue.

    None where :func:`eig` would rescale the entries (an entry outside
    ``2**-400 .. 2**400``, or not finite), where its trace is not positive, or
    where the smaller eigenvalue is not: the array functions handle those.
    """
    (a, b1), (b2, d) = x.tolist()
    top = max(abs(a), abs(d), abs(b1), abs(b2))
    if not 2.0**-_SAFE_EXP < top < 2.0**_SAFE_EXP:
        return None
    b = 0.5 * (b1 + b2)
    half = 0.5 * (a - d)
    mean = 0.5 * (a + d)
    r = float(np.hypot(half, b))  # libm's, as np.hypot on arrays: not math.hypot
    p, q = a * d, b * b
    dm = p - q
    if abs(dm) < _CANCELLATION * abs(p):
        dm = dm + (_product_error(a, d, p) - _product_error(b, b, q))
    big = mean + r
    if not (mean >= 0 and big != 0.0):
        return None
    lo, hi = dm / big, big
    if not lo > 0.0:
        return None
    degenerate = float(r + abs(half) == 0.0)
    u = r + abs(half) + degenerate
    two_r = 2.0 * r + degenerate
    along = u / two_r
    across = b * b / (two_r * u)
    c2, s2 = (across, along) if half < 0 else (along, across)
    cs = b / two_r
    out = []
    for f_lo, f_hi in ((math.sqrt(lo), math.sqrt(hi)),
                       (1.0 / math.sqrt(lo), 1.0 / math.sqrt(hi))):
        off = (f_hi - f_lo) * cs
        out.append(np.array([[f_hi * c2 + f_lo * s2, off], [off, f_hi * s2 + f_lo * c2]]))
    return out[0], out[1], lo


def positive_definite(x: Array) -> Array:
    """Whether symmetric 2x2 matrices are positive definite, shape ``(...)``.

    Sylvester's criterion on the entries scaled as in :func:`eig`,
    :math:`(a + d) / 2 > 0` and :math:`a d - b^2 > 0`: the sign of the smaller
    eigenvalue ``lo`` of :func:`eig` (``dm / (mean + r)`` for a positive mean),
    without the square root and divisions that give its value. NaN fails it.
    """
    a, b, d, _ = _scaled_entries(x)
    return (0.5 * (a + d) > 0) & (_det_scaled(a, b, d) > 0)


def eigvalsh(x: Array, det_x: Det | None = None) -> Array:
    """Eigenvalues in ascending order, shape ``(..., 2)`` (see :func:`eig`)."""
    lo, hi = eig(x, det_x)[:2]
    return np.stack([lo, hi], axis=-1)


def assemble(f_lo: Array, f_hi: Array, c2: Array, s2: Array, cs: Array) -> Array:
    """``f_hi P_hi + f_lo P_lo`` from the projector of :func:`eig`."""
    out = np.empty(np.broadcast_shapes(np.shape(f_lo), np.shape(c2)) + (2, 2))
    out[..., 0, 0] = f_hi * c2 + f_lo * s2
    out[..., 1, 1] = f_hi * s2 + f_lo * c2
    out[..., 0, 1] = out[..., 1, 0] = (f_hi - f_lo) * cs
    return out


def apply(
    x: Array, fns: Sequence[Callable[[Array], Array]], det_x: Det | None = None
) -> tuple[Array, list[Array]]:
    """Spectral functions :math:`f(X) = f(\\lambda_{hi}) P_{hi} + f(\\lambda_{lo}) P_{lo}`.

    One eigendecomposition serves every function of ``fns``; a positive ``f``
    gives an SPD result (both terms are positive semi-definite).

    Returns
    -------
    lo : ndarray, shape (...)
        The smaller eigenvalue (for the caller's positivity check).
    values : list of ndarray, shape (..., 2, 2)
        ``f(x)`` for each ``f`` of ``fns``.
    """
    lo, hi, c2, s2, cs = eig(x, det_x)
    return lo, [assemble(fn(lo), fn(hi), c2, s2, cs) for fn in fns]


def congruence(a: Array, x: Array) -> Array:
    """The symmetric ``a x a^T`` for symmetric ``x``, by elementwise arithmetic.

    With ``u = a x`` the three distinct entries of ``u a^T`` cost a few
    vector operations (numpy's batched matmul is slow on 2x2 blocks).
    """
    p, q, r, s = a[..., 0, 0], a[..., 0, 1], a[..., 1, 0], a[..., 1, 1]
    x11, x12, x22 = x[..., 0, 0], x[..., 0, 1], x[..., 1, 1]
    u11, u12 = p * x11 + q * x12, p * x12 + q * x22
    u21, u22 = r * x11 + s * x12, r * x12 + s * x22
    o11 = u11 * p + u12 * q
    o12 = u11 * r + u12 * s
    o22 = u21 * r + u22 * s
    out = np.empty(o11.shape + (2, 2))
    out[..., 0, 0] = o11
    out[..., 1, 1] = o22
    out[..., 0, 1] = out[..., 1, 0] = o12
    return out


def congruence_matrix(a: Array) -> Array:
    """The Mandel matrix ``C`` of :math:`X \\mapsto A X A^T`, ``vec(A X A^T) = C vec(X)``.

    For ``A = [[p, q], [r, s]]`` and ``vec X = (x11, x22, sqrt(2) x12)``,
    ``C = [[p^2, q^2, sqrt(2) p q], [r^2, s^2, sqrt(2) r s],
    [sqrt(2) p r, sqrt(2) q s, p s + q r]]``; shape (..., 3, 3).
    """
    p, q, r, s = a[..., 0, 0], a[..., 0, 1], a[..., 1, 0], a[..., 1, 1]
    root2 = math.sqrt(2.0)
    out = np.empty(a.shape[:-2] + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = p * p, q * q, root2 * p * q
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = r * r, s * s, root2 * r * s
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = root2 * p * r, root2 * q * s, p * s + q * r
    return out


def log_congruent(cong: Array, x_vec: Array, log_det: Array) -> Array:
    """Mandel vectors of :math:`\\mathrm{logm}(A X A^T)` from those of ``X``, by component.

    ``cong`` (K, 3, 3) is the congruence matrix of each ``A`` in Mandel
    coordinates (``vec(A X A^T) = C vec(X)``), ``x_vec`` (3, N) the Mandel
    vectors of the samples as columns and ``log_det`` (K, N) the logarithms of
    :math:`\\det(A X A^T) = \\det(A)^2 \\det X`, known more accurately than from
    the congruent entries. With ``mean`` and ``r`` the centre and half-gap of the
    eigenvalues of ``W = A X A^T`` (``lo = det / (mean + r)``, as in :func:`eig`),

    .. math:: \\mathrm{logm}\\, W = \\tfrac12 \\log\\det W\\; I
              + \\frac{\\log(\\mathrm{mean} + r) - \\tfrac12 \\log\\det W}{r}
              \\,(W - \\mathrm{mean}\\; I),

    the slope tending to ``1 / mean`` as ``r -> 0``: the matrix logarithm as
    :func:`apply` forms it (the log of ``hi`` and of ``det / hi``), in a few
    passes over contiguous rows of the batch instead of one per matrix entry.

    Returns
    -------
    ndarray, shape (K, 3, N)
        The Mandel vectors as columns.
    """
    return log_mandel(cong @ x_vec, log_det)


def log_mandel(w: Array, log_det: Array) -> Array:
    """Mandel vectors of :math:`\\mathrm{logm}\\, W` from those of SPD ``W``, in place.

    The formula of :func:`log_congruent` on ``w`` of shape (..., 3, N) (the
    Mandel vectors as columns, overwritten by the result) and ``log_det`` of
    shape (..., N), :math:`\\log\\det W` known more accurately than from the
    entries.
    """
    w0, w1, w2 = w[..., 0, :], w[..., 1, :], w[..., 2, :]
    # three temporaries, the rows of w as scratch once read: the arithmetic of
    # the formula, in the same order
    half = np.subtract(w0, w1)
    half *= 0.5
    mean = np.add(w0, w1)
    mean *= 0.5
    r = np.multiply(w2, _SQRT_HALF)
    r *= r
    np.multiply(half, half, out=w0)
    r += w0
    # not np.hypot, many times slower; nothing overflows in the kernels' range
    np.sqrt(r, out=r)
    centre = np.multiply(log_det, 0.5, out=w1)
    if (r > 0).all():  # the np.where calls below would pick their first argument everywhere
        slope = np.add(mean, r, out=mean)
        np.log(slope, out=slope)
        slope -= centre
        slope /= r
    else:
        spread = r > 0
        slope = np.where(spread, np.log(mean + r) - centre, 1.0) / np.where(spread, r, mean)
    w2 *= slope
    half *= slope
    np.add(centre, half, out=w0)
    np.subtract(centre, half, out=w1)
    return w


def polar_rotation(f: Array) -> Array:
    """Orthogonal polar factor of 2x2 matrices with a positive determinant.

    For ``F = [[p, q], [r, s]]``, ``F = U H`` with ``H`` SPD has the rotation
    ``U = [[c, -t], [t, c]] / hypot(c, t)``, ``c = p + s``, ``t = r - q``:
    exactly orthogonal up to the final rounding, however ill-conditioned ``F``.
    """
    c = f[..., 0, 0] + f[..., 1, 1]
    t = f[..., 1, 0] - f[..., 0, 1]
    norm = np.hypot(c, t)
    c, t = c / norm, t / norm
    out = np.empty(f.shape)
    out[..., 0, 0] = out[..., 1, 1] = c
    out[..., 0, 1] = -t
    out[..., 1, 0] = t
    return out


# ---------------------------------------------------------------------------
# Scalar kernels (one matrix on Python floats: numpy's per-call overhead
# dominates on a single 2x2)
# ---------------------------------------------------------------------------


def eigh_scalar(a: float, b: float, d: float) -> tuple[float, float, float, float]:
    """Eigenvalues ``lo <= hi`` and the unit eigenvector ``(c, s)`` of ``hi``.

    The scalar form of :func:`eig` for finite entries of moderate size
    (no scaling: ``|entries|`` below ``1e150``), the smaller eigenvalue as
    ``det / big``; the determinant is error-free when ``a d - b^2`` cancels
    more than 10 bits, so the smaller eigenvalue has a relative error below
    about ``1000 eps`` at any condition number.
    """
    half = 0.5 * (a - d)
    mean = 0.5 * (a + d)
    r = math.hypot(half, b)
    p, q = a * d, b * b
    dm = p - q
    if abs(dm) < _CANCELLATION * abs(p):
        # more than 10 bits cancel (cond above ~4000): the error-free determinant
        dm += _product_error(a, d, p) - _product_error(b, b, q)
    if mean >= 0.0:
        hi = mean + r
        lo = dm / hi if hi != 0.0 else 0.0
    else:
        lo = mean - r
        hi = dm / lo
    theta = 0.5 * math.atan2(b, half)
    return lo, hi, math.cos(theta), math.sin(theta)


def function_scalar(
    f_lo: float, f_hi: float, c: float, s: float
) -> tuple[float, float, float]:
    """Entries ``(y11, y12, y22)`` of ``f(X) = f_hi u u^T + f_lo u' u'^T``.

    For the eigenvector ``u = (c, s)`` of the larger eigenvalue from
    :func:`eigh_scalar` (``u' = (-s, c)``).
    """
    c2, s2, cs = c * c, s * s, c * s
    return f_hi * c2 + f_lo * s2, (f_hi - f_lo) * cs, f_hi * s2 + f_lo * c2


def expm_scalar(w11: float, w12: float, w22: float) -> tuple[float, float, float]:
    """Entries ``(e11, e12, e22)`` of the exponential of a symmetric 2x2.

    :math:`\\exp(W) = e^{\\mu} (\\cosh r\\, I + \\tfrac{\\sinh r}{r} (W - \\mu I))`,
    :math:`\\mu = \\mathrm{tr} W / 2`, :math:`r = \\sqrt{((w_{11} - w_{22}) / 2)^2
    + w_{12}^2}`; raises ``OverflowError`` when the result overflows.
    """
    mu = 0.5 * (w11 + w22)
    half = 0.5 * (w11 - w22)
    r = math.hypot(half, w12)
    if r < 1.0:
        scale = math.exp(mu)
        ch = scale * math.cosh(r)
        sh = scale * (math.sinh(r) / r if r > 0.0 else 1.0)
    else:
        # e^(mu +- r) separately: finite whenever the result is
        big, small = math.exp(mu + r), math.exp(mu - r)
        ch = 0.5 * (big + small)
        sh = 0.5 * (big - small) / r
    return ch + sh * half, sh * w12, ch - sh * half


def congruence_scalar(
    p: float, q: float, t: float, e11: float, e12: float, e22: float
) -> tuple[float, float, float]:
    """Entries ``(k11, k12, k22)`` of ``R E R`` for symmetric ``R = [[p, q], [q, t]]``."""
    u11, u12 = p * e11 + q * e12, p * e12 + q * e22
    u21, u22 = q * e11 + t * e12, q * e12 + t * e22
    return u11 * p + u12 * q, u11 * q + u12 * t, u21 * q + u22 * t


# ---------------------------------------------------------------------------
# Pauli coordinates (the DMP's 2x2 rollout kernels)
#
# A symmetric ``A = a0 I + az sz + ax sx`` (``sz = diag(1, -1)``,
# ``sx = [[0, 1], [1, 0]]``) has eigenvalues ``a0 -+ |a|`` and
# ``f(A) = (f_+ + f_-)/2 I + (f_+ - f_-)/(2 |a|) a.s``; two matrices
# ``P = p0 I + p u.s`` and ``E = e0 I + e.s`` with a unit ``u`` give
# ``P E P = ((p0^2 + p^2) e0 + 2 p0 p u.e) I + ((p0^2 - p^2) e + 2 p (p0 e0
# + p u.e) u).s``, and for ``P = Y^{+-1/2}`` the scalars ``p0^2 +- p^2`` and
# ``2 p0 p`` are rational in the eigenvalues of ``Y`` and ``sqrt(det Y)``.
# The kernels take an ``ops`` class (:class:`ScalarOps` on floats,
# :class:`ArrayOps` on arrays) so one arithmetic serves both. They form
# ``det Y = (y0 + |y|)(y0 - |y|)`` directly: accurate while ``cond Y`` stays
# well below ``1 / sqrt(eps)`` (about 1e8), the range of DMP states in the
# base frame (see "Numerical range" in docs/conventions.md).
# ---------------------------------------------------------------------------


def pauli(sym: NDArray[np.float64]) -> NDArray[np.float64]:
    """Coordinates ``(c0, cz, cx)`` of ``[[c0 + cz, cx], [cx, c0 - cz]]``."""
    a, b, d = sym[..., 0, 0], sym[..., 0, 1], sym[..., 1, 1]
    return np.stack([0.5 * (a + d), 0.5 * (a - d), b], axis=-1)


def from_pauli(c: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of :func:`pauli`."""
    out = np.empty(c.shape[:-1] + (2, 2))
    out[..., 0, 0] = c[..., 0] + c[..., 1]
    out[..., 1, 1] = c[..., 0] - c[..., 1]
    out[..., 0, 1] = out[..., 1, 0] = c[..., 2]
    return out


def pauli_congruence(s: tuple, x: tuple) -> tuple:
    r"""``S X S`` of symmetric 2x2 matrices in Pauli coordinates ``(c0, cz, cx)``.

    With :math:`S = s_0 I + \mathbf{s}\cdot\sigma` and :math:`X = x_0 I +
    \mathbf{x}\cdot\sigma` (:func:`pauli`),
    :math:`(\mathbf{s}\cdot\sigma)(\mathbf{x}\cdot\sigma)(\mathbf{s}\cdot\sigma)
    = 2 (\mathbf{s}\cdot\mathbf{x})\, \mathbf{s}\cdot\sigma - |\mathbf{s}|^2\,
    \mathbf{x}\cdot\sigma` gives

    .. math:: S X S = (s_0^2 x_0 + 2 s_0\, \mathbf{s}\cdot\mathbf{x} + |\mathbf{s}|^2 x_0) I
              + \big((s_0^2 - |\mathbf{s}|^2)\, \mathbf{x}
              + 2 (s_0 x_0 + \mathbf{s}\cdot\mathbf{x})\, \mathbf{s}\big)\cdot\sigma.
    """
    return pauli_congruence_by(pauli_congruence_factors(s), x)


def pauli_congruence_factors(s: tuple) -> tuple:
    """The scalars of :func:`pauli_congruence` that depend on ``S`` only."""
    s0, s1, s2 = s
    s00, ss = s0 * s0, s1 * s1 + s2 * s2
    return s1, s2, s00 + ss, s00 - ss, 2.0 * s0


def pauli_congruence_by(factors: tuple, x: tuple) -> tuple:
    """:func:`pauli_congruence` from the :func:`pauli_congruence_factors` of ``S``."""
    s1, s2, total, across, two_s0 = factors
    x0, x1, x2 = x
    sx = s1 * x1 + s2 * x2
    along = two_s0 * x0 + 2.0 * sx
    return total * x0 + two_s0 * sx, across * x1 + along * s1, across * x2 + along * s2


def pauli_functions(x: tuple, fns: tuple, *, positive: bool = True) -> list[tuple]:
    """Spectral functions of symmetric 2x2 matrices in Pauli coordinates.

    Eigenvalues ``x0 -+ r`` (``r = |(cz, cx)|``), the smaller one of an SPD
    matrix as ``det / (x0 + r)`` with the determinant of
    :func:`eig` (error-free where it cancels), and
    ``f(X) = (f_hi + f_lo) / 2 I + (f_hi - f_lo) / (2 r) (cz, cx).sigma``.
    """
    x0, x1, x2 = x
    r = np.sqrt(x1 * x1 + x2 * x2)
    hi = x0 + r
    lo = _det_scaled(x0 + x1, x2, x0 - x1) / hi if positive else x0 - r
    spread = r > 0
    # every r > 0 (the usual case): the np.where calls would return their first
    # argument, so skipping them is bit-for-bit the same
    everywhere = bool(spread.all())
    half_gap = 2.0 * r if everywhere else np.where(spread, 2.0 * r, 1.0)
    out = []
    for fn in fns:
        f_hi, f_lo = fn(hi), fn(lo)
        gap = f_hi - f_lo
        ratio = (gap if everywhere else np.where(spread, gap, 0.0)) / half_gap
        out.append((0.5 * (f_hi + f_lo), ratio * x1, ratio * x2))
    return out


#: Pauli coordinates of ``mat(v)`` for a 2x2 Mandel vector ``v`` (row-vector map).
MANDEL_TO_PAULI = np.array([[0.5, 0.5, 0.0], [0.5, -0.5, 0.0], [0.0, 0.0, 1.0 / math.sqrt(2.0)]])
PAULI_TO_MANDEL = np.linalg.inv(MANDEL_TO_PAULI)


class ScalarOps:
    """Elementary functions of the 2x2 kernels on Python floats (the fast path
    for one rollout: numpy's per-call overhead dominates on one 2x2 matrix)."""

    sqrt, log, exp, hypot = math.sqrt, math.log, math.exp, math.hypot

    @staticmethod
    def unit(yz: float, yx: float, r: float) -> tuple[float, float]:
        return (yz / r, yx / r) if r > 0.0 else (1.0, 0.0)

    @staticmethod
    def atanh_ratio(rm: float, m0: float) -> float:
        return math.atanh(rm / m0) / rm if rm > 0.0 else 1.0 / m0

    @staticmethod
    def sinh_ratio(xh: float, xl: float, re: float) -> float:
        return 0.5 * (xh - xl) / re if re > 0.0 else xh


class ArrayOps:
    """The same functions on numpy arrays (a batch of 2x2 matrices); a matrix
    that is not SPD shows as NaN, checked by the caller (the scalar
    functions raise ``ValueError`` or ``ZeroDivisionError`` instead)."""

    sqrt, log, exp, hypot = np.sqrt, np.log, np.exp, np.hypot

    # Each function tests for the common case, every element away from the
    # removable singularity, where the np.where calls would return the plain
    # formula: skipping them is bit-for-bit the same and saves a third of the calls.

    @staticmethod
    def unit(yz: NDArray, yx: NDArray, r: NDArray) -> tuple[NDArray, NDArray]:
        positive = r > 0.0
        if positive.all():
            return yz / r, yx / r
        safe = np.where(positive, r, 1.0)
        return np.where(positive, yz / safe, 1.0), np.where(positive, yx / safe, 0.0)

    @staticmethod
    def atanh_ratio(rm: NDArray, m0: NDArray) -> NDArray:
        positive = rm > 0.0
        if positive.all():
            return np.arctanh(rm / m0) / rm
        return np.where(positive, np.arctanh(rm / m0) / np.where(positive, rm, 1.0), 1.0 / m0)

    @staticmethod
    def sinh_ratio(xh: NDArray, xl: NDArray, re: NDArray) -> NDArray:
        positive = re > 0.0
        if positive.all():
            return 0.5 * (xh - xl) / re
        return np.where(positive, 0.5 * (xh - xl) / np.where(positive, re, 1.0), xh)


def whitened_log_pauli(y: tuple, g: tuple, ops: type) -> tuple[tuple, tuple]:
    """:math:`\\mathrm{logm}(Y^{-1/2} G Y^{-1/2})` in Pauli coordinates.

    Returns its coordinates ``(h, lz, lx)`` and the structure
    ``(r, cu, su, sqrt(det Y))`` of ``Y``, which the Exp step reuses.
    """
    structure = pauli_structure(y, ops)
    return whitened_log_by(y[0], structure, g, ops), structure[:4]


def pauli_structure(y: tuple, ops: type) -> tuple:
    """The eigen-structure ``(r, cu, su, sqrt(det Y), 1 / det Y)`` of ``Y``.

    Eigenvalues ``y0 -+ r`` along the unit ``u = (cu, su)``; the part of
    :func:`whitened_log_pauli` that depends on ``Y`` only, shared by several ``G``.
    """
    y0, yz, yx = y
    r = ops.hypot(yz, yx)
    cu, su = ops.unit(yz, yx, r)
    det = (y0 + r) * (y0 - r)
    return r, cu, su, ops.sqrt(det), 1.0 / det


def whitened_log_by(y0: Any, structure: tuple, g: tuple, ops: type) -> tuple:
    """:func:`whitened_log_pauli`'s ``(h, lz, lx)`` from the :func:`pauli_structure` of ``Y``."""
    r, cu, su, sq, inv_det = structure
    g0, gz, gx = g
    # M = Y^{-1/2} G Y^{-1/2}
    ug = cu * gz + su * gx
    m0 = (y0 * g0 - r * ug) * inv_det
    tm = ((y0 - sq) * ug - r * g0) * inv_det
    mz = gz / sq + tm * cu
    mx = gx / sq + tm * su
    # logm(M) = h I + kr (mz, mx).s
    rm = ops.hypot(mz, mx)
    h = 0.5 * (ops.log(m0 + rm) + ops.log(m0 - rm))
    kr = ops.atanh_ratio(rm, m0)
    return h, kr * mz, kr * mx


def sqrt_congruence_exp_pauli(y0: Any, structure: tuple, w: tuple, ops: type) -> tuple:
    """:math:`Y^{1/2} \\mathrm{expm}(W) Y^{1/2}` in Pauli coordinates.

    ``structure`` is the ``(r, cu, su, sqrt(det Y))`` of ``Y`` from
    :func:`whitened_log_pauli` and ``y0`` its first coordinate; ``w`` the
    coordinates of ``W``. With :math:`\\mathrm{expm}(W) = e_0 I + e \\cdot s`
    (``e0 = e^{w0} cosh|w|``, ``e = e^{w0} sinh|w| / |w| w``), the product
    formula of the section docstring gives the result.
    """
    r, cu, su, sq = structure
    w0, wz, wx = w
    re = ops.hypot(wz, wx)
    xh, xl = ops.exp(w0 + re), ops.exp(w0 - re)
    e0 = 0.5 * (xh + xl)
    ke = ops.sinh_ratio(xh, xl, re)
    ez, ex = ke * wz, ke * wx
    ue = cu * ez + su * ex
    tp = r * e0 + (y0 - sq) * ue
    return (y0 * e0 + r * ue, sq * ez + tp * cu, sq * ex + tp * su)

"""Random SPD matrices of a given condition number.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from spd_envs._validation import finite_float, positive_float, positive_int
from spd_envs.geometry.kernels import from_eig

__all__ = [
    "MAX_RANDOM_COND",
    "random_spd",
]


#: Largest condition number :func:`random_spd` draws: every draw is then SPD
#: (the rounding of ``Q diag(w) Q^T`` is ~``m eps cond`` relative to the
#: smallest eigenvalue).
MAX_RANDOM_COND = 1e14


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
    return from_eig(eigvals, q)

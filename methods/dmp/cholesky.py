"""The Cholesky DMP: a classical DMP on the entries of the Cholesky factor.

With :math:`X = L L^T` and :math:`L` lower triangular with a positive
diagonal, the coordinates are the entries :math:`(L_{ij})_{i \\ge j}`; each
runs its own DMP with :class:`methods.SPDDMP`'s gains, basis and goal
filter (:mod:`methods.dmp.coordinate`), and the output is
:math:`L(t) L(t)^T`. That is positive semi-definite for any :math:`L(t)`,
and positive definite as long as no diagonal entry of :math:`L(t)` passes
through zero (between two SPD end points with positive diagonals it does
not unless the forcing term drives it there); the metric it induces is
neither invariant to rotations nor to the order of the axes.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from methods.dmp.coordinate import CoordinateDMP
from methods.registry import register

__all__ = ["CholeskyDMP"]


class CholeskyDMP(CoordinateDMP):
    """DMP on the entries of the Cholesky factor :math:`L` of :math:`X = L L^T`.

    .. math:: y = \\phi(X) = (L_{ij})_{i \\ge j}, \\quad L = \\mathrm{chol}(X);
              \\qquad \\phi^{-1}(y) = L L^T

    Parameters
    ----------
    n_basis, alpha_z, beta_z, alpha_x, alpha_g, regularization
        As in :class:`methods.SPDDMP` (same defaults).
    """

    method: ClassVar[str] = "cholesky-dmp"

    @staticmethod
    def _encode(x: NDArray[np.float64]) -> NDArray[np.float64]:
        rows, cols = np.tril_indices(x.shape[-1])
        return np.linalg.cholesky(x)[..., rows, cols]

    @staticmethod
    def _decode(y: NDArray[np.float64], m: int) -> NDArray[np.float64]:
        rows, cols = np.tril_indices(m)
        factor = np.zeros(y.shape[:-1] + (m, m))
        factor[..., rows, cols] = y
        out = factor @ np.swapaxes(factor, -1, -2)
        return 0.5 * (out + np.swapaxes(out, -1, -2))


register("cholesky-dmp", CholeskyDMP, label="Cholesky DMP")
